"""DBCSAC runs: policies, dynamics variants, vectorised envs, callbacks, logging, evaluation, seeding, devices."""

import math

import numpy as np
import pytest
import torch as th
from dbc_fakes import (  # noqa: F401  (single_thread is a fixture)
    FrameStackedTinyImageEnv,
    TinyImageEnv,
    TinyStateEnv,
    single_thread,
    tiny_dbc_kwargs,
)
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_dbc import DBCSAC

pytestmark = pytest.mark.usefixtures("single_thread")

LOGGED = ("critic_loss", "actor_loss", "ent_coef", "bisim_loss", "transition_loss", "reward_loss", "latent_norm")


class CaptureWriter(KVWriter):
    def __init__(self) -> None:
        self.records: list[dict] = []

    def write(self, key_values, key_excluded, step: int = 0) -> None:
        self.records.append(dict(key_values))


class CountSteps(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def _on_step(self) -> bool:
        self.calls += 1
        return True


@pytest.mark.parametrize(
    "overrides",
    [
        {},
        {"update_order": "sequential"},
        {"transition_model": "deterministic", "bisim_distance": "l1"},
        {"transition_model": "ensemble", "ensemble_size": 3},
    ],
)
def test_learn_logs_every_documented_key(overrides):
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(**overrides))
    writer = CaptureWriter()
    model.set_logger(Logger(folder=None, output_formats=[writer]))
    model.learn(100, log_interval=1)
    logged = {key: value for record in writer.records for key, value in record.items()}
    for key in LOGGED:
        assert math.isfinite(logged[f"train/{key}"]), key
    assert model._n_updates == 100 - 32 and 0 < logged["train/n_updates"] <= model._n_updates
    assert logged["train/ent_coef"] != pytest.approx(0.1, abs=1e-9)  # learned, starting from 0.1


def test_mlp_policy_and_fixed_ent_coef():
    model = DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs(ent_coef=0.05))
    model.learn(80)
    assert model.ent_coef_optimizer is None and float(model.ent_coef_tensor) == pytest.approx(0.05)
    assert model.policy.encoder.trunk_dim == 3 and model.policy.encoder.features_dim == 8  # the state is the trunk


def test_gsde_exploration():
    model = DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs(use_sde=True, sde_sample_freq=4))
    model.learn(60)
    assert model._n_updates == 60 - 32


def test_several_envs_callbacks_progress_bar_and_evaluation(tmp_path):
    env = make_vec_env(TinyImageEnv, n_envs=2, seed=0, vec_env_cls=DummyVecEnv)
    model = DBCSAC("CnnPolicy", env, **tiny_dbc_kwargs())
    counter = CountSteps()
    callbacks = CallbackList([counter, CheckpointCallback(save_freq=30, save_path=str(tmp_path), name_prefix="dbc")])
    model.learn(100, callback=callbacks, progress_bar=True)
    assert model.num_timesteps == 100 and counter.calls == 50  # one callback call per vectorised step
    assert list(tmp_path.glob("dbc_*_steps.zip"))
    mean, std = evaluate_policy(model, make_vec_env(TinyImageEnv, n_envs=2, seed=1), n_eval_episodes=4)
    assert 0.0 <= mean <= 25.0 and std >= 0.0


def test_subprocess_envs():
    env = make_vec_env(TinyStateEnv, n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    try:
        model = DBCSAC("MlpPolicy", env, **tiny_dbc_kwargs())
        model.learn(80)
        assert model.num_timesteps == 80 and model._n_updates > 0
    finally:
        env.close()


def test_tensorboard_log(tmp_path):
    pytest.importorskip("tensorboard", reason="tensorboard is not installed")
    model = DBCSAC("CnnPolicy", TinyImageEnv(), tensorboard_log=str(tmp_path), **tiny_dbc_kwargs())
    model.learn(60)
    assert list((tmp_path / "DBCSAC_1").glob("events.out.tfevents.*"))


def test_same_seed_same_run():
    def run() -> dict[str, th.Tensor]:
        model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(transition_model="ensemble", ensemble_size=2))
        model.learn(70)
        return model.policy.state_dict()

    first, second = run(), run()
    assert first.keys() == second.keys()
    assert all(th.equal(first[key], second[key]) for key in first)
    other = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(seed=1)).learn(70).policy.state_dict()
    assert not all(th.equal(first[key], other[key]) for key in first)


def test_optimizer_groups_get_their_own_settings():
    model = DBCSAC(
        "CnnPolicy",
        TinyImageEnv(),
        **tiny_dbc_kwargs(
            actor_lr=1e-4,
            critic_lr=2e-4,
            encoder_lr=3e-4,
            objective_lr=4e-4,
            ent_coef_lr=5e-5,
            actor_betas=(0.8, 0.99),
            critic_betas=(0.7, 0.99),
            encoder_betas=(0.6, 0.99),
            objective_betas=(0.5, 0.99),
            ent_coef_betas=(0.4, 0.99),
            objective_weight_decay=1e-5,
        ),
    )
    policy = model.policy
    groups = {
        "actor": (model.actor.optimizer, 1e-4, (0.8, 0.99), policy.actor_parameters()),
        "critic": (model.critic.optimizer, 2e-4, (0.7, 0.99), list(model.critic.parameters())),
        "encoder": (policy.encoder_optimizer, 3e-4, (0.6, 0.99), list(policy.encoder.parameters())),
        "dynamics": (policy.aux_optimizer, 4e-4, (0.5, 0.99), list(policy.aux_objective.parameters())),
        "ent_coef": (model.ent_coef_optimizer, 5e-5, (0.4, 0.99), [model.log_ent_coef]),
    }
    for name, (optimizer, lr, betas, params) in groups.items():
        group = optimizer.param_groups[0]
        assert group["lr"] == pytest.approx(lr) and tuple(group["betas"]) == betas, name
        assert [id(p) for p in group["params"]] == [id(p) for p in params], name
    assert policy.aux_optimizer.param_groups[0]["weight_decay"] == pytest.approx(1e-5)
    model.learn(40)  # learn() re-applies the schedules: constants stay per group
    assert model.critic.optimizer.param_groups[0]["lr"] == pytest.approx(2e-4)


def test_defaults_are_the_authors_run_script_values():
    model = DBCSAC("CnnPolicy", TinyImageEnv(), buffer_size=100)
    assert (model.batch_size, model.learning_starts, model.gamma) == (128, 1000, 0.99)
    assert (model.tau, model.encoder_tau) == (0.01, 0.05)
    assert (model.actor_update_freq, model.target_update_interval, model.bisim_coef) == (2, 2, 0.5)
    assert model.actor.optimizer.param_groups[0]["lr"] == model.critic.optimizer.param_groups[0]["lr"] == 1e-3
    assert model.ent_coef_optimizer.param_groups[0]["lr"] == 1e-4
    assert tuple(model.ent_coef_optimizer.param_groups[0]["betas"]) == (0.5, 0.999)
    assert float(th.exp(model.log_ent_coef.detach())) == pytest.approx(0.1)
    assert model.policy.net_arch == [1024, 1024] and model.policy.encoder.features_dim == 50
    assert model.actor.log_std_bounds == (-10.0, 2.0)


def test_drq_conv_init_reaches_the_shared_trunk_and_survives_save_load(tmp_path):
    # Delta-orthogonal kernels (the default) use only the kernel centre; DrQ's orthogonal ones use every tap.
    def off_centre_taps(model: DBCSAC) -> int:
        first_conv = next(m for m in model.policy.encoder.trunk.modules() if isinstance(m, th.nn.Conv2d))
        return int(th.count_nonzero(first_conv.weight[:, :, 0, 0]))

    assert off_centre_taps(DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs())) == 0
    policy_kwargs = {"net_arch": [32, 32], "features_extractor_kwargs": {"features_dim": 8}, "conv_init": "orthogonal"}
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(policy_kwargs=policy_kwargs))
    assert off_centre_taps(model) > 0
    assert model.actor.features_extractor.trunk is model.policy.encoder.trunk
    model.save(tmp_path / "model.zip")
    loaded = DBCSAC.load(tmp_path / "model.zip")
    assert loaded.policy.conv_init == "orthogonal"


def test_drq_exact_squash_log_det_reaches_the_actor_trains_and_survives_save_load(tmp_path):
    from sb3_dbc.common.distributions import ExactSquashedDiagGaussianDistribution

    assert not isinstance(
        DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs()).actor.action_dist, ExactSquashedDiagGaussianDistribution
    )
    policy_kwargs = {"net_arch": [32, 32], "features_extractor_kwargs": {"features_dim": 8}, "squash_log_det": "exact"}
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(policy_kwargs=policy_kwargs))
    assert isinstance(model.actor.action_dist, ExactSquashedDiagGaussianDistribution)
    model.learn(60)
    model.save(tmp_path / "model.zip")
    loaded = DBCSAC.load(tmp_path / "model.zip")
    assert loaded.policy.squash_log_det == loaded.actor.squash_log_det == "exact"
    assert isinstance(loaded.actor.action_dist, ExactSquashedDiagGaussianDistribution)


def test_frame_stacked_envs_get_the_frame_stack_buffer():
    pytest.importorskip("sb3_dbc.buffers", reason="sb3_dbc.buffers (FrameStackReplayBuffer) is not there yet")
    from sb3_dbc import FrameStackReplayBuffer

    model = DBCSAC("CnnPolicy", FrameStackedTinyImageEnv(), **tiny_dbc_kwargs())
    assert isinstance(model.replay_buffer, FrameStackReplayBuffer)
    assert (model.replay_buffer.frame_stack, model.replay_buffer.frame_channels) == (3, 3)
    model.learn(60)
    # An explicit class always wins; plain image envs keep SB3's choice.
    explicit = DBCSAC("CnnPolicy", FrameStackedTinyImageEnv(), **tiny_dbc_kwargs(replay_buffer_class=ReplayBuffer))
    assert type(explicit.replay_buffer) is ReplayBuffer
    assert type(DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs()).replay_buffer) is ReplayBuffer


def test_dm_control_pixels():
    sb3_dbc = pytest.importorskip("sb3_dbc")
    if not hasattr(sb3_dbc, "make_dmc_env"):
        pytest.skip("sb3_dbc.make_dmc_env is not importable yet")
    env = sb3_dbc.make_dmc_env("cartpole", "swingup", image_size=32, seed=0)
    model = DBCSAC("CnnPolicy", env, **tiny_dbc_kwargs(learning_starts=20))
    assert type(model.replay_buffer).__name__ == "FrameStackReplayBuffer"
    model.learn(40)
    assert model.policy.encoder.trunk_dim == 32 * 9 * 9
    obs, _ = env.reset(seed=1)
    action, _ = model.predict(obs, deterministic=True)
    assert env.action_space.contains(action.astype(np.float32))


@pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA device")
def test_cuda():
    model = DBCSAC("CnnPolicy", TinyImageEnv(), device="cuda", **tiny_dbc_kwargs())
    model.learn(60)
    assert all(p.is_cuda for p in model.policy.parameters())
    assert model.log_ent_coef.is_cuda
