"""The plain-JSON side of an exported folder: its file names, the classes it may name, and how values, spaces and
tensors are written (the checks a reader runs on a folder are in :mod:`sb3_dbc.sharing.folder_checks`).

A class is written as ``{"__class__": "module.QualName"}`` and read back by looking that text up in
:func:`allowed_classes` (classes this package has already imported): reading a config never imports a module.
Tuples are ``{"__tuple__": [...]}`` (SB3 tells ``train_freq=(4, "episode")`` from a list by its type), the floats
JSON has no number for are ``{"__float__": "inf"}``, and a Box's bounds are one number when every entry is the same
(an image's 0 and 255) or the flat list of its entries.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import SAC
from torch import nn

from sb3_dbc.common.torch_layers import MlpEncoder, MultiInputEncoder, PixelEncoder
from sb3_dbc.objective_sac.policies import MlpPolicy, MultiInputPolicy, ObjectiveSACPolicy
from sb3_dbc.objective_sac.saving import class_path
from sb3_dbc.objectives import OBJECTIVES

#: ``config.json``'s ``format`` and the layout version this package writes and reads.
FORMAT = "sb3-dbc-exported-policy"
FORMAT_VERSION = 1
CONFIG_FILE = "config.json"
WEIGHTS_FILE = "model.safetensors"
CARD_FILE = "README.md"
#: What ``export_policy(..., evaluate=N)`` measured (the keys of huggingface_sb3's ``results.json``).
RESULTS_FILE = "results.json"
#: One deterministic episode, recorded by ``export_policy(..., video=True)``.
REPLAY_FILE = "replay.mp4"
#: The list of every other file of the folder with its size and sha256 (see
#: :func:`~sb3_dbc.sharing.folder_checks.check_manifest`).
MANIFEST_FILE = "manifest.json"
#: Activations and optimizers a policy's kwargs may name (SB3's defaults and the common alternatives).
ALLOWED_TORCH_CLASSES: tuple[type, ...] = (
    nn.ReLU,
    nn.Tanh,
    nn.ELU,
    nn.LeakyReLU,
    nn.GELU,
    nn.SiLU,
    nn.Mish,
    nn.Sigmoid,
    nn.Softplus,
    nn.Identity,
    th.optim.Adam,
    th.optim.AdamW,
    th.optim.SGD,
    th.optim.RMSprop,
)
#: Box dtypes a config may name (``np.dtype`` of one of these names runs no code).
SPACE_DTYPES = (
    "uint8",
    "int8",
    "int16",
    "int32",
    "int64",
    "uint16",
    "uint32",
    "uint64",
    "float16",
    "float32",
    "float64",
    "bool",
)
_MARKERS = ("__class__", "__tuple__", "__float__")


class ExportError(ValueError):
    """An exported folder that cannot be written or read: the message names the file, the entry and the problem."""


def method_classes() -> list[type[SAC]]:
    """The sb3-dbc methods: ObjectiveSAC and its subclasses defined in sb3-dbc (DBCSAC, the baselines).

    Found among SAC's subclasses, all imported with :mod:`sb3_dbc`, rather than imported here: the methods' own
    ``from_exported`` imports this package, and imports run one way.
    """
    found: list[type[SAC]] = []
    stack = list(SAC.__subclasses__())
    while stack:
        cls = stack.pop()
        stack.extend(cls.__subclasses__())
        if cls.__module__.split(".")[0] == "sb3_dbc" and hasattr(cls, "objective_class") and cls not in found:
            found.append(cls)
    return sorted(found, key=class_path)


#: The classes' paths before 0.1.0 renamed them (folders exported before still name them).
RENAMED_CLASSES: dict[str, type] = {
    "sb3_dbc.objective_sac.policies.DBCPolicy": ObjectiveSACPolicy,
    "sb3_dbc.common.torch_layers.DBCEncoder": PixelEncoder,
    "sb3_dbc.common.torch_layers.DBCMlpEncoder": MlpEncoder,
    "sb3_dbc.common.torch_layers.DBCMultiInputEncoder": MultiInputEncoder,
    # torch_layers became a package: the encoders' paths when it was one module.
    "sb3_dbc.common.torch_layers.PixelEncoder": PixelEncoder,
    "sb3_dbc.common.torch_layers.MlpEncoder": MlpEncoder,
    "sb3_dbc.common.torch_layers.MultiInputEncoder": MultiInputEncoder,
}


def allowed_classes(extra_classes: Iterable[type] = ()) -> dict[str, type]:
    """The classes an exported folder may name, by ``"module.QualName"``: the sb3-dbc methods (ObjectiveSAC, DBCSAC,
    the baselines: :func:`method_classes`), policies, encoders and objectives, the torch activations and optimizers of
    :data:`ALLOWED_TORCH_CLASSES`, and ``extra_classes`` (a caller's own objective or encoder, given as classes).

    :param extra_classes: more classes to allow
    :raises ExportError: an entry of ``extra_classes`` is not a class
    """
    classes: list[type] = [*method_classes(), ObjectiveSACPolicy, MlpPolicy, MultiInputPolicy]
    classes += [PixelEncoder, MlpEncoder, MultiInputEncoder, *OBJECTIVES.values(), *ALLOWED_TORCH_CLASSES]
    for cls in extra_classes:
        if not isinstance(cls, type):
            raise ExportError(f"extra_classes must hold classes, got {cls!r} ({type(cls).__name__})")
        classes.append(cls)
    return {**{class_path(cls): cls for cls in classes}, **RENAMED_CLASSES}


# ----------------------------------------------------------------------------------------------------------------
# Values
# ----------------------------------------------------------------------------------------------------------------


def value_to_json(value: Any, where: str, classes: Mapping[str, type]) -> Any:
    """``value`` as plain JSON (see the module docs), for ``json.dumps(..., allow_nan=False)``.

    :param value: a hyperparameter, policy or env keyword argument
    :param where: its name in messages, e.g. ``"policy_kwargs['activation_fn']"``
    :param classes: the classes it may name (:func:`allowed_classes`)
    :raises ExportError: a class outside ``classes``, or a value JSON cannot hold (a function, an object)
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)) and not isinstance(value, np.bool_):
        return int(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else {"__float__": repr(value)}
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, type):
        name = class_path(value)
        if classes.get(name) is not value:
            raise ExportError(
                f"{where} is the class {name}, which an exported folder may not name (it allows sb3-dbc's methods, "
                "policies, encoders and objectives and torch's usual activations and optimizers): pass it in "
                "extra_classes=[...] here and to load_policy"
            )
        return {"__class__": name}
    if isinstance(value, tuple):
        return {"__tuple__": [value_to_json(item, f"{where}[{i}]", classes) for i, item in enumerate(value)]}
    if isinstance(value, list):
        return [value_to_json(item, f"{where}[{i}]", classes) for i, item in enumerate(value)]
    if isinstance(value, Mapping):
        result = {}
        for key, item in value.items():
            if not isinstance(key, str) or key in _MARKERS:
                raise ExportError(f"{where} has the key {key!r}: an exported config holds dicts with string keys only")
            result[key] = value_to_json(item, f"{where}[{key!r}]", classes)
        return result
    raise ExportError(
        f"{where} is {value!r} ({type(value).__name__}), which cannot be written as plain JSON (numbers, strings, "
        "lists, dicts and allowed classes only)"
    )


def value_from_json(value: Any, where: str, classes: Mapping[str, type]) -> Any:
    """The inverse of :func:`value_to_json`; a class name is looked up in ``classes``, never imported.

    :raises ExportError: a class outside ``classes`` or a marker with a bad value
    """
    if isinstance(value, list):
        return [value_from_json(item, f"{where}[{i}]", classes) for i, item in enumerate(value)]
    if not isinstance(value, dict):
        return value
    if len(value) == 1 and next(iter(value)) in _MARKERS:
        (marker, content) = next(iter(value.items()))
        if marker == "__class__":
            if not isinstance(content, str) or content not in classes:
                raise ExportError(
                    f"{CONFIG_FILE}: {where} names the class {content!r}, which is not on the allow-list of an exported "
                    "folder (sb3-dbc's methods, policies, encoders and objectives, torch's usual activations and "
                    "optimizers); refused without importing it (a class of your own: pass it in extra_classes=[...])"
                )
            return classes[content]
        if marker == "__tuple__" and isinstance(content, list):
            return tuple(value_from_json(item, f"{where}[{i}]", classes) for i, item in enumerate(content))
        if marker == "__float__" and content in ("inf", "-inf", "nan"):
            return float(content)
        raise ExportError(f"{CONFIG_FILE}: {where} is {value!r}, not a valid {marker} entry")
    return {key: value_from_json(item, f"{where}[{key!r}]", classes) for key, item in value.items()}


# ----------------------------------------------------------------------------------------------------------------
# Spaces
# ----------------------------------------------------------------------------------------------------------------


def _bound_to_json(array: np.ndarray) -> Any:
    flat = array.reshape(-1)
    if flat.size and np.all(flat == flat[0]):
        return value_to_json(flat[0].item(), "bound", {})
    return {"values": [value_to_json(item, "bound", {}) for item in flat.tolist()]}


def _bound_from_json(value: Any, shape: tuple[int, ...], dtype: np.dtype, where: str) -> np.ndarray:
    if isinstance(value, dict) and "values" in value and len(value) == 1:
        items = [value_from_json(item, where, {}) for item in value["values"]]
        if len(items) != int(np.prod(shape)):
            raise ExportError(
                f"{CONFIG_FILE}: {where} has {len(items)} values, its shape {list(shape)} needs {np.prod(shape)}"
            )
        return np.asarray(items, dtype=dtype).reshape(shape)
    number = value_from_json(value, where, {})
    if isinstance(number, bool) or not isinstance(number, (int, float)):
        raise ExportError(f"{CONFIG_FILE}: {where} must be a number or {{'values': [...]}}, got {value!r}")
    return np.full(shape, number, dtype=dtype)


def space_to_json(space: spaces.Space, where: str) -> dict[str, Any]:
    """A Box or a Dict of Boxes (what the policies read) as plain JSON.

    :raises ExportError: another kind of space
    """
    if isinstance(space, spaces.Box):
        return {
            "type": "Box",
            "shape": list(space.shape),
            "dtype": str(space.dtype),
            "low": _bound_to_json(space.low),
            "high": _bound_to_json(space.high),
        }
    if isinstance(space, spaces.Dict):
        return {
            "type": "Dict",
            "spaces": [[key, space_to_json(sub, f"{where}[{key!r}]")] for key, sub in space.spaces.items()],
        }
    raise ExportError(f"{where} is {space}: an exported policy reads Box or Dict-of-Box observations only")


def space_from_json(value: Any, where: str) -> spaces.Space:
    """The space :func:`space_to_json` wrote.

    :raises ExportError: not a Box or Dict entry of that form
    """
    if not isinstance(value, dict) or value.get("type") not in ("Box", "Dict"):
        raise ExportError(f"{CONFIG_FILE}: {where} must be a Box or Dict space entry, got {str(value)[:120]}")
    if value["type"] == "Dict":
        entries = value.get("spaces")
        if not isinstance(entries, list) or not all(
            isinstance(e, list) and len(e) == 2 and isinstance(e[0], str) for e in entries
        ):
            raise ExportError(f"{CONFIG_FILE}: {where}['spaces'] must be a list of [key, space] pairs")
        return spaces.Dict({key: space_from_json(sub, f"{where}[{key!r}]") for key, sub in entries})
    shape, dtype = value.get("shape"), value.get("dtype")
    if not isinstance(shape, list) or not all(isinstance(n, int) and not isinstance(n, bool) and n >= 0 for n in shape):
        raise ExportError(f"{CONFIG_FILE}: {where}['shape'] must be a list of integers >= 0, got {shape!r}")
    if dtype not in SPACE_DTYPES:
        raise ExportError(f"{CONFIG_FILE}: {where}['dtype'] is {dtype!r}; accepted: {', '.join(SPACE_DTYPES)}")
    dtype = np.dtype(dtype)
    low = _bound_from_json(value.get("low"), tuple(shape), dtype, f"{where}['low']")
    high = _bound_from_json(value.get("high"), tuple(shape), dtype, f"{where}['high']")
    return spaces.Box(low, high, tuple(shape), dtype)


def shapes_text(shapes: Sequence[int]) -> str:
    """``[8, 32]``, as messages write a tensor shape."""
    return f"[{', '.join(map(str, shapes))}]"


def unique_state(module: nn.Module) -> tuple[dict[str, th.Tensor], dict[str, str]]:
    """``module``'s state dict without the entries that are the same tensor under a second name, and those names.

    DBC's actor reads the critic's conv trunk: the policy's state dict names each trunk tensor twice
    (``actor.features_extractor.trunk.*`` and ``critic.features_extractor.trunk.*``), and safetensors stores a
    tensor once. The second name of each is an alias of the first.

    :return: ``(tensors by name, {alias: the name it repeats})``
    """
    seen: dict[tuple[Any, ...], str] = {}
    unique: dict[str, th.Tensor] = {}
    aliases: dict[str, str] = {}
    for name, tensor in module.state_dict().items():
        key = (
            tensor.untyped_storage().data_ptr(),
            tensor.storage_offset(),
            tuple(tensor.shape),
            tensor.stride(),
            tensor.dtype,
        )
        if tensor.numel() and key in seen:
            aliases[name] = seen[key]
        else:
            seen[key] = name
            unique[name] = tensor
    return unique, aliases
