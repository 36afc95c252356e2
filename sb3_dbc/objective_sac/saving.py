"""What ObjectiveSAC's ``load`` checks before SB3 rebuilds a model from a zip: that the file is a whole model zip, and
that the class loading it is the one that saved it (or a subclass training the same objective).

SB3's own ``load`` assumes both: a truncated zip fails with ``AssertionError: No data found`` (the outer archive's
directory is gone, and Python's zip reader finds the directory of a ``.pth`` file stored inside it), and a zip of
another algorithm fails deep in a constructor (``unexpected keyword argument 'aux_objective_class'``). These
functions read only the zip's ``data`` entry (JSON) and unpickle at most the policy class and the objective.
"""

from __future__ import annotations

import base64
import importlib
import io
import json
import os
import pathlib
import zipfile
import zlib
from typing import Any

import cloudpickle

#: The saved attribute that names the class that saved a zip (``"module.QualName"``).
SAVED_CLASS_KEY = "_saved_class"
#: Errors of a zip or ``.pth`` file whose bytes are cut or damaged.
CORRUPT_ERRORS = (zipfile.BadZipFile, zlib.error, EOFError, json.JSONDecodeError, UnicodeDecodeError)
#: Stable-Baselines3 / sb3-contrib algorithm names where the module name is not the upper-cased class name.
_ALGORITHM_NAMES = {"crossq": "CrossQ", "ppo_recurrent": "RecurrentPPO", "ppo_mask": "MaskablePPO"}


def class_path(cls: type) -> str:
    """``"module.QualName"`` of a class, as stored under :data:`SAVED_CLASS_KEY`."""
    return f"{cls.__module__}.{cls.__qualname__}"


def describe(path: Any) -> str:
    """How a message names the file: its path, or the kind of file object."""
    return repr(os.fspath(path)) if isinstance(path, (str, os.PathLike)) else f"the file object {path!r}"


def _resolve(path: str | os.PathLike) -> pathlib.Path:
    # SB3's open_path: the path as given, else with ".zip" appended.
    given = pathlib.Path(path)
    for candidate in (given, pathlib.Path(f"{given}.zip")):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"No model zip at {os.fspath(path)!r} (nor at {os.fspath(path)!r} + '.zip')")


def read_saved_data(path: str | os.PathLike | io.BufferedIOBase) -> tuple[dict[str, Any], Any]:
    """The raw JSON of a model zip's ``data`` entry (nothing unpickled) and the path or file to load from.

    :param path: a path (with or without ``.zip``) or a seekable file object (left at its start position)
    :return: ``(data, path)``: the path resolved as SB3 resolves it
    :raises ValueError: the file is truncated, corrupt or not a model zip saved by ``save()``
    """
    if isinstance(path, (str, os.PathLike)):
        path = _resolve(path)
    elif not (hasattr(path, "seek") and hasattr(path, "seekable") and path.seekable()):
        return {}, path  # an unseekable stream can be read once only: SB3 reads it unchecked
    start = None if isinstance(path, pathlib.Path) else path.tell()
    try:
        with zipfile.ZipFile(path) as archive:
            names = archive.namelist()
            if "data" not in names or "policy.pth" not in names:
                # A cut-off zip loses its directory; the zip reader may then find the one of a .pth file stored inside.
                raise ValueError(
                    f"Cannot load {describe(path)}: the file is truncated or is not a model zip written by save() (no "
                    "'data' and 'policy.pth' entries found)"
                )
            data = json.loads(archive.read("data").decode())
    except CORRUPT_ERRORS as error:
        raise ValueError(
            f"Cannot load {describe(path)}: the file is truncated, corrupt or not a model zip written by save() ({error})"
        ) from error
    finally:
        if start is not None:
            path.seek(start)  # type: ignore[union-attr]
    return data, path


def _unpickle(entry: Any) -> Any:
    """The object of a cloudpickled ``data`` entry, or ``None`` if it cannot be rebuilt here."""
    try:
        return cloudpickle.loads(base64.b64decode(entry[":serialized:"].encode()))
    except Exception:  # a class of a package not installed here, a pickle of another Python: only a hint is lost
        return None


def _import_class(path: str) -> type | None:
    module_name, _, name = path.rpartition(".")
    try:
        return getattr(importlib.import_module(module_name), name)
    except (ImportError, AttributeError, ValueError):
        return None


def _other_algorithm(policy_module: str, data: dict[str, Any]) -> str:
    """A best guess at the algorithm that saved a zip, from its policy's module and its saved settings."""
    package, _, rest = policy_module.partition(".")
    algo, _, last = rest.partition(".")
    if policy_module == "stable_baselines3.common.policies":
        return "stable_baselines3.PPO" if "clip_range" in data else "stable_baselines3.A2C"
    if last == "policies" and algo:
        if algo == "td3" and data.get("policy_delay") == 1 and data.get("target_noise_clip") == 0.0:
            return f"{package}.DDPG"  # DDPG is TD3 with these settings
        return f"{package}.{_ALGORITHM_NAMES.get(algo, algo.upper())}"
    return f"the algorithm whose policy comes from {policy_module}"


def _same_objective_classes(root: type, objective: type) -> list[str]:
    found, stack = [], list(root.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        if cls.objective_class is objective:
            found.append(cls.__name__)
    return sorted(set(found))


def check_saved_class(cls: type, data: dict[str, Any], path: Any, policy_base: type, root: type) -> None:
    """Refuse a zip that ``cls`` cannot rebuild: one saved by another algorithm, or by a sibling method.

    ``cls`` loads a zip saved by ``cls`` itself or by a class it derives from that trains the same objective (a user's
    subclass of DBCSAC loads DBCSAC zips). Zips that name no saving class, or one that cannot be imported here, are
    told apart by their policy (an sb3-dbc :class:`ObjectiveSACPolicy` or not) and their objective.

    :param cls: the class whose ``load`` was called
    :param data: the zip's raw ``data`` JSON (:func:`read_saved_data`)
    :param path: the file, for the message
    :param policy_base: :class:`~sb3_dbc.objective_sac.ObjectiveSACPolicy`
    :param root: :class:`~sb3_dbc.ObjectiveSAC`
    :raises ValueError: naming the class that saved the zip and the one to load it with
    """
    if not data:
        return  # an unseekable stream: nothing was read
    where = describe(path)
    saved = data.get(SAVED_CLASS_KEY)
    saved_class = _import_class(saved) if isinstance(saved, str) else None
    if saved_class is not None:
        if not (issubclass(cls, saved_class) and cls.objective_class is saved_class.objective_class):
            name = saved_class.__name__
            raise ValueError(f"{where} was saved by {name} ({saved}), not by {cls.__name__}: load it with {name}.load(...)")
        return
    # No saving class named, or one not importable here (a script's own subclass): the policy and the objective
    # tell what can be loaded.
    policy_entry = data.get("policy_class")
    if not isinstance(policy_entry, dict):
        raise ValueError(f"Cannot load {where}: its data has no policy class; it is not a model zip written by save()")
    policy_class = _unpickle(policy_entry)
    policy_module = getattr(policy_class, "__module__", None) or str(policy_entry.get("__module__", "?"))
    if isinstance(policy_class, type):
        other = not issubclass(policy_class, policy_base)
    else:  # it cannot be unpickled here: only a policy of SB3's own packages is known to be another algorithm's
        other = policy_module.startswith(("stable_baselines3.", "sb3_contrib."))
    if other:
        algorithm = _other_algorithm(policy_module, data)
        policy_name = f"{policy_module}.{policy_class.__qualname__}" if isinstance(policy_class, type) else policy_module
        load_with = f"{algorithm}.load(...)" if not algorithm.startswith("the ") else "that algorithm's load()"
        raise ValueError(
            f"{where} was saved by {algorithm} (its policy is {policy_name}), not by {cls.__name__}, an sb3-dbc "
            f"method: load it with {load_with}"
        )
    # An sb3-dbc zip: its objective must be the one cls trains.
    objective = _unpickle(data["objective"]) if isinstance(data.get("objective"), dict) else None
    if cls.objective_class is not None and isinstance(objective, type) and objective is not cls.objective_class:
        classes = _same_objective_classes(root, objective) or [root.__name__]
        raise ValueError(
            f"{where} was saved by a method training {objective.__name__}, not by {cls.__name__} (which trains "
            f"{cls.objective_class.__name__}): load it with {' or '.join(f'{name}.load(...)' for name in classes)}"
        )
