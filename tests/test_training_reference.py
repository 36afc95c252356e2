"""Fixed-seed training of every method against recorded reference values, in float64.

Each configuration (DBCSAC in both update orders, with each distance, guard and dynamics model; every comparison
method and its options) trains 60 environment steps (40 updates) on a tiny image env from seed 0, in float64: the
model is built and trained with float64 as torch's default type (its initial draws, networks, optimizer states and
entropy coefficient), and the trunks' inputs and sampled batches, which SB3 makes from float32 arrays, are converted.
The sum of the absolute values of every policy tensor and the last logged value of every ``train/`` key must match
``data/training_reference.json``.

Why float64: in float32, 40 updates amplify the rounding differences between CPUs far beyond any useful tolerance.
oneDNN picks its convolution kernels by instruction set (AMX, AVX512, AVX2): ``ONEDNN_MAX_CPU_ISA=AVX2`` alone moved
``param_abs_sum`` by up to 1.8% and a logged loss by 5%, and the float32 reference recorded on the developers' CPU
was up to 1.5% off on an AMD EPYC. torch's float32 ``normal_`` also draws other numbers on CPUs without AVX2, so even the
initial weights differ there. In float64 no convolution or matrix product goes through oneDNN, torch's float64
draws are the same on every CPU, and each rounding is 1e-9 of float32's.

Largest relative deviation from the reference, measured on an AMD EPYC (AVX512-BF16, no AMX), over every run
(``param_abs_sum``; logged values):

- ``ONEDNN_MAX_CPU_ISA`` AVX512_CORE_BF16, AVX512_CORE, AVX2, and ``MKL_ENABLE_INSTRUCTIONS=SSE4_2``: 0; 0 (bit
  for bit);
- ``ATEN_CPU_CAPABILITY=avx2`` (torch's own AVX2 kernels): 3.1e-16; 4.3e-16;
- ``ATEN_CPU_CAPABILITY=default`` (no SIMD, as on a CPU without AVX2): 1.4e-14; 2.0e-12;
- every initial parameter scaled by ``1 + 2**-50`` (a few ulps): 6.4e-14; 4.0e-12.

:data:`REL_TOL` (1e-9) is 250x the largest of these, and far below what a change of behaviour (another random
draw, another default, another coefficient) does: ``bisim_coef`` 0.5 -> 0.51 moves ``param_abs_sum`` by 0.26% and
every logged loss by 2.8% or more (``test_a_small_change_is_caught`` checks that it stays above 1000x the
tolerance). A mere reordering of floating-point operations moves the values by about 1e-14 and passes, as it must
to pass on other CPUs.

After an intended change of behaviour, rewrite the file with ``python tests/test_training_reference.py`` and say
why in the commit.
"""

import contextlib
import json
import math
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch as th
from dbc_fakes import TinyImageEnv, TinyStateEnv, single_thread  # noqa: F401  (single_thread is a fixture)
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.logger import KVWriter, Logger
from torch import nn

from sb3_dbc import DBCSAC, CastroBisimSAC, ContrastiveSAC, DeepMDPSAC, EncoderSAC, ReconstructionSAC
from sb3_dbc.common.torch_layers import SplitFeaturesExtractor

REFERENCE = Path(__file__).resolve().parent / "data" / "training_reference.json"
#: Relative tolerance of every compared value (see the module docstring for the measured spread it covers).
REL_TOL = 1e-9
#: Absolute tolerance of the logged values, for a value near 0 (the smallest logged now is the learning rate, 1e-3).
ABS_TOL = 1e-12

CONFIGS = {
    "dbc_fused": (DBCSAC, {}),
    "dbc_sequential": (DBCSAC, dict(update_order="sequential")),
    "dbc_l1_ensemble": (DBCSAC, dict(bisim_distance="l1", transition_model="ensemble", ensemble_size=3)),
    "dbc_deterministic": (DBCSAC, dict(transition_model="deterministic")),
    "dbc_mico": (DBCSAC, dict(bisim_distance="mico", bisim_distance_kwargs={"beta": 0.2})),
    "dbc_simsr": (DBCSAC, dict(bisim_distance="simsr", bisim_distance_kwargs={"reward_scale": 0.5})),
    "dbc_robust": (DBCSAC, dict(bisim_distance="l1", latent_max_norm=5.0, intrinsic_reward_coef=0.3)),
    "dbc_mico_norm": (DBCSAC, dict(bisim_distance="mico", latent_max_norm=3.0)),
    "dbc_smooth_intrinsic_seq": (DBCSAC, dict(intrinsic_reward_coef=0.1, update_order="sequential")),
    "encoder_fused": (EncoderSAC, {}),
    "encoder_sequential": (EncoderSAC, dict(update_order="sequential")),
    "reconstruction": (ReconstructionSAC, dict(latent_l2_coef=1e-3)),
    "contrastive": (ContrastiveSAC, dict(temperature=0.5)),
    "contrastive_online": (ContrastiveSAC, dict(contrastive_keys="online")),
    "deepmdp": (DeepMDPSAC, {}),
    "deepmdp_next": (DeepMDPSAC, dict(reward_input="next_latent", transition_model="ensemble", ensemble_size=2)),
    "castro": (CastroBisimSAC, dict(psi_hidden=16)),
    "castro_perm": (CastroBisimSAC, dict(psi_hidden=16, psi_pairs="permutation", psi_tau=0.5)),
}
#: (configuration, observations) pairs: every configuration on images, two also on state vectors.
RUNS = [(name, "image") for name in CONFIGS] + [("dbc_fused", "state"), ("reconstruction", "state")]


class LastValues(KVWriter):
    def __init__(self) -> None:
        self.values: dict[str, float] = {}

    def write(self, key_values, key_excluded, step: int = 0) -> None:
        self.values = {
            key: float(value)
            for key, value in key_values.items()
            if key.startswith("train/") and isinstance(value, (int, float, np.floating))
        }


@contextlib.contextmanager
def float64_default() -> Iterator[None]:
    """float64 as torch's default type: the tensors a model makes (its initial draws included) are float64."""
    saved = th.get_default_dtype()
    th.set_default_dtype(th.float64)
    try:
        yield
    finally:
        th.set_default_dtype(saved)


def _float64_inputs(module: nn.Module, args: tuple) -> tuple:
    """Forward pre-hook of a trunk: its float inputs in float64 (SB3's preprocessing makes float32 images)."""
    return tuple(a.double() if isinstance(a, th.Tensor) and a.is_floating_point() else a for a in args)


def float64_inputs(model: BaseAlgorithm) -> None:
    """Feed a float64 model float64 data: the input of every encoder trunk (rollouts and updates) and every
    sampled batch (rewards, actions, dones, discounts), which SB3 makes from float32 arrays.

    :param model: a model built under :func:`float64_default`
    """
    for module in model.policy.modules():
        if isinstance(module, SplitFeaturesExtractor):
            module.trunk.register_forward_pre_hook(_float64_inputs)
    sample = model.replay_buffer.sample

    def sample_float64(*args, **kwargs):
        data = sample(*args, **kwargs)
        floats = {key: v for key, v in data._asdict().items() if isinstance(v, th.Tensor) and v.is_floating_point()}
        return data._replace(**{key: value.double() for key, value in floats.items()})

    model.replay_buffer.sample = sample_float64


def fingerprint(name: str, observations: str, **overrides) -> dict:
    """Train one configuration in float64; return its update count, parameter magnitude and last logged values.

    :param name: a key of :data:`CONFIGS`
    :param observations: ``"image"`` or ``"state"``
    :param overrides: keyword arguments of the method that replace the configuration's
    """
    cls, kwargs = CONFIGS[name]
    env = TinyImageEnv(size=32) if observations == "image" else TinyStateEnv()
    with float64_default():
        model = cls(
            "CnnPolicy" if observations == "image" else "MlpPolicy",
            env,
            buffer_size=200,
            learning_starts=20,
            batch_size=16,
            policy_kwargs=dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=8)),
            seed=0,
            **{**kwargs, **overrides},
        )
        float64_inputs(model)
        writer = LastValues()
        model.set_logger(Logger(None, [writer]))
        model.learn(60, log_interval=1)
    tensors = [value for value in model.policy.state_dict().values() if value.dtype.is_floating_point]
    assert all(value.dtype == th.float64 for value in tensors), "a policy tensor is not float64"
    return {
        "n_updates": model._n_updates,
        "param_abs_sum": sum(abs(float(value.sum())) for value in tensors),
        "logs": writer.values,
    }


def relative_gap(got: float, expected: float) -> float:
    """``|got - expected| / |expected|``, with ``|expected|`` floored where the absolute tolerance takes over.

    :param got: a value of this run
    :param expected: its reference value
    """
    return abs(got - expected) / max(abs(expected), ABS_TOL / REL_TOL)


@pytest.mark.usefixtures("single_thread")
@pytest.mark.parametrize(("name", "observations"), RUNS, ids=[f"{name}-{obs}" for name, obs in RUNS])
def test_training_matches_the_reference(name, observations):
    expected = json.loads(REFERENCE.read_text())[f"{name}_{observations}"]
    got = fingerprint(name, observations)
    assert got["n_updates"] == expected["n_updates"]
    assert got["logs"].keys() == expected["logs"].keys()
    assert got["param_abs_sum"] == pytest.approx(expected["param_abs_sum"], rel=REL_TOL)
    for key, value in expected["logs"].items():
        assert math.isclose(got["logs"][key], value, rel_tol=REL_TOL, abs_tol=ABS_TOL), (key, got["logs"][key], value)


@pytest.mark.usefixtures("single_thread")
def test_a_small_change_is_caught():
    # The tolerance keeps the test's power: a 2% change of one coefficient moves the fingerprint far outside it.
    expected = json.loads(REFERENCE.read_text())["dbc_fused_image"]
    got = fingerprint("dbc_fused", "image", bisim_coef=0.51)
    gaps = [relative_gap(got["param_abs_sum"], expected["param_abs_sum"])]
    gaps += [relative_gap(got["logs"][key], value) for key, value in expected["logs"].items() if "loss" in key]
    assert min(gaps) > 1000 * REL_TOL, gaps


if __name__ == "__main__":
    th.set_num_threads(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    REFERENCE.write_text(json.dumps({f"{n}_{o}": fingerprint(n, o) for n, o in RUNS}, indent=1) + "\n")
    print(f"wrote {REFERENCE}")
