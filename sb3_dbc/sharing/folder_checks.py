"""The checks a reader runs on an exported folder before it builds anything: the manifest (every file's size and
sha256, :func:`check_manifest`), then ``config.json``'s format, version and entries (:func:`read_config`), and the
classes it names (:func:`config_class`)."""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path, PurePosixPath
from typing import Any

from stable_baselines3 import SAC

from sb3_dbc.objective_sac.saving import class_path
from sb3_dbc.sharing.config import (
    CONFIG_FILE,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_FILE,
    WEIGHTS_FILE,
    ExportError,
    value_from_json,
)

#: ``manifest.json``'s ``format``.
MANIFEST_FORMAT = "sb3-dbc-exported-manifest"
#: The files a loader reads: a manifest must list them.
READ_FILES = (CONFIG_FILE, WEIGHTS_FILE)


# ----------------------------------------------------------------------------------------------------------------
# The manifest: every file's size and sha256
# ----------------------------------------------------------------------------------------------------------------


def _entries_digest(entries: Sequence[Mapping[str, Any]]) -> str:
    return hashlib.sha256(json.dumps(list(entries), sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _file_sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as file:
        for block in iter(lambda: file.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def manifest_bytes(files: Mapping[str, bytes]) -> bytes:
    """``manifest.json`` for a folder of ``files``: ``{"format", "files": [{"file", "bytes", "sha256"}, ...],
    "sha256"}``, one entry per file in the order given, and the sha256 of that list (its entries as compact JSON with
    sorted keys), which :func:`check_manifest` checks too. A file added to the folder is one more entry.

    :param files: the folder's other files, by name (a path relative to the folder, with ``/``), with their bytes
    """
    entries = [{"file": name, "bytes": len(data), "sha256": hashlib.sha256(data).hexdigest()} for name, data in files.items()]
    manifest = {"format": MANIFEST_FORMAT, "files": entries, "sha256": _entries_digest(entries)}
    return (json.dumps(manifest, indent=1) + "\n").encode()


def _read_json(file: Path) -> Any:
    """The JSON in ``file``; :raises ExportError: it is not valid UTF-8 JSON (a truncated or corrupt file)."""
    try:
        return json.loads(file.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        raise ExportError(f"{file} is truncated or corrupt: not valid JSON ({error})") from error


def _old_export_version(folder: Path) -> str:
    try:  # only for the message: the file is not trusted
        return str(json.loads((folder / CONFIG_FILE).read_text(encoding="utf-8"))["versions"]["sb3_dbc"])
    except (OSError, ValueError, KeyError, TypeError):
        return "?"


def _manifest_entries(folder: Path) -> list[dict[str, Any]]:
    """The entries of ``folder``'s manifest, after checking its form and its own sha256."""
    file = folder / MANIFEST_FILE
    if not file.is_file():
        raise ExportError(
            f"{os.fspath(folder)!r} has no {MANIFEST_FILE}: exported by sb3-dbc {_old_export_version(folder)}, before "
            "exports listed a sha256 for every file (or the manifest was removed), its config.json cannot be checked; "
            "refused: re-export it with this sb3-dbc (sb3-dbc export RUN_OR_ZIP FOLDER)"
        )
    manifest = _read_json(file)
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        raise ExportError(f"{file} is not an sb3-dbc export manifest (its 'format' is not {MANIFEST_FORMAT!r})")
    entries = manifest.get("files")
    if not isinstance(entries, list):
        raise ExportError(f"{file}: 'files' must be a list of {{'file', 'bytes', 'sha256'}} entries, got {entries!r}")
    names: list[str] = []
    for i, entry in enumerate(entries):
        name = entry.get("file") if isinstance(entry, dict) else None
        size = entry.get("bytes") if isinstance(entry, dict) else None
        sha256 = entry.get("sha256") if isinstance(entry, dict) else None
        if (
            not isinstance(name, str)
            or not isinstance(size, int)
            or isinstance(size, bool)
            or not isinstance(sha256, str)
            or len(sha256) != 64
        ):
            raise ExportError(
                f"{file}: files[{i}] must be {{'file': name, 'bytes': size, 'sha256': 64 hex digits}}, got {str(entry)[:120]}"
            )
        parts = PurePosixPath(name).parts
        if not parts or name.startswith("/") or "\\" in name or any(part in ("", ".", "..") for part in parts):
            raise ExportError(f"{file} lists {name!r}, which is not a file inside the folder (a relative path, no '..')")
        if name in names or name == MANIFEST_FILE:
            raise ExportError(f"{file} lists {name!r} twice (or itself): the manifest is damaged")
        names.append(name)
    if manifest.get("sha256") != _entries_digest(entries):
        raise ExportError(f"{file} does not match its own sha256 (of its 'files' list): it was changed or damaged")
    missing = [name for name in READ_FILES if name not in names]
    if missing:
        raise ExportError(f"{file} does not list {', '.join(missing)}, which loading reads: the manifest is damaged")
    return entries


def manifest_files(folder: str | os.PathLike) -> list[str]:
    """The files ``folder``'s manifest lists (paths relative to the folder, with ``/``), after checking the
    manifest's form and its own sha256 (not the files: :func:`check_manifest` does).

    :raises ExportError: no manifest, or a damaged one
    """
    return [entry["file"] for entry in _manifest_entries(Path(folder))]


def check_manifest(folder: str | os.PathLike) -> None:
    """Check every file ``manifest.json`` lists (``config.json``, ``model.safetensors``, the ``README.md`` card...)
    against its size and sha256 there, and the manifest against its own sha256: :func:`read_config` runs this first,
    so nothing of a folder changed since export is read. Files the manifest does not list are never read.

    :param folder: an exported folder
    :raises ExportError: one line naming the file: no manifest (an export older than manifests: re-export it), a
        damaged manifest, or a listed file missing, of another size or another sha256
    """
    path = Path(folder)
    for entry in _manifest_entries(path):
        file = path / entry["file"]
        if not file.is_file():
            raise ExportError(
                f"{os.fspath(folder)!r} has no {entry['file']}, which {MANIFEST_FILE} lists: the folder is incomplete"
            )
        size = file.stat().st_size
        if size != entry["bytes"]:
            raise ExportError(
                f"{file} has {size} bytes, {MANIFEST_FILE} says {entry['bytes']}: the file is truncated or was changed "
                "since export"
            )
        if _file_sha256(file) != entry["sha256"]:
            raise ExportError(
                f"{file} does not match its sha256 in {MANIFEST_FILE}: the file was changed since export or damaged"
            )


# ----------------------------------------------------------------------------------------------------------------
# Reading a folder's config
# ----------------------------------------------------------------------------------------------------------------


def read_config(folder: str | os.PathLike) -> dict[str, Any]:
    """``config.json`` of an exported folder, after checking every file against the manifest
    (:func:`check_manifest`), then its format and the entries every reader needs.

    :param folder: the folder :func:`~sb3_dbc.sharing.export_policy` wrote (a local one: ``sb3_dbc.sharing.read_config``
        also takes an ``hf://ORG/NAME`` address, see :func:`sb3_dbc.sharing.loading.read_config`)
    :raises ExportError: no such folder or file, a file changed since export, not JSON, another format or version, or
        an entry missing
    """
    path = Path(folder)
    if not path.is_dir():
        raise ExportError(f"{os.fspath(folder)!r} is not a folder written by sb3_dbc.export_policy (no such folder)")
    file = path / CONFIG_FILE
    if not file.is_file():
        raise ExportError(f"{os.fspath(folder)!r} has no {CONFIG_FILE}: it is not a folder written by sb3_dbc.export_policy")
    check_manifest(path)
    config = _read_json(file)
    if not isinstance(config, dict) or config.get("format") != FORMAT:
        raise ExportError(f"{file} is not an sb3-dbc export (its 'format' is not {FORMAT!r})")
    if config.get("format_version") != FORMAT_VERSION:
        raise ExportError(
            f"{file} has format_version {config.get('format_version')!r}; this sb3-dbc reads version {FORMAT_VERSION} "
            f"(written by sb3-dbc {config.get('versions', {}).get('sb3_dbc', '?')}): install that version to load it"
        )
    required = {"algorithm": dict, "policy": dict, "observation_space": dict, "action_space": dict, "weights": dict}
    for key, kind in required.items():
        if not isinstance(config.get(key), kind):
            raise ExportError(f"{file} lacks its {key!r} entry (or it is not a {kind.__name__}): the file is damaged")
    tensors = config["weights"].get("tensors")
    if not isinstance(tensors, dict) or not all(_is_tensor_entry(entry) for entry in tensors.values()):
        raise ExportError(f"{file}: weights['tensors'] must map each tensor name to {{'shape': [...], 'dtype': ...}}")
    return config


def _is_tensor_entry(entry: Any) -> bool:
    return (
        isinstance(entry, dict)
        and isinstance(entry.get("dtype"), str)
        and isinstance(entry.get("shape"), list)
        and all(isinstance(n, int) and not isinstance(n, bool) for n in entry["shape"])
    )


def config_class(config: Mapping[str, Any], section: str, classes: Mapping[str, type], base: type, what: str) -> type:
    """The class ``config[section]["class"]`` names, from the allow-list, checked to derive from ``base``.

    :param what: what the class must be, for the message (``"an sb3-dbc policy"``)
    :raises ExportError: not named, not allowed, or not a ``base``
    """
    cls = value_from_json({"__class__": config[section].get("class")}, f"{section}['class']", classes)
    if not issubclass(cls, base) or (base is SAC and not hasattr(cls, "objective_class")):
        raise ExportError(f"{CONFIG_FILE}: {section}['class'] is {class_path(cls)}, which is not {what}")
    return cls
