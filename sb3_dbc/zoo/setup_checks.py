"""A refused setup: which errors are the package's input checks, what they become, and the folders to clean up."""

from __future__ import annotations

import importlib
import inspect
import linecache
import re
import shutil
from pathlib import Path
from typing import Any

import sb3_dbc
from sb3_dbc.common.checks import close_match_hint

__all__ = [
    "PACKAGE_DIR",
    "SetupError",
    "check_behind",
    "entry_point_parameters",
    "is_input_check",
    "missing_folders",
    "remove_created_folders",
    "unknown_keyword_hint",
]

#: Folder of the sb3_dbc package: input checks are the errors raised from code inside it.
PACKAGE_DIR = Path(sb3_dbc.__file__).resolve().parent


class SetupError(ValueError):
    """A hyperparameter or env keyword argument refused while an experiment is set up (before any training)."""


def is_input_check(error: BaseException) -> bool:
    """
    Whether ``error`` is one of the package's own argument checks rather than a bug.

    :param error: an exception that was raised (it must carry its traceback).
    :return: ``True`` if it is a ``ValueError`` / ``TypeError`` raised by an explicit ``raise`` statement in the
        sb3_dbc package (every check of :mod:`sb3_dbc.common.checks` and the constructors' own checks). A
        ``TypeError`` from an operation inside the package, or any error raised in torch, numpy or gymnasium,
        is not a check: it keeps its traceback.
    """
    if not isinstance(error, (ValueError, TypeError)) or error.__traceback__ is None:
        return False
    innermost = error.__traceback__
    while innermost.tb_next is not None:
        innermost = innermost.tb_next
    filename = Path(innermost.tb_frame.f_code.co_filename).resolve()
    line = linecache.getline(str(filename), innermost.tb_lineno).strip()
    return filename.is_relative_to(PACKAGE_DIR) and line.startswith("raise ")


def entry_point_parameters(entry_point: Any) -> tuple[Any, list[inspect.Parameter]] | None:
    """An env's entry point and the parameters of its signature.

    :param entry_point: a callable, or a ``"module:name"`` string as Gymnasium registers it
    :return: ``(the callable, its parameters)``, or ``None`` if it cannot be imported or inspected
    """
    if isinstance(entry_point, str):
        module, _, name = entry_point.partition(":")
        try:
            entry_point = getattr(importlib.import_module(module), name)
        except (ImportError, AttributeError):
            return None
    try:
        return entry_point, list(inspect.signature(entry_point).parameters.values())
    except (TypeError, ValueError):
        return None


def unknown_keyword_hint(error: BaseException, entry_point: Any) -> str | None:
    # Python's own "f() got an unexpected keyword argument 'x'": name the accepted ones, with a close match.
    if not isinstance(error, TypeError):
        return None
    match = re.search(r"got an unexpected keyword argument '(\w+)'", str(error))
    if match is None:
        return None
    resolved = entry_point_parameters(entry_point)
    if resolved is None:
        return None
    accepted = sorted(p.name for p in resolved[1] if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD))
    name = match.group(1)
    return f"unknown env keyword argument {name!r}{close_match_hint(name, accepted)}; accepted: {', '.join(accepted)}"


def check_behind(error: BaseException) -> BaseException | None:
    """The package's own check behind ``error`` where Gymnasium re-raised it.

    ``gym.make`` turns a ``TypeError`` of the env creator into a new one of the same type, ``"<message> was raised
    from the environment creator for <id> with kwargs (...)"``, raised from its own code (so not recognised by
    :func:`is_input_check`), with the original as its context.

    :param error: an error raised while an env was made
    :return: the original error if it is one of the package's checks, else ``None``
    """
    original = error.__context__
    if original is None or type(original) is not type(error) or not str(error).startswith(str(original)):
        return None
    return original if is_input_check(original) else None


def missing_folders(folder: Path) -> list[Path]:
    """``folder`` and those of its parents that do not exist yet, innermost first."""
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    return missing


def remove_created_folders(created: list[Path]) -> None:
    """Remove what a failed setup wrote: the run folder (it did not exist before the setup: everything in it is the
    setup's: config folder, monitor files), then each parent it created, only while it is empty."""
    if not created:
        return
    shutil.rmtree(created[0], ignore_errors=True)
    for folder in created[1:]:
        try:
            folder.rmdir()
        except OSError:  # not empty (another run wrote into it meanwhile) or already gone
            return
