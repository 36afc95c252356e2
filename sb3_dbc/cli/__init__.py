"""``sb3-dbc``: rl_zoo3 with DBCSAC registered, learning-curve plots and a CPU-sized demo.

::

    sb3-dbc train --algo dbcsac --env sb3_dbc/cheetah-run-v0 -conf zoo_configs/dbcsac.yml [rl_zoo3 train flags]
    sb3-dbc train ... -optimize --n-trials 20 --storage optuna.log --study-name cheetah   # hyperparameter search
    sb3-dbc enjoy --algo dbcsac --env sb3_dbc/cheetah-run-v0 -f logs --no-render [rl_zoo3 enjoy flags]
    sb3-dbc export logs/dbcsac/sb3_dbc-cheetah-run-v0_1 cheetah-dbc   # weights + JSON + model card, to share
    sb3-dbc export RUN cheetah-dbc --n-eval-episodes 10 --video   # + results.json, model-index, replay.mp4
    sb3-dbc enjoy --exported cheetah-dbc --n-episodes 10   # evaluate an exported folder (no pickle read)
    sb3-dbc push cheetah-dbc --repo-id ORG/NAME           # to the Hugging Face Hub (then --exported hf://ORG/NAME)
    sb3-dbc plot -f logs --algos dbcsac sac --env sb3_dbc/cheetah-run-v0 --output curves.png --csv final.csv
    sb3-dbc envs                                       # list the registered sb3_dbc/* ids
    sb3-dbc demo --output demo_output                  # what `make demo` runs
    sb3-dbc sweep zoo_configs/sweeps/smoke.yml [--address auto]   # a grid of train runs on Ray (docs/sweeps.md)

``train`` and ``enjoy`` hand their flags to rl_zoo3 2.9 unchanged (``sb3-dbc train -h`` lists them); before that
the command checks the algorithm, env id, config file and config entry and stops with a message (exit code 2)
instead of a traceback. ``train`` does the same for a ``-params`` / ``--env-kwargs`` item that is not
``name:value`` with a Python value (``render_quality:"'fast'"``), for ``-n`` below 1, and for a hyperparameter
(config entry, ``-params``) or env keyword argument (``env_kwargs``, ``--env-kwargs``) that the model or env
refuses while being built, before any training step; a refused run writes nothing. ``plot`` leaves out, with a
warning, run folders without evaluations (a crashed run).
Differences from ``python -m rl_zoo3.train`` are listed in the docstring of sb3_dbc.zoo.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Sequence

from sb3_dbc.cli.commands import (
    PROG,
    CLIError,
    enjoy_command,
    envs_command,
    export_command,
    plot_command,
    push_command,
    train_command,
)
from sb3_dbc.cli.demo import demo_command
from sb3_dbc.cli.sweep import sweep_command

# ----------------------------------------------------------------------------------------------------------------
# Entry point
# ----------------------------------------------------------------------------------------------------------------


COMMANDS: dict[str, Callable[[Sequence[str]], int]] = {
    "train": train_command,
    "enjoy": enjoy_command,
    "plot": plot_command,
    "envs": envs_command,
    "demo": demo_command,
    "export": export_command,
    "push": push_command,
    "sweep": sweep_command,
}


def main(argv: Sequence[str] | None = None) -> int:
    """
    Run one ``sb3-dbc`` command.

    :param argv: arguments without the program name (default: ``sys.argv[1:]``).
    :return: the exit code (2 for bad input, with a one-line message on stderr).
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        usage = __doc__.replace("``", "").replace("\n\n::\n\n", "\n\n").strip()
        print(f"{usage}\n\n`{PROG} <command> -h` for each command's flags.")
        return 0 if argv else 2
    if argv[0] == "--version":
        from sb3_dbc import __version__

        print(f"{PROG} {__version__}")
        return 0
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        print(f"{PROG}: error: unknown command {command!r}; commands: {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    from sb3_dbc.common.allocator import tune_cpu_allocator

    tune_cpu_allocator()  # the command owns its process: freed tensors stay for the next gradient step
    try:
        return COMMANDS[command](rest)
    except CLIError as error:
        print(f"{PROG} {command}: error: {error}", file=sys.stderr)
        return 2
