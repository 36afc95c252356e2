"""What the ``sb3-dbc`` commands share: the program name, the error type of bad input, the shipped configs, the
checks of an algorithm, an env id and a config file, and reading a few flags before rl_zoo3 parses them."""

from __future__ import annotations

import argparse
import difflib
import importlib
import importlib.util
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import yaml

PROG = "sb3-dbc"
#: Algorithm used when ``--algo`` is not given (rl_zoo3's own default is ppo).
DEFAULT_ALGO = "dbcsac"
#: Configs shipped in the repository (next to the package in a source checkout / editable install).
CONFIG_DIR = Path(__file__).resolve().parents[3] / "zoo_configs"


class CLIError(ValueError):
    """Bad command-line input: printed as ``sb3-dbc <command>: error: <message>``, exit code 2."""


# ----------------------------------------------------------------------------------------------------------------
# Checks shared by train and enjoy
# ----------------------------------------------------------------------------------------------------------------


def check_algo(algo: str) -> None:
    """:raises CLIError: if ``algo`` is not in rl_zoo3's ``ALGOS`` (the message lists the known ones)."""
    from rl_zoo3.utils import ALGOS

    if algo not in ALGOS:
        raise CLIError(f"unknown algorithm {algo!r}; known algorithms: {', '.join(sorted(ALGOS))}")


def check_env_id(env_id: str) -> None:
    """:raises CLIError: if ``env_id`` is not registered with Gymnasium (the message suggests close ids)."""
    import gymnasium as gym

    if env_id in gym.registry:
        return
    from sb3_dbc.envs.registration import DISTRACTOR_ID_KWARGS
    from sb3_dbc.zoo import base_env_ids

    close = difflib.get_close_matches(env_id, list(gym.registry), n=3, cutoff=0.6)
    examples = [name for name in base_env_ids() if any(key in name for key in ("cheetah-run", "walker-walk"))]
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    variants = ", ".join(f"'-{infix}-v0'" for infix in DISTRACTOR_ID_KWARGS)
    raise CLIError(
        f"environment id {env_id!r} is not registered with Gymnasium{hint}. sb3_dbc registers "
        f"'sb3_dbc/<domain>-<task>-v0' for every dm-control task, plus the variants {variants} (a distractor kind "
        f"or a difficulty preset; e.g. {', '.join(examples)}); `{PROG} envs` lists them all. Ids from another "
        "package need --gym-packages <module>."
    )


def load_yaml(path: Path) -> Any:
    try:
        with open(path) as file:
            return yaml.safe_load(file)
    except yaml.YAMLError as error:
        raise CLIError(f"config file {path} is not valid YAML: {error}") from error


def resolve_config(algo: str, conf: str | None) -> tuple[str, bool]:
    """
    Find the hyperparameter file ``train`` will read.

    :param algo: algorithm name.
    :param conf: the ``-conf`` value, or ``None``.
    :return: the path or module name, and whether it has to be added to rl_zoo3's arguments (no ``-conf`` given:
        rl_zoo3's packaged ``hyperparams/<algo>.yml`` if it exists, else this repository's
        ``zoo_configs/<algo>.yml``).
    :raises CLIError: if the file does not exist.
    """
    if conf is None:
        import rl_zoo3

        packaged = Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
        if packaged.is_file():
            return str(packaged), False
        ours = CONFIG_DIR / f"{algo}.yml"
        if ours.is_file():
            return str(ours), True
        raise CLIError(f"no hyperparameter file for {algo!r}: pass one with -conf (e.g. -conf zoo_configs/{algo}.yml)")
    if conf.endswith((".yml", ".yaml", ".py")):
        if not Path(conf).is_file():
            raise CLIError(f"config file {conf} does not exist (resolved to {Path(conf).resolve()})")
    elif importlib.util.find_spec(conf.split(".")[0]) is None:
        raise CLIError(f"config {conf!r} is neither a .yml/.yaml/.py file nor an importable Python module")
    return conf, False


def check_config_entry(conf: str, env_id: str) -> None:
    """
    Check that a YAML config has an entry for ``env_id`` (or rl_zoo3's ``default`` fallback) and that the entry's
    ``env_kwargs`` / ``eval_env_kwargs`` are mappings. Python configs are left to rl_zoo3.

    :raises CLIError: naming the env and listing the file's entries.
    """
    if not conf.endswith((".yml", ".yaml")):
        return
    content = load_yaml(Path(conf))
    if not isinstance(content, dict):
        raise CLIError(f"config file {conf} must map env ids to hyperparameters, got {type(content).__name__}")
    entry = content.get(env_id, content.get("default"))
    if entry is None:
        keys = sorted(map(str, content))
        shown = ", ".join(keys[:25]) + (f", ... ({len(keys)} in all)" if len(keys) > 25 else "")
        raise CLIError(f"config file {conf} has no entry for env {env_id!r} (and no 'default' entry); its entries: {shown}")
    if not isinstance(entry, dict):
        raise CLIError(f"entry {env_id!r} of {conf} must be a mapping of hyperparameters, got {entry!r}")
    for key in ("env_kwargs", "eval_env_kwargs"):
        if entry.get(key) is not None and not isinstance(entry[key], dict):
            raise CLIError(f"{key} of entry {env_id!r} in {conf} must be a mapping, got {entry[key]!r}")


def _import_gym_packages(packages: Sequence[str]) -> None:
    for package in packages:
        try:
            importlib.import_module(package)
        except ImportError as error:
            raise CLIError(f"--gym-packages: cannot import {package!r}: {error}") from error


def _peek(argv: Sequence[str], *options: tuple[tuple[str, ...], dict[str, Any]]) -> argparse.Namespace:
    # Read the few flags we check without consuming anything: rl_zoo3 parses the full list afterwards.
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    for flags, kwargs in options:
        parser.add_argument(*flags, **kwargs)
    known, _ = parser.parse_known_args(list(argv))
    return known


def _wants_help(argv: Sequence[str]) -> bool:
    return "-h" in argv or "--help" in argv


def _register_env_ids_quietly() -> list[str]:
    # Every sb3_dbc id (distractor variants and highway included) comes from sb3_dbc.envs.registration, without the
    # zoo extra: plotting looks default action repeats up by id, and `envs` lists them.
    from sb3_dbc.envs.registration import register_env_ids

    return register_env_ids()
