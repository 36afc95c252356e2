"""What a model zip (or a ``.pkl`` file) would import and call when loaded, read without loading it.

A pickle is a small program: its ``GLOBAL`` / ``STACK_GLOBAL`` / ``INST`` opcodes import any attribute of any module
and ``REDUCE`` calls it, so ``DBCSAC.load()`` of a stranger's zip (its ``data`` entries are cloudpickled) or
``load_replay_buffer()`` of a stranger's ``.pkl`` runs whatever the stranger wrote. :func:`inspect_zip` walks the
opcodes with :mod:`pickletools` (nothing is unpickled, nothing is imported) and lists every module attribute they
name.
"""

from __future__ import annotations

import _compat_pickle
import base64
import binascii
import collections
import io
import json
import os
import pickletools
import zipfile
from dataclasses import dataclass
from pathlib import Path

from sb3_dbc.sharing.config import ExportError

#: Modules whose attributes a zip written by SB3 / sb3-dbc names (its spaces, schedules, policy and network
#: classes, numpy arrays, torch tensors): a module equal to one of these or inside it.
USUAL_MODULES = (
    "sb3_dbc",
    "stable_baselines3",
    "gymnasium.spaces",
    "numpy",
    "collections",
    "copyreg",
    "_codecs",
    "torch._utils",
    "torch.nn.modules",
    "torch.optim",
)
#: Attributes of ``torch`` and ``builtins`` such a zip names (storages, dtypes, plain containers), and rl_zoo3's
#: schedule class (``sb3-dbc train`` with a ``lin_<value>`` learning rate: a plain object, rebuilt from its fields).
USUAL_NAMES = {
    "torch": {"Size", "device", "dtype", "float32", "float64", "bfloat16", "float16", "int64", "int32", "uint8", "bool"},
    "builtins": {"set", "frozenset", "slice", "complex", "bytearray", "range", "object"},
    "rl_zoo3.utils": {"SimpleLinearSchedule"},
}
_STRING_OPS = {"STRING", "BINSTRING", "SHORT_BINSTRING", "UNICODE", "BINUNICODE", "SHORT_BINUNICODE", "BINUNICODE8"}
_GET_OPS = {"GET", "BINGET", "LONG_BINGET"}
_PUT_OPS = {"PUT", "BINPUT", "LONG_BINPUT"}
#: How ``load()`` reads each kind of entry.
CLOUDPICKLE = "cloudpickle (SB3's load)"
TORCH_WEIGHTS_ONLY = "torch.load(weights_only=True) (SB3's load)"
PICKLE = "pickle"


@dataclass(frozen=True)
class PickleImport:
    """One module attribute a pickle names (imports when unpickled; a ``REDUCE`` after it calls it).

    :param entry: where: ``"data['policy_class']"``, ``"policy.pth"``, or the ``.pkl`` file's name
    :param module: the module imported
    :param name: the attribute taken from it
    :param loader: what reads that entry when the file is loaded
    """

    entry: str
    module: str
    name: str
    loader: str

    @property
    def qualified_name(self) -> str:
        """``module.name``."""
        return f"{self.module}.{self.name}"

    @property
    def usual(self) -> bool:
        """Whether zips of SB3 and sb3-dbc name it (see :data:`USUAL_MODULES`); an unusual import deserves a look
        before the file is loaded, and a usual one is no proof of safety."""
        if self.module in USUAL_NAMES:
            return self.name in USUAL_NAMES[self.module] or (self.module == "torch" and self.name.endswith("Storage"))
        return any(self.module == usual or self.module.startswith(f"{usual}.") for usual in USUAL_MODULES)


@dataclass(frozen=True)
class ZipInspection:
    """What :func:`inspect_zip` found.

    :param path: the file inspected
    :param imports: every module attribute its pickles name, in order
    :param errors: entries that are not a complete pickle (a damaged file, or one built to confuse readers)
    """

    path: str
    imports: tuple[PickleImport, ...]
    errors: tuple[str, ...]

    @property
    def unusual(self) -> tuple[PickleImport, ...]:
        """The imports a zip of SB3 or sb3-dbc does not name: code that would run, or a function rebuilt from
        bytecode (cloudpickle's ``_make_function``: a lambda schedule, for one)."""
        return tuple(item for item in self.imports if not item.usual)

    def __str__(self) -> str:
        lines = [f"{self.path}: {len(self.imports)} imports its pickles would run on loading (nothing was unpickled)"]
        for item in self.imports:
            lines.append(f"  {item.entry} [{item.loader}]: {item.qualified_name}{'' if item.usual else '   <- UNUSUAL'}")
        lines += [f"  {error}   <- UNREADABLE" for error in self.errors]
        unusual = {item.qualified_name for item in self.unusual}
        if unusual or self.errors:
            lines.append(
                f"{len(unusual)} unusual imports and {len(self.errors)} unreadable entries: loading this file may run "
                f"code ({', '.join(sorted(unusual)) or 'unreadable entries'}). Ask for an exported folder instead."
            )
        else:
            lines.append("Only the imports SB3 and sb3-dbc zips hold; loading a pickle still trusts its author.")
        return "\n".join(lines)


class UnusualImportsError(ExportError):
    """A file about to be unpickled (:func:`~sb3_dbc.sharing.export_run`'s model zip or ``vecnormalize.pkl``) names
    imports that zips of SB3 and sb3-dbc do not hold, or has entries that cannot be read: refused unless trusted.

    :param inspection: what :func:`inspect_zip` found
    :param what: what the file is, for the message (``"the model zip"``)
    """

    def __init__(self, inspection: ZipInspection, what: str) -> None:
        self.inspection, self.what = inspection, what
        super().__init__(self.message("trust=True"))

    def message(self, trust: str) -> str:
        """The one-line refusal, ``trust`` naming how to load the file anyway (``"--trust"`` on the command line)."""
        found: dict[str, list[str]] = {}
        for item in self.inspection.unusual:
            found.setdefault(item.qualified_name, []).append(item.entry)
        imports = ", ".join(f"{name} ({', '.join(dict.fromkeys(entries))})" for name, entries in found.items())
        parts = [f"would import {imports}"] if found else []
        if self.inspection.errors:
            parts.append(f"include {len(self.inspection.errors)} unreadable entries ({'; '.join(self.inspection.errors)})")
        return (
            f"{self.inspection.path!r} ({self.what}) was not loaded: its pickles {' and '.join(parts)}, which zips of "
            "SB3 and sb3-dbc do not hold, so loading it may run code (nothing was unpickled). Ask its author for an "
            f"exported folder; if the file is your own, pass {trust} (sb3_dbc.inspect_zip(path) lists every import)"
        )


def pickle_imports(data: bytes, entry: str, loader: str) -> list[PickleImport]:
    """The module attributes one pickle names, by walking its opcodes (nothing is unpickled).

    ``STACK_GLOBAL`` takes its module and name from the stack: the strings pushed (or fetched from the memo) just
    before it; an operand that is not such a string is reported as ``"<computed>"``.

    :raises ValueError: ``data`` is not a complete pickle
    """
    found: list[PickleImport] = []
    recent: collections.deque = collections.deque(maxlen=2)  # the top of the stack, as far as strings go
    memo: dict[int, str] = {}  # the memoized strings only
    n_memoized = 0
    protocol = 0
    for opcode, arg, _ in pickletools.genops(io.BytesIO(data)):
        op = opcode.name
        if op == "PROTO":
            protocol = int(arg)
        elif op in ("GLOBAL", "INST"):
            module, _, name = str(arg).partition(" ")
            if protocol < 3:  # as the unpickler's fix_imports does: Python 2 names ("__builtin__") to Python 3's
                module, name = _compat_pickle.NAME_MAPPING.get((module, name), (module, name))
                module = _compat_pickle.IMPORT_MAPPING.get(module, module)
            found.append(PickleImport(entry, module, name, loader))
            recent.append(None)
        elif op == "STACK_GLOBAL":
            name = recent.pop() if recent else None
            module = recent.pop() if recent else None
            found.append(
                PickleImport(
                    entry,
                    module if isinstance(module, str) else "<computed>",
                    name if isinstance(name, str) else "<computed>",
                    loader,
                )
            )
            recent.append(None)
        elif op in _STRING_OPS:
            recent.append(arg if isinstance(arg, str) else None)
        elif op in _GET_OPS:
            recent.append(memo.get(arg))
        elif op in _PUT_OPS or op == "MEMOIZE":
            index = arg if op in _PUT_OPS else n_memoized
            n_memoized += op == "MEMOIZE"  # MEMOIZE numbers the memo's entries, strings or not
            top = recent[-1] if recent else None
            if isinstance(top, str):
                memo[index] = top
            else:
                memo.pop(index, None)
        elif op in ("EXT1", "EXT2", "EXT4"):
            found.append(PickleImport(entry, "<copyreg extension>", str(arg), loader))
            recent.append(None)
        elif op not in ("PROTO", "FRAME", "MARK", "STOP"):
            recent.append(None)
    return found


def _walk(data: bytes, entry: str, loader: str, imports: list[PickleImport], errors: list[str]) -> None:
    try:
        imports.extend(pickle_imports(data, entry, loader))
    except ValueError as error:
        errors.append(f"{entry}: not a complete pickle ({error})")


def _inspect_archive(archive: zipfile.ZipFile, imports: list[PickleImport], errors: list[str]) -> None:
    for member in archive.namelist():
        if member == "data":
            try:
                data = json.loads(archive.read("data").decode())
            except (json.JSONDecodeError, UnicodeDecodeError) as error:
                errors.append(f"data: not JSON ({error})")
                continue
            for key, value in data.items() if isinstance(data, dict) else ():
                if isinstance(value, dict) and ":serialized:" in value:
                    try:
                        pickled = base64.b64decode(str(value[":serialized:"]).encode(), validate=True)
                    except binascii.Error as error:
                        errors.append(f"data[{key!r}]: not base64 ({error})")
                        continue
                    _walk(pickled, f"data[{key!r}]", CLOUDPICKLE, imports, errors)
        elif member.endswith(".pth"):
            content = archive.read(member)
            if zipfile.is_zipfile(io.BytesIO(content)):  # torch's zip format: the pickle is <name>/data.pkl
                with zipfile.ZipFile(io.BytesIO(content)) as inner:
                    for name in inner.namelist():
                        if name.endswith(".pkl"):
                            _walk(inner.read(name), f"{member}/{name.split('/', 1)[-1]}", TORCH_WEIGHTS_ONLY, imports, errors)
            else:
                _walk(content, member, TORCH_WEIGHTS_ONLY, imports, errors)
        elif member.endswith(".pkl"):
            _walk(archive.read(member), member, PICKLE, imports, errors)


def inspect_zip(path: str | os.PathLike) -> ZipInspection:
    """List what loading a model zip (``model.save()``, a checkpoint's ``model.zip``) or a pickle file
    (``replay_buffer.pkl``, ``vecnormalize.pkl``) would import, without unpickling or importing anything.

    Covers the zip's cloudpickled ``data`` entries (SB3's ``load`` unpickles them: the code they name runs), its
    ``.pth`` files (read by ``torch.load(weights_only=True)``, which refuses most imports itself) and any ``.pkl``
    inside it. ``print(inspect_zip(path))`` shows the list, unusual imports marked.

    :param path: the file
    :return: the imports and the entries that could not be read
    :raises ExportError: no such file, or neither a zip nor a pickle
    """
    file = Path(path)
    if not file.is_file():
        raise ExportError(f"{os.fspath(path)!r} is not a file")
    imports: list[PickleImport] = []
    errors: list[str] = []
    if zipfile.is_zipfile(file):
        try:
            with zipfile.ZipFile(file) as archive:
                _inspect_archive(archive, imports, errors)
        except (zipfile.BadZipFile, OSError, EOFError) as error:
            raise ExportError(f"{os.fspath(path)!r} is a damaged zip ({error})") from error
    else:
        try:
            imports.extend(pickle_imports(file.read_bytes(), file.name, PICKLE))
        except ValueError as error:
            raise ExportError(f"{os.fspath(path)!r} is neither a zip nor a pickle ({error})") from error
    return ZipInspection(os.fspath(path), tuple(imports), tuple(errors))
