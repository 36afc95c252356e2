"""A device asked for that is not there: every method (and ``sb3-dbc train --device``) warns once, naming the device
asked for and the one used, where SB3 falls back to the CPU without a word. CUDA is switched off for these tests, so
they check the fallback on a machine with a GPU too."""

import contextlib
import io
import warnings

import pytest
import torch as th
from cli_fixtures import ENV_ID, TINY_ENTRY, write_config
from dbc_fakes import image_env, tiny

import sb3_dbc
from sb3_dbc import ObjectiveSAC
from sb3_dbc.cli import main

#: Every method of the package (each a subclass of the ObjectiveSAC scaffold).
METHODS = [
    cls
    for cls in (getattr(sb3_dbc, name) for name in sb3_dbc.__all__)
    if isinstance(cls, type) and issubclass(cls, ObjectiveSAC) and cls is not ObjectiveSAC
]
FALLBACK = "was asked for, but CUDA is not available"


@pytest.fixture
def no_cuda(monkeypatch):
    monkeypatch.setattr(th.cuda, "is_available", lambda: False)


def device_warnings(caught) -> list[warnings.WarningMessage]:
    return [warning for warning in caught if FALLBACK in str(warning.message)]


@contextlib.contextmanager
def recorded():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        yield caught


def test_every_method_is_checked():
    assert {cls.__name__ for cls in METHODS} >= {"DBCSAC", "EncoderSAC", "ReconstructionSAC", "DeepMDPSAC"}


@pytest.mark.parametrize("method", METHODS, ids=lambda cls: cls.__name__)
def test_cuda_without_cuda_warns_once_naming_both_devices(no_cuda, method, tmp_path):
    with recorded() as caught:
        model = method("CnnPolicy", image_env(), device="cuda", **tiny())
    (warning,) = device_warnings(caught)
    assert warning.category is UserWarning
    assert str(warning.message).startswith(f"device='cuda' {FALLBACK} (")
    assert str(warning.message).endswith("): using cpu instead")
    assert warning.filename == __file__  # the caller's line, not the package's
    assert model.device.type == "cpu"
    # Loading onto the missing device: the same single warning.
    model.save(tmp_path / "model")
    with recorded() as caught:
        loaded = method.load(tmp_path / "model", device=th.device("cuda", 0), buffer_size=1)
    (warning,) = device_warnings(caught)
    assert str(warning.message).startswith(f"device='cuda:0' {FALLBACK} (") and warning.filename == __file__
    assert loaded.device.type == "cpu"


@pytest.mark.parametrize("device", ["auto", "cpu", th.device("cpu")])
def test_auto_and_cpu_do_not_warn(no_cuda, device):
    with recorded() as caught:
        model = sb3_dbc.DBCSAC("CnnPolicy", image_env(), device=device, **tiny())
    assert device_warnings(caught) == [] and model.device.type == "cpu"


def test_train_device_cuda_warns_once(no_cuda, tmp_path):
    """``--device cuda``: one warning from the model's constructor for the package's methods; one from the command
    for the other algorithms (SB3's SAC here), which would fall back without a word."""
    config = write_config(tmp_path / "tiny.yml", {ENV_ID: {**TINY_ENTRY, "n_timesteps": 2}})
    args = ["train", "--env", ENV_ID, "-conf", config, "-f", str(tmp_path / "logs"), "--num-threads", "1"]
    with recorded() as caught, contextlib.redirect_stdout(io.StringIO()):
        assert main([*args, "--device", "cuda", "--eval-freq", "0"]) == 0
    (warning,) = device_warnings(caught)
    assert str(warning.message).startswith(f"device='cuda' {FALLBACK}")

    import rl_zoo3.train

    sac_config = write_config(tmp_path / "sac.yml", {ENV_ID: {"n_timesteps": 2, "policy": "CnnPolicy"}})
    trained = []
    with pytest.MonkeyPatch.context() as patch, recorded() as caught:
        patch.setattr(rl_zoo3.train, "train", lambda: trained.append(True))  # only what happens before training
        assert main([*args, "--algo", "sac", "-conf", sac_config, "--device", "cuda:1"]) == 0
    assert trained == [True]
    (warning,) = device_warnings(caught)
    assert str(warning.message).startswith(f"device='cuda:1' {FALLBACK}")
