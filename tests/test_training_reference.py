"""Fixed-seed training of every method against reference values recorded before the package was reshaped.

Each configuration (DBCSAC in both update orders, with each distance, guard and dynamics model; every comparison
method and its options) trains 60 environment steps (40 updates) on a tiny image env from seed 0. The sum of the
absolute values of every policy tensor and the last logged value of every ``train/`` key must match
``data/training_reference.json`` (recorded on the code before its layout changed). A change of behaviour (another
random draw, another order of operations, another default) moves them by far more than the tolerance, which only
allows for floating-point differences between CPUs. Bit-for-bit equality on one machine was checked by comparing
every parameter and optimizer state, not only these sums.

After an intended change of behaviour, rewrite the file with ``python tests/test_training_reference.py`` and say
why in the commit.
"""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch as th
from dbc_fakes import TinyImageEnv, TinyStateEnv, single_thread  # noqa: F401  (single_thread is a fixture)
from stable_baselines3.common.logger import KVWriter, Logger

from sb3_dbc import DBCSAC, CastroBisimSAC, ContrastiveSAC, DeepMDPSAC, EncoderSAC, ReconstructionSAC

REFERENCE = Path(__file__).resolve().parent / "data" / "training_reference.json"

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


def fingerprint(name: str, observations: str) -> dict:
    """Train one configuration; return its update count, parameter magnitude and last logged values."""
    cls, kwargs = CONFIGS[name]
    env = TinyImageEnv(size=32) if observations == "image" else TinyStateEnv()
    model = cls(
        "CnnPolicy" if observations == "image" else "MlpPolicy",
        env,
        buffer_size=200,
        learning_starts=20,
        batch_size=16,
        policy_kwargs=dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=8)),
        seed=0,
        **kwargs,
    )
    writer = LastValues()
    model.set_logger(Logger(None, [writer]))
    model.learn(60, log_interval=1)
    tensors = [value for value in model.policy.state_dict().values() if value.dtype.is_floating_point]
    return {
        "n_updates": model._n_updates,
        "param_abs_sum": sum(abs(float(value.double().sum())) for value in tensors),
        "logs": writer.values,
    }


@pytest.mark.usefixtures("single_thread")
@pytest.mark.parametrize(("name", "observations"), RUNS, ids=[f"{name}-{obs}" for name, obs in RUNS])
def test_training_matches_the_reference(name, observations):
    expected = json.loads(REFERENCE.read_text())[f"{name}_{observations}"]
    got = fingerprint(name, observations)
    assert got["n_updates"] == expected["n_updates"]
    assert got["logs"].keys() == expected["logs"].keys()
    assert got["param_abs_sum"] == pytest.approx(expected["param_abs_sum"], rel=1e-4)
    for key, value in expected["logs"].items():
        assert math.isclose(got["logs"][key], value, rel_tol=1e-3, abs_tol=1e-5), (key, got["logs"][key], value)


if __name__ == "__main__":
    th.set_num_threads(1)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    REFERENCE.write_text(json.dumps({f"{n}_{o}": fingerprint(n, o) for n, o in RUNS}, indent=1) + "\n")
    print(f"wrote {REFERENCE}")
