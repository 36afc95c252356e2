"""bfloat16 mixed precision (sb3_dbc.common.precision and ``precision=`` of every method): hardware detection and
its errors, float32 losses, and bf16 training: finite float32 weights, gradients and optimizer
states, unchanged gradient routing, save/load across precisions."""

import re

import numpy as np
import pytest
import torch as th
from dbc_fakes import image_env, single_thread, tiny  # noqa: F401  (single_thread is a fixture)
from torch import nn

from sb3_dbc import DBCSAC, CastroBisimSAC, ContrastiveSAC, ReconstructionSAC
from sb3_dbc.common import precision
from sb3_dbc.common.precision import PRECISIONS, autocast, bf16_supported, check_precision, uses_bf16

pytestmark = pytest.mark.usefixtures("single_thread")
needs_bf16 = pytest.mark.skipif(not bf16_supported("cpu"), reason="this CPU has no native bfloat16 (AMX/AVX512-BF16)")


@pytest.fixture
def no_native_bf16(monkeypatch):
    """Pretend this CPU lacks AMX and AVX512-BF16."""
    for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported"):
        monkeypatch.setattr(th.cpu, name, lambda: False, raising=False)


def snapshot(module: nn.Module) -> dict[str, th.Tensor]:
    return {name: p.detach().clone() for name, p in module.named_parameters()}


def test_detection_and_errors(no_native_bf16):
    assert not bf16_supported("cpu")
    assert not uses_bf16("auto", "cpu") and not uses_bf16("float32", "cpu")
    with pytest.raises(ValueError, match=r"precision='bf16' needs native bfloat16 on cpu .* use precision='float32'"):
        check_precision("bf16", "cpu")
    with pytest.raises(ValueError, match=r"Unknown precision 'fp16' \(did you mean 'bf16'\?\); accepted: float32, bf16, auto"):
        check_precision("fp16", "cpu")
    # Construction refuses it at once; "auto" trains in float32 (no autocast).
    with pytest.raises(ValueError, match="needs native bfloat16"):
        DBCSAC("CnnPolicy", image_env(), **tiny(precision="bf16"))
    model = DBCSAC("CnnPolicy", image_env(), **tiny(precision="auto"))
    model.learn(30)
    reference = DBCSAC("CnnPolicy", image_env(), **tiny()).learn(30)
    assert all(th.equal(p, q) for p, q in zip(model.policy.parameters(), reference.policy.parameters(), strict=True))


def test_detection_reads_the_cpu_flags(monkeypatch):
    monkeypatch.setattr(th.cpu, "_is_amx_tile_supported", lambda: False, raising=False)
    monkeypatch.setattr(th.cpu, "_is_avx512_bf16_supported", lambda: True, raising=False)
    assert bf16_supported("cpu") and uses_bf16("auto", "cpu")


@needs_bf16
@pytest.mark.parametrize("update_order", ["fused", "sequential"])
def test_bf16_losses_are_float32(update_order):
    # Only the convolutions and the heads' Linear run in bfloat16: every loss of the step is float32.
    model = DBCSAC("CnnPolicy", image_env(), **tiny(precision="bf16", update_order=update_order, learning_starts=32))
    model.learn(32)
    model._input_dtype = th.bfloat16  # what train() sets for precision="bf16"
    metrics = model._gradient_step(model.replay_buffer.sample(16))
    assert {"bisim_loss", "transition_loss", "reward_loss", "critic_loss", "actor_loss"} <= set(metrics)
    assert all(value.dtype == th.float32 and th.isfinite(value) for value in metrics.values()), metrics


@needs_bf16
@pytest.mark.parametrize("update_order", ["fused", "sequential"])
@pytest.mark.parametrize(
    ("algo", "kwargs"),
    [
        (DBCSAC, {}),
        (DBCSAC, {"bisim_distance": "mico", "transition_model": "ensemble", "ensemble_size": 2}),
        (ReconstructionSAC, {}),
        (ContrastiveSAC, {}),
        (CastroBisimSAC, {"psi_hidden": 16}),
    ],
)
def test_bf16_training_keeps_float32_state_and_finite_losses(algo, kwargs, update_order):
    model = algo("CnnPolicy", image_env(), **tiny(precision="bf16", update_order=update_order, **kwargs))
    model.learn(60)
    assert model._n_updates == 40
    logged = {k: v for k, v in model.logger.name_to_value.items() if k.startswith("train/")}
    assert logged and all(np.isfinite(v) for v in logged.values()), logged
    for p in model.policy.parameters():
        assert p.dtype == th.float32 and th.isfinite(p).all()
    for optimizer in (model.actor.optimizer, model.critic.optimizer, model.policy.encoder_optimizer):
        for state in optimizer.state.values():
            assert all(v.dtype == th.float32 for v in state.values() if isinstance(v, th.Tensor) and v.ndim > 0)


@needs_bf16
def test_bf16_gradient_routing_is_unchanged():
    model = DBCSAC("CnnPolicy", image_env(), **tiny(precision="bf16", learning_starts=32))
    model.learn(32)
    data = model.replay_buffer.sample(16)
    with autocast(model.device, True):
        h = model.policy.encoder.trunk(model.policy.preprocess(data.observations))
        assert h.dtype == th.bfloat16  # the convolutions do run in bfloat16
        encoder, critic = snapshot(model.policy.encoder), snapshot(model.critic)
        model._update_actor_and_alpha(h.detach())
    assert all(th.equal(encoder[n], p) for n, p in model.policy.encoder.named_parameters())  # the actor never trains it
    assert all(th.equal(critic[n], p) for n, p in model.critic.named_parameters())
    before = snapshot(model.policy.encoder)
    model.train(gradient_steps=1, batch_size=16)  # the critic and bisimulation losses do
    assert all(not th.equal(before[n], p) for n, p in model.policy.encoder.named_parameters())


@needs_bf16
def test_save_and_load_across_precisions(tmp_path, monkeypatch):
    model = DBCSAC("CnnPolicy", image_env(), **tiny(precision="bf16")).learn(40)
    env = image_env()
    env.reset(seed=1)
    obs = np.stack([env.step(env.action_space.sample())[0] for _ in range(4)])
    actions, _ = model.predict(obs, deterministic=True)  # predict runs in float32
    model.save(tmp_path / "bf16.zip")
    as_float32 = DBCSAC.load(tmp_path / "bf16.zip", env=image_env(), precision="float32")
    assert as_float32.precision == "float32"
    np.testing.assert_array_equal(as_float32.predict(obs, deterministic=True)[0], actions)
    as_float32.learn(10, reset_num_timesteps=False)
    as_float32.save(tmp_path / "float32.zip")
    again = DBCSAC.load(tmp_path / "float32.zip", env=image_env(), precision="bf16")
    again.learn(10, reset_num_timesteps=False)
    assert again._n_updates == 40

    # A bf16 model loaded on a machine without native bfloat16 still predicts; training says what to change.
    for name in ("_is_amx_tile_supported", "_is_avx512_bf16_supported"):
        monkeypatch.setattr(th.cpu, name, lambda: False, raising=False)
    loaded = DBCSAC.load(tmp_path / "bf16.zip", env=image_env())
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    with pytest.raises(ValueError, match="precision='bf16' needs native bfloat16"):
        loaded.learn(10, reset_num_timesteps=False)
    loaded.precision = "float32"
    loaded.learn(10, reset_num_timesteps=False)


@needs_bf16
def test_state_vectors_train_exactly_as_in_float32():
    # The state encoder's trunk has no convolutions: under "bf16" every layer runs in float32, unchanged.
    from dbc_fakes import TinyStateEnv

    runs = [DBCSAC("MlpPolicy", TinyStateEnv(), **tiny(precision=p)).learn(50).policy.state_dict() for p in PRECISIONS[:2]]
    assert all(th.equal(runs[0][key], runs[1][key]) for key in runs[0])


def test_module_lists_precisions():
    assert precision.PRECISIONS == ("float32", "bf16", "auto")


@pytest.mark.parametrize("update_order", ["fused", "sequential"])
def test_float64_gradient_step(update_order):
    # A model converted with .double() (as when checking an update against a reference in double precision) steps
    # in float64 throughout: the latent heads must not take float64 trunk features for bfloat16 ones.
    model = DBCSAC("CnnPolicy", image_env(), **tiny(update_order=update_order, learning_starts=32))
    model.learn(32)
    model.policy.double()
    model._input_dtype = th.float64  # the float type of the preprocessed images, as train() sets bfloat16 for bf16
    data = model.replay_buffer.sample(16)
    floats = {key: v for key, v in data._asdict().items() if isinstance(v, th.Tensor) and v.is_floating_point()}
    data = data._replace(**{key: value.double() for key, value in floats.items()})
    # With _input_dtype not float32 the trunk runs under bfloat16 autocast, which leaves float64 tensors alone.
    assert model._trunk(model.policy.encoder, model.policy.preprocess(data.observations, th.float64)).dtype == th.float64
    before = snapshot(model.policy)
    metrics = model._gradient_step(data)
    losses = {key: value for key, value in metrics.items() if key.endswith("_loss")}
    assert {"bisim_loss", "transition_loss", "reward_loss", "critic_loss", "actor_loss"} <= set(losses)
    assert all(value.dtype == th.float64 and th.isfinite(value) for value in losses.values()), losses
    for name, p in model.policy.named_parameters():
        assert p.dtype == th.float64 and th.isfinite(p).all(), name
    changed = {name.split(".")[0] for name, p in model.policy.named_parameters() if not th.equal(before[name], p)}
    assert {"critic", "actor", "aux_objective"} <= changed, changed
    for optimizer in (model.actor.optimizer, model.critic.optimizer, model.policy.encoder_optimizer):
        for state in optimizer.state.values():
            assert all(v.dtype == th.float64 for v in state.values() if isinstance(v, th.Tensor) and v.ndim > 0)


@needs_bf16
def test_parity_benchmark_compares_the_losses_each_method_logs():
    from benchmark_modules import load_benchmark

    parity = load_benchmark("precision_parity")
    text = parity.track_losses(4, 0, 32, 2, method="drq", threads=1)
    lines = text.splitlines()
    assert lines[0].startswith("DrQ (K = M = 2), cpu scale, 32 px: losses over the first 4 updates")
    # EncoderSAC logs no bisimulation or transition loss: the table has the critic's columns only.
    assert lines[2] == "| updates | critic_loss f32 | bf16 | f32 perturbed |"
    rows = [line.split(" | ") for line in lines[4:6]]
    assert [row[0] for row in rows] == ["| 0-1", "| 2-3"]
    for row in rows:
        float32, bf16, perturbed = (float(cell.strip(" |")) for cell in row[1:])
        assert perturbed == pytest.approx(float32, rel=1e-3)
        assert bf16 == pytest.approx(float32, rel=0.05)
    assert lines[-2].startswith("bf16 vs float32, per update: critic_loss correlation")
    assert lines[-1].startswith("float32 perturbed vs float32, per update: critic_loss correlation")


def test_parity_benchmark_names_a_bad_method_or_scale():
    from benchmark_modules import load_benchmark

    parity = load_benchmark("precision_parity")
    with pytest.raises(ValueError, match="Unknown method 'drq2'.*accepted: .*drq"):
        parity.track_losses(4, 0, 32, 2, method="drq2")
    with pytest.raises(ValueError, match="Unknown scale 'paper'.*accepted: cpu, planet"):
        parity.track_losses(4, 0, 32, 2, scale="paper")
    with pytest.raises(ValueError, match="threads"):
        parity.track_losses(4, 0, 32, 2, threads=0)


@pytest.fixture
def fresh_announcements(monkeypatch):
    """Forget which devices precision='auto' has announced in this process."""
    monkeypatch.setattr(precision, "_ANNOUNCED", set())


def fake_cuda_gpu(monkeypatch, name: str, capability: tuple[int, int]) -> None:
    """Pretend CUDA device 0 is ``name`` of compute ``capability``; torch.cuda.is_bf16_supported() says True, as it
    does for a GPU that only emulates bfloat16."""
    monkeypatch.setattr(th.cuda, "is_available", lambda: True)
    monkeypatch.setattr(th.cuda, "current_device", lambda: 0)
    monkeypatch.setattr(th.cuda, "get_device_capability", lambda index=None: capability)
    monkeypatch.setattr(th.cuda, "get_device_name", lambda index=None: name)
    monkeypatch.setattr(th.cuda, "is_bf16_supported", lambda including_emulation=True: True)
    monkeypatch.setattr(th.version, "hip", None)


def test_auto_picks_bf16_on_a_cuda_gpu_with_native_bfloat16_and_says_so_once(monkeypatch, capsys, fresh_announcements):
    fake_cuda_gpu(monkeypatch, "NVIDIA H100 80GB HBM3", (9, 0))
    assert bf16_supported("cuda") and bf16_supported("cuda:0")
    assert precision.resolve_precision("auto", "cuda") == "bf16" and uses_bf16("auto", th.device("cuda"))
    assert capsys.readouterr().out == (
        "precision='auto' on cuda:0 (NVIDIA H100 80GB HBM3, compute capability 9.0): bf16 mixed precision\n"
    )
    uses_bf16("auto", "cuda:0")  # the same device: said once per process
    assert precision.resolve_precision("float32", "cuda") == "float32" and uses_bf16("bf16", "cuda")
    assert capsys.readouterr().out == ""


def test_auto_keeps_float32_on_a_gpu_that_only_emulates_bfloat16(monkeypatch, capsys, fresh_announcements):
    # A T4 (compute capability 7.5): torch.cuda.is_bf16_supported() is True (emulation), slower than float32.
    fake_cuda_gpu(monkeypatch, "Tesla T4", (7, 5))
    assert not bf16_supported("cuda")
    assert precision.resolve_precision("auto", "cuda") == "float32"
    t4 = "cuda:0 (Tesla T4, compute capability 7.5)"
    assert capsys.readouterr().out == f"precision='auto' on {t4}: float32 (no native bfloat16)\n"
    with pytest.raises(ValueError, match=re.escape(f"precision='bf16' needs native bfloat16 on {t4}, which it lacks")):
        check_precision("bf16", "cuda")


def test_auto_says_what_it_picks_on_the_cpu(no_native_bf16, monkeypatch, capsys, fresh_announcements):
    assert precision.resolve_precision("auto", "cpu") == "float32"
    assert capsys.readouterr().out == "precision='auto' on cpu (no AMX or AVX512-BF16): float32 (no native bfloat16)\n"
    monkeypatch.setattr(th.cpu, "_is_avx512_bf16_supported", lambda: True, raising=False)
    assert precision.resolve_precision("auto", "cpu") == "bf16"
    assert capsys.readouterr().out == "precision='auto' on cpu (AVX512-BF16): bf16 mixed precision\n"
    # A model built with "auto" says it at construction, before any training.
    monkeypatch.setattr(precision, "_ANNOUNCED", set())
    monkeypatch.setattr(th.cpu, "_is_avx512_bf16_supported", lambda: False, raising=False)
    DBCSAC("CnnPolicy", image_env(), **tiny(precision="auto"))
    assert "precision='auto' on cpu (no AMX or AVX512-BF16): float32" in capsys.readouterr().out
