"""Exported folders on the Hugging Face Hub (sb3_dbc.sharing.hub): ``hf://ORG/NAME`` addresses read from a cache laid
out as huggingface_hub lays it (offline: this machine has no network), ``push_to_hub`` / ``sb3-dbc push`` up to the
calls into huggingface_hub, and the one-line errors of a missing extra, an unreachable network and a refusing Hub."""

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from dbc_fakes import single_thread  # noqa: F401  (a fixture)
from test_export import RENDERED_ENV_ID, observations, small

from sb3_dbc import DBCSAC, export_policy, load_policy
from sb3_dbc.cli import main
from sb3_dbc.sharing import ExportError, HubError, evaluate_exported, push_to_hub, read_config
from sb3_dbc.sharing.hub import parse_address
from sb3_dbc.version import __version__

pytestmark = pytest.mark.usefixtures("single_thread")

REPO_ID = "sb3-dbc-tests/rendered-dbcsac"
ADDRESS = f"hf://{REPO_ID}"
COMMIT = "0123456789abcdef0123456789abcdef01234567"


@pytest.fixture(scope="module")
def hub_folder(tmp_path_factory):
    """A tiny DBCSAC exported with every kind of file (results.json, replay.mp4), and observations of its env."""
    model = DBCSAC("CnnPolicy", gym.make(RENDERED_ENV_ID), **small()).learn(12)
    folder = export_policy(model, tmp_path_factory.mktemp("hub") / "dbc-hub", evaluate=1, video=True)
    return model, folder, observations(gym.make(RENDERED_ENV_ID))


def lay_out_cache(cache, repo_id, folder, commit=COMMIT, path=""):
    """Put ``folder`` into the Hugging Face cache ``cache`` as huggingface_hub lays a downloaded snapshot out:
    ``models--ORG--NAME/blobs/<hash>`` holds each file's bytes, ``snapshots/<commit>/[path/]<file>`` is a relative
    symlink to its blob, and ``refs/main`` names the commit."""
    repo = Path(cache) / f"models--{repo_id.replace('/', '--')}"
    for file in sorted(Path(folder).rglob("*")):
        if file.is_file():
            data = file.read_bytes()
            blob = repo / "blobs" / hashlib.sha256(data).hexdigest()
            blob.parent.mkdir(parents=True, exist_ok=True)
            blob.write_bytes(data)
            link = repo / "snapshots" / commit / path / file.relative_to(folder)
            link.parent.mkdir(parents=True, exist_ok=True)
            link.symlink_to(os.path.relpath(blob, link.parent))
    (repo / "refs").mkdir(exist_ok=True)
    (repo / "refs" / "main").write_text(commit)
    return repo


@pytest.fixture
def hf_cache(tmp_path, monkeypatch):
    """An empty Hugging Face cache, ``HF_HUB_CACHE``, with ``HF_HUB_OFFLINE=1``. huggingface_hub reads both variables
    when it is imported, so the values it read are set too."""
    constants = pytest.importorskip("huggingface_hub.constants")
    cache = tmp_path / "hf-cache"
    cache.mkdir()
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_CACHE", str(cache))
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    monkeypatch.setattr(constants, "HF_HUB_CACHE", str(cache))
    return cache


def _files(folder):
    return {path.relative_to(folder): path.read_bytes() for path in sorted(Path(folder).rglob("*")) if path.is_file()}


# ----------------------------------------------------------------------------------------------------------------
# Pull: hf:// addresses
# ----------------------------------------------------------------------------------------------------------------


def test_an_hf_address_loads_from_the_cache_as_a_local_folder_does(hub_folder, hf_cache):
    model, folder, obs = hub_folder
    lay_out_cache(hf_cache, REPO_ID, folder)
    cached = _files(hf_cache)
    expected = model.predict(obs, deterministic=True)[0]
    policy = load_policy(ADDRESS, device="cpu")
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], expected)
    resumed = DBCSAC.from_exported(ADDRESS, gym.make(RENDERED_ENV_ID))
    for name, tensor in model.policy.state_dict().items():
        assert th.equal(resumed.policy.state_dict()[name], tensor), name
    config = read_config(f"{ADDRESS}@{COMMIT}")  # a revision: the commit itself
    assert config == read_config(folder)
    result = evaluate_exported(ADDRESS, n_episodes=1, seed=0)
    assert result["returns"] == config["evaluation"]["returns"]
    assert _files(hf_cache) == cached  # read, never written


def test_an_hf_address_of_a_folder_inside_a_repo(hub_folder, hf_cache):
    model, folder, obs = hub_folder
    lay_out_cache(hf_cache, "sb3-dbc-tests/agents", folder, path="cartpole/dbc")
    policy = load_policy("hf://sb3-dbc-tests/agents/cartpole/dbc", device="cpu")
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert parse_address("hf://models/org/name@v1/a/b/") == parse_address("hf://org/name@v1/a/b")
    assert str(parse_address("hf://org/name@v1/a/b")) == "hf://org/name@v1/a/b"


def test_a_cached_file_changed_since_export_is_refused(hub_folder, hf_cache):
    _, folder, _ = hub_folder
    repo = lay_out_cache(hf_cache, REPO_ID, folder)
    blob = (repo / "snapshots" / COMMIT / "README.md").resolve()
    content = bytearray(blob.read_bytes())
    content[len(content) // 2] ^= 0x01
    blob.write_bytes(bytes(content))
    with pytest.raises(ExportError, match=r"README.md does not match its sha256 in manifest.json"):
        load_policy(ADDRESS)


def test_offline_and_not_cached_is_one_clear_line(hf_cache, capsys):
    message = rf"hf://sb3-dbc-tests/missing is not in the Hugging Face cache \({hf_cache}\) and HF_HUB_OFFLINE=1 forbids"
    with pytest.raises(HubError, match=message):
        load_policy("hf://sb3-dbc-tests/missing")
    assert main(["enjoy", "--exported", "hf://sb3-dbc-tests/missing"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sb3-dbc enjoy: error: hf://sb3-dbc-tests/missing is not in the")


def test_enjoy_exported_runs_an_hf_address(hub_folder, hf_cache, capsys):
    _, folder, _ = hub_folder
    lay_out_cache(hf_cache, REPO_ID, folder)
    assert main(["enjoy", "--exported", ADDRESS, "--n-episodes", "1"]) == 0
    printed = capsys.readouterr().out
    assert f"{ADDRESS} on {RENDERED_ENV_ID}: mean return" in printed and "length 25" in printed


def test_an_unreachable_network_falls_back_to_the_cache_or_says_so(hub_folder, hf_cache, monkeypatch):
    import huggingface_hub
    from huggingface_hub import constants

    httpx2 = pytest.importorskip("httpx2")  # huggingface_hub 2.x's HTTP client
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    monkeypatch.delenv("HF_HUB_OFFLINE")

    def unreachable(*args, **kwargs):
        raise httpx2.ConnectError("[Errno -3] Temporary failure in name resolution")

    monkeypatch.setattr(huggingface_hub.HfApi, "repo_info", unreachable)
    with pytest.raises(HubError, match=r"^cannot download hf://sb3-dbc-tests/missing: the Hugging Face Hub is unreachable"):
        load_policy("hf://sb3-dbc-tests/missing")
    _, folder, _ = hub_folder
    lay_out_cache(hf_cache, REPO_ID, folder)
    assert read_config(ADDRESS) == read_config(folder)  # huggingface_hub falls back to what it has cached


def test_an_sb3_zip_repo_or_another_repo_is_not_an_exported_folder(hf_cache, tmp_path):
    zips = tmp_path / "zips"
    zips.mkdir()
    (zips / "ppo-CartPole-v1.zip").write_bytes(b"PK\x05\x06" + bytes(18))
    (zips / "README.md").write_text("---\nlibrary_name: stable-baselines3\n---\n")
    lay_out_cache(hf_cache, "someone/ppo-CartPole-v1", zips)
    with pytest.raises(HubError, match=r"it holds ppo-CartPole-v1.zip, SB3 model zips, .*TRUST_REMOTE_CODE=True"):
        load_policy("hf://someone/ppo-CartPole-v1")
    lay_out_cache(hf_cache, "someone/other", zips, path="docs")
    with pytest.raises(HubError, match=r"^hf://someone/other is not a folder written by .*\(no config.json there\)"):
        load_policy("hf://someone/other")


@pytest.mark.parametrize(
    "address, expected",
    [
        ("hf://org", r"'hf://org' is not a Hub address of an exported folder; accepted: hf://ORG/NAME\[@REVISION\]\[/PATH\]"),
        ("hf://org/name@", "is not a Hub address of an exported folder"),
        ("hf://org/name/../x", "is not a Hub address of an exported folder"),
        ("hf://datasets/org/name", "is not a model repo: exported folders are pushed to model repos"),
        (Path("hf://org/name"), r"'hf:/org/name': give a Hub address as a str, 'hf://ORG/NAME'"),
    ],
)
def test_bad_hub_addresses_are_refused_with_the_accepted_form(address, expected):
    with pytest.raises(ValueError, match=expected):
        load_policy(address)


# ----------------------------------------------------------------------------------------------------------------
# Push
# ----------------------------------------------------------------------------------------------------------------


@pytest.fixture
def fake_hub(monkeypatch):
    """huggingface_hub's HfApi with create_repo and upload_folder recorded instead of sent, online."""
    huggingface_hub = pytest.importorskip("huggingface_hub")
    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    calls = []

    def create_repo(self, repo_id, **kwargs):
        calls.append(("create_repo", self.library_name, self.library_version, repo_id, kwargs))
        return f"https://huggingface.co/{repo_id}"

    def upload_folder(self, **kwargs):
        calls.append(("upload_folder", _files(kwargs["folder_path"]), kwargs))
        return SimpleNamespace(commit_url=f"https://huggingface.co/{kwargs['repo_id']}/commit/{COMMIT}", oid=COMMIT)

    monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", create_repo)
    monkeypatch.setattr(huggingface_hub.HfApi, "upload_folder", upload_folder)
    return calls


def test_push_uploads_the_folder_as_it_is_and_the_round_trip_loads_it(hub_folder, hf_cache, fake_hub, monkeypatch):
    # (hf_cache before fake_hub: the push runs online, the load below offline)
    model, folder, obs = hub_folder
    commit = push_to_hub(folder, REPO_ID)
    assert commit.oid == COMMIT
    (create, upload) = fake_hub
    assert create == (
        "create_repo",
        "sb3-dbc",
        __version__,
        REPO_ID,
        {"repo_type": "model", "private": None, "exist_ok": True},
    )
    name, uploaded, kwargs = upload
    assert name == "upload_folder" and uploaded == _files(folder)  # every file, as exported
    assert kwargs == {
        "repo_id": REPO_ID,
        "folder_path": folder,
        "repo_type": "model",
        "commit_message": f"Upload dbc-hub with sb3-dbc {__version__}",
        "revision": None,
    }
    # What was uploaded, laid out as huggingface_hub downloads it, loads back (offline).
    from huggingface_hub import constants

    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    lay_out_cache(hf_cache, REPO_ID, kwargs["folder_path"])
    np.testing.assert_array_equal(
        load_policy(ADDRESS, device="cpu").predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0]
    )


def test_the_push_command(hub_folder, fake_hub, capsys):
    _, folder, _ = hub_folder
    argv = ["push", str(folder), "--repo-id", REPO_ID, "--private", "--commit-message", "first", "--revision", "dev"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    url = f"https://huggingface.co/{REPO_ID}/commit/{COMMIT}"
    assert out == f"Pushed {folder} to {url}: load it with sb3_dbc.load_policy('{ADDRESS}')\n"
    (create, upload) = fake_hub
    assert create[4]["private"] is True
    assert upload[2]["commit_message"] == "first" and upload[2]["revision"] == "dev"


def test_push_refuses_a_folder_that_is_not_as_exported_and_uploads_nothing(hub_folder, fake_hub, tmp_path):
    _, folder, _ = hub_folder
    extra = shutil.copytree(folder, tmp_path / "extra")
    (extra / "notes.txt").write_text("mine")
    with pytest.raises(ExportError, match=r"holds notes.txt, which manifest.json does not list: .*\(nothing was uploaded\)"):
        push_to_hub(extra, REPO_ID)
    changed = shutil.copytree(folder, tmp_path / "changed")
    (changed / "results.json").write_text("{}")
    with pytest.raises(ExportError, match=r"results.json has 2 bytes, manifest.json says"):
        push_to_hub(changed, REPO_ID)
    with pytest.raises(ExportError, match="is not a folder written by sb3_dbc.export_policy"):
        push_to_hub(tmp_path / "nowhere", REPO_ID)
    with pytest.raises(ValueError, match="push uploads a local exported folder, got the Hub address"):
        push_to_hub(ADDRESS, REPO_ID)
    for repo_id in ("rendered-dbcsac", ADDRESS, "org/na--me", "org/-name", "org/name/extra"):
        with pytest.raises(ValueError, match=r"is not ORG/NAME"):
            push_to_hub(folder, repo_id)
    assert fake_hub == []


def test_push_errors_of_the_hub_are_one_line(hub_folder, fake_hub, monkeypatch, capsys):
    import huggingface_hub
    from huggingface_hub import constants, errors

    httpx2 = pytest.importorskip("httpx2")
    _, folder, _ = hub_folder
    argv = ["push", str(folder), "--repo-id", REPO_ID]

    def unreachable(self, repo_id, **kwargs):
        raise httpx2.ConnectError("[Errno -3] Temporary failure in name resolution")

    monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", unreachable)
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"sb3-dbc push: error: cannot reach the Hugging Face Hub to push to {REPO_ID} (ConnectError: ")
    assert err.endswith("nothing was uploaded\n")

    def unauthorised(self, repo_id, **kwargs):
        request = httpx2.Request("POST", "https://huggingface.co/api/repos/create")
        response = httpx2.Response(401, request=request)
        raise errors.HfHubHTTPError("401 Client Error: Unauthorized for url\nInvalid credentials", response=response)

    monkeypatch.setattr(huggingface_hub.HfApi, "create_repo", unauthorised)
    with pytest.raises(HubError, match=rf"the Hub refused the upload to {REPO_ID}: 401 .*; not logged in"):
        push_to_hub(folder, REPO_ID)
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    assert main(argv) == 2
    err = capsys.readouterr().err
    offline = f"HF_HUB_OFFLINE=1 forbids reaching the Hub: unset it to push to {REPO_ID} (nothing was uploaded)"
    assert err == f"sb3-dbc push: error: {offline}\n"


# ----------------------------------------------------------------------------------------------------------------
# Without the hub extra, and with the real environment variables
# ----------------------------------------------------------------------------------------------------------------


def test_without_huggingface_hub_the_hub_features_name_the_extra(hub_folder, monkeypatch, capsys):
    model, folder, obs = hub_folder
    monkeypatch.setitem(sys.modules, "huggingface_hub", None)  # `import huggingface_hub` now raises ImportError
    hint = r"needs huggingface_hub \(pip install 'sb3-dbc\[hub\]'\)"
    with pytest.raises(ImportError, match=rf"^loading {ADDRESS} {hint}"):
        load_policy(ADDRESS)
    with pytest.raises(ImportError, match=rf"^sb3-dbc push {hint}"):
        push_to_hub(folder, REPO_ID)
    assert main(["push", str(folder), "--repo-id", REPO_ID]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("sb3-dbc push: error: sb3-dbc push needs huggingface_hub (pip install")
    assert main(["enjoy", "--exported", ADDRESS]) == 2
    assert "needs huggingface_hub (pip install 'sb3-dbc[hub]')" in capsys.readouterr().err
    # Local folders need no extra.
    policy = load_policy(folder, device="cpu")
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_hf_hub_offline_and_hf_hub_cache_as_huggingface_hub_reads_them(hub_folder, tmp_path):
    """A new process, where huggingface_hub reads HF_HUB_OFFLINE and HF_HUB_CACHE itself when imported."""
    pytest.importorskip("huggingface_hub")
    _, folder, _ = hub_folder
    cache = tmp_path / "hf-cache"
    lay_out_cache(cache, REPO_ID, folder)
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HUB_CACHE": str(cache), "OMP_NUM_THREADS": "1"}
    code = (
        "import sb3_dbc\n"
        f"policy = sb3_dbc.load_policy({ADDRESS!r}, device='cpu')\n"
        "print(type(policy).__name__)\n"
        "try:\n"
        "    sb3_dbc.load_policy('hf://sb3-dbc-tests/missing')\n"
        "except sb3_dbc.sharing.HubError as error:\n"
        "    print(error)\n"
    )
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    lines = done.stdout.splitlines()
    assert lines[0] == "ObjectiveSACPolicy"
    assert lines[1].startswith(f"hf://sb3-dbc-tests/missing is not in the Hugging Face cache ({cache}) and HF_HUB_OFFLINE=1")
