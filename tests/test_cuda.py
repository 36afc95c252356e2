"""Everything that runs on a CUDA GPU, at test sizes (``pytest -m cuda``; skipped without CUDA, run by
``benchmarks/gpu_check.py``): DBCSAC in both update orders and on frame-stacked and Dict observations, DrQ, every
objective, bf16 autocast, save on the GPU and load on the CPU and back, and ``export_policy`` from a GPU model."""

import numpy as np
import pytest
import torch as th
from dbc_fakes import FrameStackedTinyImageEnv, TinyDictEnv, TinyImageEnv, tiny

from sb3_dbc import DBCSAC, EncoderSAC, ObjectiveSAC, export_policy, load_policy
from sb3_dbc.common.precision import autocast, bf16_supported, resolve_precision
from sb3_dbc.experiments.methods import DRQ_KWARGS, merge_kwargs
from sb3_dbc.objectives import OBJECTIVES

#: The device under test (a module constant, so that the same tests can be pointed at another device by hand).
DEVICE = th.device("cuda")
pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not th.cuda.is_available(), reason="needs a CUDA device")]
needs_bf16 = pytest.mark.skipif(
    not th.cuda.is_available() or not bf16_supported(DEVICE), reason="needs a GPU with native bfloat16"
)
#: The options that keep an objective tiny.
OBJECTIVE_KWARGS = {"castro": {"psi_hidden": 16}}


@pytest.fixture
def strict_float32():
    """float32 convolutions and matrix products without TF32 (cuDNN's convolutions use TF32 by default), so that a
    GPU forward pass matches the CPU's to float32 rounding."""
    saved = th.backends.cudnn.allow_tf32, th.backends.cuda.matmul.allow_tf32
    th.backends.cudnn.allow_tf32 = th.backends.cuda.matmul.allow_tf32 = False
    yield
    th.backends.cudnn.allow_tf32, th.backends.cuda.matmul.allow_tf32 = saved


def small(**overrides) -> dict:
    """tiny() on the device under test: 60 transitions of replay, 8 random steps; ``learn(24)`` takes 16 updates."""
    return tiny(**{"buffer_size": 60, "learning_starts": 8, "batch_size": 8, "device": DEVICE, **overrides})


def observations(env, n: int = 6, seed: int = 3):
    """``n`` seeded observations of ``env``, stacked (a dict of stacks for a Dict env)."""
    env.reset(seed=seed)
    env.action_space.seed(seed)
    obs = [env.step(env.action_space.sample())[0] for _ in range(n)]
    if isinstance(obs[0], dict):
        return {key: np.stack([o[key] for o in obs]) for key in obs[0]}
    return np.stack(obs)


def assert_trained_on_device(model, updates: int) -> None:
    """Every network, the temperature and the optimizer states on the device; the updates made; finite losses."""
    assert model.device.type == DEVICE.type
    assert model._n_updates == updates
    assert all(p.device.type == DEVICE.type for p in model.policy.parameters())
    assert model.log_ent_coef.device.type == DEVICE.type
    for optimizer in (model.actor.optimizer, model.critic.optimizer):
        for state in optimizer.state.values():
            assert all(v.device.type == DEVICE.type for v in state.values() if isinstance(v, th.Tensor) and v.ndim > 0)
    logged = {k: v for k, v in model.logger.name_to_value.items() if k.endswith("_loss")}
    assert {"train/critic_loss", "train/actor_loss"} <= set(logged) and all(np.isfinite(v) for v in logged.values())


@pytest.mark.parametrize("update_order", ["fused", "sequential"])
@pytest.mark.parametrize(
    ("policy", "make_env"),
    [("CnnPolicy", TinyImageEnv), ("CnnPolicy", FrameStackedTinyImageEnv), ("MultiInputPolicy", TinyDictEnv)],
    ids=["image", "frame-stacked", "dict"],
)
def test_dbcsac_trains_on_cuda(policy, make_env, update_order):
    model = DBCSAC(policy, make_env(size=24), **small(update_order=update_order)).learn(24)
    assert_trained_on_device(model, 16)
    assert {"train/bisim_loss", "train/transition_loss", "train/reward_loss"} <= set(model.logger.name_to_value)
    action, _ = model.predict(observations(make_env(size=24)), deterministic=True)
    assert action.shape == (6, 2) and np.all(np.abs(action) <= 1)


def test_drq_trains_on_cuda():
    """DrQ as the sweeps run it (EncoderSAC with DRQ_KWARGS: random shift, K = M = 2, sequential order)."""
    model = EncoderSAC("CnnPolicy", TinyImageEnv(size=24), **merge_kwargs(small(), DRQ_KWARGS)).learn(24)
    assert model.augmentation == "shift" and model.augmentation_kwargs["q_copies"] == 2
    assert_trained_on_device(model, 16)


@pytest.mark.parametrize("objective", sorted(OBJECTIVES))
def test_every_objective_trains_on_cuda(objective):
    kwargs = small(objective=objective, objective_kwargs=OBJECTIVE_KWARGS.get(objective))
    model = ObjectiveSAC("CnnPolicy", TinyImageEnv(size=24), **kwargs).learn(24)
    assert type(model.policy.aux_objective) is OBJECTIVES[objective]
    assert_trained_on_device(model, 16)


@needs_bf16
@pytest.mark.parametrize("update_order", ["fused", "sequential"])
def test_bf16_autocast_on_cuda(update_order):
    assert resolve_precision("auto", DEVICE) == "bf16"  # what precision="auto" picks on this GPU
    model = DBCSAC("CnnPolicy", TinyImageEnv(size=24), **small(precision="bf16", update_order=update_order)).learn(24)
    assert_trained_on_device(model, 16)
    data = model.replay_buffer.sample(8)
    with autocast(model.device, True):
        features = model.policy.encoder.trunk(model.policy.preprocess(data.observations))
    assert features.dtype == th.bfloat16  # the convolutions do run in bfloat16
    for p in model.policy.parameters():  # the weights, their gradients and Adam's states stay float32
        assert p.dtype == th.float32 and th.isfinite(p).all()
    for state in model.critic.optimizer.state.values():
        assert all(v.dtype == th.float32 for v in state.values() if isinstance(v, th.Tensor) and v.ndim > 0)


def test_save_on_cuda_load_on_cpu_and_back(tmp_path, strict_float32):
    model = DBCSAC("CnnPolicy", TinyImageEnv(size=24), **small()).learn(24)
    obs = observations(TinyImageEnv(size=24))
    expected = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "on_cuda.zip")

    on_cpu = DBCSAC.load(tmp_path / "on_cuda.zip", env=TinyImageEnv(size=24), device="cpu")
    assert on_cpu.device.type == "cpu" and all(p.device.type == "cpu" for p in on_cpu.policy.parameters())
    for name, tensor in model.policy.state_dict().items():
        assert th.equal(on_cpu.policy.state_dict()[name], tensor.cpu()), name
    np.testing.assert_allclose(on_cpu.predict(obs, deterministic=True)[0], expected, atol=1e-4)
    on_cpu.learn(8, reset_num_timesteps=False)  # it trains on the CPU: 8 more updates
    on_cpu.save(tmp_path / "on_cpu.zip")

    back = DBCSAC.load(tmp_path / "on_cpu.zip", env=TinyImageEnv(size=24), device=DEVICE)
    assert all(p.device.type == DEVICE.type for p in back.policy.parameters())
    for name, tensor in on_cpu.policy.state_dict().items():
        assert th.equal(back.policy.state_dict()[name].cpu(), tensor), name
    back.learn(16, reset_num_timesteps=False)
    assert_trained_on_device(back, 16 + 8 + 16)


def test_export_policy_from_a_cuda_model(tmp_path, strict_float32):
    model = DBCSAC("CnnPolicy", TinyImageEnv(size=24), **small()).learn(24)
    obs = observations(TinyImageEnv(size=24))
    expected = model.predict(obs, deterministic=True)[0]
    folder = export_policy(model, tmp_path / "exported")
    for device in ("cpu", DEVICE):
        policy = load_policy(folder, device=device)
        assert all(p.device.type == th.device(device).type for p in policy.parameters())
        for name, tensor in model.policy.state_dict().items():
            assert th.equal(policy.state_dict()[name].cpu(), tensor.cpu()), name
        np.testing.assert_allclose(policy.predict(obs, deterministic=True)[0], expected, atol=1e-4)
    resumed = DBCSAC.from_exported(folder, TinyImageEnv(size=24), learning_starts=8, device=DEVICE).learn(12)
    assert_trained_on_device(resumed, 4)
