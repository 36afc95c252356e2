"""Exported folders on the Hugging Face Hub: :func:`push_to_hub` (``sb3-dbc push``) uploads a folder as it is, and
``hf://ORG/NAME`` addresses (:func:`local_folder`, behind ``load_policy``, ``from_exported``, ``evaluate_exported``
and ``sb3-dbc enjoy --exported``) download one with ``huggingface_hub.snapshot_download`` into its cache, to be
checked and loaded like any local folder.

Both need the ``hub`` extra (``huggingface_hub``); without it, and without a network, they stop with one line.
Nothing here unpickles anything: the Hub's own Stable-Baselines3 integration (``huggingface_sb3.load_from_hub``)
downloads a model zip and loads it with SB3's ``load``, which runs the zip's pickles, and so asks for
``TRUST_REMOTE_CODE=True``; an exported folder holds no pickle and needs no such switch.
"""

from __future__ import annotations

import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_dbc.common.checks import ArgumentTypeError, check_bool
from sb3_dbc.common.extras import install_hint
from sb3_dbc.sharing.config import CONFIG_FILE, MANIFEST_FILE, ExportError
from sb3_dbc.sharing.folder_checks import manifest_files, read_config
from sb3_dbc.version import __version__

#: The address form of an exported folder on the Hub.
HF_PREFIX = "hf://"
HF_FORM = "hf://ORG/NAME[@REVISION][/PATH]"
# ORG/NAME: letters, digits, '-', '_', '.' (the Hub's repo id characters); REVISION: a branch, tag or commit.
_ADDRESS = re.compile(r"^(?:models/)?(?P<repo>[\w.-]+/[\w.-]+)(?:@(?P<revision>[^/@\s]+))?(?:/(?P<path>[^@\s]+?))?/?$")
_REPO_ID = re.compile(r"^[\w.-]+/[\w.-]+$")
_OTHER_REPO_TYPES = ("datasets/", "spaces/", "buckets/", "kernels/")


class HubError(ExportError):
    """The Hub could not be reached, refused a request, or holds no exported folder at the address given."""


@dataclass(frozen=True)
class HubAddress:
    """A parsed ``hf://ORG/NAME[@REVISION][/PATH]``: a model repo, a revision (``None``: ``main``) and a folder
    inside it (``""``: the repo's root)."""

    repo_id: str
    revision: str | None = None
    path: str = ""

    def __str__(self) -> str:
        return f"{HF_PREFIX}{self.repo_id}{f'@{self.revision}' if self.revision else ''}{f'/{self.path}' if self.path else ''}"


def is_hub_address(folder: Any) -> bool:
    """Whether ``folder`` is an ``hf://`` address (a str) rather than a local folder."""
    return isinstance(folder, str) and folder.startswith(HF_PREFIX)


def parse_address(address: str) -> HubAddress:
    """``hf://ORG/NAME``, ``hf://ORG/NAME@REVISION`` or ``hf://ORG/NAME/PATH`` (a folder inside the repo), parsed.

    :raises ValueError: another form, or a dataset / space repo
    """
    rest = address[len(HF_PREFIX) :] if is_hub_address(address) else None
    if rest is not None and rest.startswith(_OTHER_REPO_TYPES):
        raise ValueError(f"{address!r} is not a model repo: exported folders are pushed to model repos ({HF_FORM})")
    match = _ADDRESS.match(rest) if rest is not None else None
    if match is None or any(part in ("", ".", "..") for part in (match["path"] or "x").split("/")):
        raise ValueError(f"{address!r} is not a Hub address of an exported folder; accepted: {HF_FORM}")
    return HubAddress(match["repo"], match["revision"], match["path"] or "")


def check_repo_id(repo_id: Any) -> str:
    """``repo_id`` if it is ``ORG/NAME`` (the Hub's characters: letters, digits, ``-``, ``_``, ``.``).

    :raises ValueError: another form (an ``hf://`` address, a URL, a name without its organisation)
    """
    if not isinstance(repo_id, str):
        raise ArgumentTypeError(f"repo_id must be 'ORG/NAME' (a str), got {repo_id!r} ({type(repo_id).__name__})")
    parts = repo_id.split("/")
    edges = any(part.startswith(("-", ".")) or part.endswith(("-", ".")) for part in parts)
    if not _REPO_ID.match(repo_id) or ".." in repo_id or "--" in repo_id or edges or len(parts[1]) > 96:
        raise ValueError(
            f"repo_id {repo_id!r} is not ORG/NAME (a user or organisation and a repo name of letters, digits, '-', '_', "
            "'.'), e.g. my-org/cheetah-run-dbcsac"
        )
    return repo_id


def _huggingface_hub(feature: str) -> Any:
    try:
        import huggingface_hub  # noqa: PLC0415  (the optional hub extra)
    except ImportError as error:
        raise ImportError(f"{install_hint(feature, 'huggingface_hub', 'hub')}: {error}") from error
    return huggingface_hub


def _network_errors() -> tuple[type[BaseException], ...]:
    """The errors of an unreachable network: the builtin ones (huggingface_hub's offline-mode error is a
    ConnectionError) and the transport errors of whichever HTTP client huggingface_hub imported."""
    errors: list[type[BaseException]] = [ConnectionError, TimeoutError]
    for module, names in (
        ("httpx2", ("TransportError",)),
        ("httpx", ("TransportError",)),
        ("requests", ("ConnectionError", "Timeout")),
    ):
        loaded = sys.modules.get(module)
        errors += [getattr(loaded, name) for name in names if loaded is not None and hasattr(loaded, name)]
    return tuple(errors)


def _first_line(error: BaseException) -> str:
    text = str(error).strip().splitlines()
    return text[0] if text else type(error).__name__


def _status(error: BaseException) -> int | None:
    response = getattr(error, "response", None)
    return getattr(response, "status_code", None)


# ----------------------------------------------------------------------------------------------------------------
# Pull
# ----------------------------------------------------------------------------------------------------------------


def download(address: str | HubAddress) -> Path:
    """Download the exported folder at ``address`` (``hf://ORG/NAME[@REVISION][/PATH]``) with
    ``huggingface_hub.snapshot_download`` into the Hugging Face cache (``HF_HUB_CACHE``; with ``HF_HUB_OFFLINE=1``,
    from the cache only), and return its local path. Nothing is read from it here: loading checks it.

    :raises ImportError: huggingface_hub is not installed (the ``hub`` extra)
    :raises HubError: the network is unreachable and the folder is not cached, no such repo or revision, or the
        repo holds no exported folder there
    """
    where = address if isinstance(address, HubAddress) else parse_address(address)
    hub = _huggingface_hub(f"loading {where}")
    from huggingface_hub import constants, errors  # noqa: PLC0415

    cache = os.fspath(constants.HF_HUB_CACHE)
    try:
        snapshot = hub.snapshot_download(
            where.repo_id,
            repo_type="model",
            revision=where.revision,
            allow_patterns=f"{where.path}/*" if where.path else None,
            library_name="sb3-dbc",
            library_version=__version__,
        )
    except errors.RevisionNotFoundError as error:
        raise HubError(f"{where}: the repo {where.repo_id} has no revision {where.revision!r} on the Hub") from error
    except errors.RepositoryNotFoundError as error:  # gated repos too
        raise HubError(
            f"{where}: the Hub has no model repo {where.repo_id} that you can read (a private or gated repo needs "
            "`hf auth login` or HF_TOKEN)"
        ) from error
    except errors.LocalEntryNotFoundError as error:  # not cached, and the Hub unreachable or not asked
        if getattr(constants, "HF_HUB_OFFLINE", False):
            raise HubError(
                f"{where} is not in the Hugging Face cache ({cache}) and HF_HUB_OFFLINE=1 forbids downloading it: "
                "unset HF_HUB_OFFLINE, or download it once where the network is reachable"
            ) from error
        raise HubError(
            f"cannot download {where}: the Hugging Face Hub is unreachable (no network?) and it is not in the cache "
            f"({cache}); nothing was loaded"
        ) from error
    except errors.HfHubHTTPError as error:
        raise HubError(f"{where}: the Hub answered {_status(error)} ({_first_line(error)})") from error
    except _network_errors() as error:
        raise HubError(
            f"cannot download {where}: the Hugging Face Hub is unreachable ({type(error).__name__}: {_first_line(error)})"
        ) from error
    folder = Path(snapshot) / where.path
    if not (folder / CONFIG_FILE).is_file():
        zips = sorted(path.name for path in folder.glob("*.zip")) if folder.is_dir() else []
        hint = (
            f": it holds {', '.join(zips)}, SB3 model zips, which run their pickles when loaded (huggingface_sb3 asks "
            "for TRUST_REMOTE_CODE=True); ask its author for an exported folder"
            if zips
            else f" (no {CONFIG_FILE} there): give the address of a folder pushed with sb3-dbc push"
        )
        raise HubError(f"{where} is not a folder written by sb3_dbc.export_policy{hint}")
    return folder


def local_folder(folder: str | os.PathLike) -> Path:
    """The local path of an exported folder: ``folder`` itself, or the download of an ``hf://`` address
    (:func:`download`).

    :raises ExportError: a ``Path`` made of an ``hf://`` address (``Path`` drops one of its slashes), or what
        :func:`download` raises
    """
    if is_hub_address(folder):
        return download(folder)  # type: ignore[arg-type]
    if isinstance(folder, os.PathLike) and os.fspath(folder).startswith("hf:/"):
        raise ExportError(
            f"{os.fspath(folder)!r}: give a Hub address as a str, 'hf://ORG/NAME' (a Path keeps one slash of '//')"
        )
    if not isinstance(folder, (str, os.PathLike)):
        raise ArgumentTypeError(f"folder must be a path or an {HF_FORM} address, got {folder!r} ({type(folder).__name__})")
    return Path(folder)


# ----------------------------------------------------------------------------------------------------------------
# Push
# ----------------------------------------------------------------------------------------------------------------


def _check_pushable(folder: Path) -> list[str]:
    """The files to upload: every file of ``folder``, after checking them against its manifest
    (:func:`~sb3_dbc.sharing.folder_checks.read_config`) and that the manifest lists each of them."""
    read_config(folder)  # every listed file's size and sha256, the manifest's own, the config's format
    listed = {*manifest_files(folder), MANIFEST_FILE}
    present = sorted(path.relative_to(folder).as_posix() for path in folder.rglob("*") if not path.is_dir())
    unlisted = [name for name in present if name not in listed]
    if unlisted:
        raise ExportError(
            f"{os.fspath(folder)!r} holds {', '.join(unlisted[:5])}{' ...' if len(unlisted) > 5 else ''}, which "
            f"{MANIFEST_FILE} does not list: push uploads an exported folder as it was written; move them out or "
            "export again (nothing was uploaded)"
        )
    return present


def push_to_hub(
    folder: str | os.PathLike,
    repo_id: str,
    *,
    private: bool | None = None,
    commit_message: str | None = None,
    revision: str | None = None,
) -> Any:
    """Upload an exported folder, as it is, to the model repo ``repo_id`` on the Hugging Face Hub (created if
    missing), after checking every file against its manifest; ``load_policy("hf://ORG/NAME")`` loads it back.

    Files of the repo that the folder does not hold stay (loading never reads a file the manifest does not list):
    push each export to a repo of its own. The login is huggingface_hub's (``hf auth login`` or ``HF_TOKEN``).

    :param folder: a folder written by :func:`~sb3_dbc.sharing.export_policy` (``sb3-dbc export``)
    :param repo_id: ``ORG/NAME``
    :param private: create the repo private (``None``: the Hub's default); an existing repo keeps its visibility
    :param commit_message: the commit's message (default: ``"Upload <folder name> with sb3-dbc <version>"``)
    :param revision: the branch to commit to (default: ``main``)
    :return: huggingface_hub's ``CommitInfo`` of the upload
    :raises ImportError: huggingface_hub is not installed (the ``hub`` extra)
    :raises ExportError: the folder is not an exported folder, was changed since export, or holds files its manifest
        does not list (nothing is uploaded)
    :raises HubError: the Hub is unreachable or refused the upload (not logged in, no write access)
    """
    repo_id = check_repo_id(repo_id)
    if private is not None:
        private = check_bool("private", private)
    for name, value in (("commit_message", commit_message), ("revision", revision)):
        if value is not None and (not isinstance(value, str) or not value.strip()):
            raise ArgumentTypeError(f"{name} must be a non-empty str or None, got {value!r}")
    if is_hub_address(folder):
        raise ValueError(f"push uploads a local exported folder, got the Hub address {folder!r}")
    path = local_folder(folder)
    _check_pushable(path)
    hub = _huggingface_hub("sb3-dbc push")
    from huggingface_hub import constants, errors  # noqa: PLC0415

    if getattr(constants, "HF_HUB_OFFLINE", False):
        raise HubError(f"HF_HUB_OFFLINE=1 forbids reaching the Hub: unset it to push to {repo_id} (nothing was uploaded)")

    message = commit_message or f"Upload {path.resolve().name} with sb3-dbc {__version__}"
    api = hub.HfApi(library_name="sb3-dbc", library_version=__version__)
    try:
        api.create_repo(repo_id, repo_type="model", private=private, exist_ok=True)
        return api.upload_folder(
            repo_id=repo_id, folder_path=path, repo_type="model", commit_message=message, revision=revision
        )
    except errors.LocalTokenNotFoundError as error:
        raise HubError(f"pushing to {repo_id} needs a Hugging Face login: `hf auth login`, or set HF_TOKEN") from error
    except errors.HfHubHTTPError as error:
        status = _status(error)
        why = "not logged in, or the token cannot write to it (`hf auth login`, HF_TOKEN)" if status in (401, 403) else ""
        raise HubError(
            f"the Hub refused the upload to {repo_id}: {status} {_first_line(error)}{f'; {why}' if why else ''}"
        ) from error
    except _network_errors() as error:
        raise HubError(
            f"cannot reach the Hugging Face Hub to push to {repo_id} ({type(error).__name__}: {_first_line(error)}); "
            "nothing was uploaded"
        ) from error
