"""The ``sb3-dbc`` commands, one module per group: :mod:`.train_enjoy` (``train``, ``enjoy`` through rl_zoo3),
:mod:`.export_push` (``export``, ``push``, ``enjoy --exported``), :mod:`.plot_envs` (``plot``, ``envs``), and what
they share (:mod:`.shared`: the program name, the error type of bad input, the shipped configs, the checks).

Their names are re-exported here, the path ``sb3_dbc.cli``, ``sb3-dbc demo`` and ``sb3-dbc sweep`` import them from.
"""

# ruff: noqa: F401  (re-exports)
from sb3_dbc.cli.commands.export_push import enjoy_exported, export_command, push_command
from sb3_dbc.cli.commands.plot_envs import envs_command, plot_command
from sb3_dbc.cli.commands.shared import (
    CONFIG_DIR,
    DEFAULT_ALGO,
    PROG,
    CLIError,
    check_algo,
    check_config_entry,
    check_env_id,
    load_yaml,
    resolve_config,
)
from sb3_dbc.cli.commands.train_enjoy import _register, enjoy_command, train_command
