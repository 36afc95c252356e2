"""Dict observations (pixels plus proprioception, ``"MultiInputPolicy"``): the encoder, training, saving, gradient
routing, augmentation, bf16, ``make_dmc_env(proprio=True)`` and the spaces that stay refused."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from dbc_fakes import TinyDictEnv, TinyImageEnv, single_thread, tiny_dbc_kwargs  # noqa: F401  (single_thread: fixture)
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from test_buffers import FrameStackStream
from torch import nn

from sb3_dbc import DBCSAC, DictFrameStackReplayBuffer, EncoderSAC, ReconstructionSAC, make_dmc_env
from sb3_dbc.common.augmentation import augment_observations, image_keys
from sb3_dbc.common.precision import bf16_supported
from sb3_dbc.common.torch_layers import MultiInputEncoder
from sb3_dbc.objective_sac import MultiInputPolicy

pytestmark = pytest.mark.usefixtures("single_thread")

PIXELS = spaces.Box(0, 255, (9, 24, 24), np.uint8)
STATE = spaces.Box(-np.inf, np.inf, (3,), np.float32)


def snapshot(module: nn.Module) -> dict[str, th.Tensor]:
    return {name: p.detach().clone() for name, p in module.named_parameters()}


def changed(before: dict[str, th.Tensor], module: nn.Module) -> set[str]:
    return {name for name, p in module.named_parameters() if not th.equal(before[name], p.detach())}


def dict_observations(env: gym.Env, n: int = 4) -> dict[str, np.ndarray]:
    env.reset(seed=1)
    steps = [env.step(env.action_space.sample())[0] for _ in range(n)]
    return {key: np.stack([obs[key] for obs in steps]) for key in steps[0]}


def random_batch(space: spaces.Dict, n: int = 2) -> dict[str, th.Tensor]:
    space.seed(0)
    samples = [space.sample() for _ in range(n)]
    return {key: th.as_tensor(np.stack([s[key] for s in samples])).float() for key in space.spaces}


# --- The encoder ----------------------------------------------------------------------------------------------


def test_encoder_concatenates_conv_features_and_vectors():
    space = spaces.Dict({"pixels": PIXELS, "state": STATE})
    encoder = MultiInputEncoder(space, features_dim=8, num_filters=4)
    assert encoder.image_keys == ["pixels"] and encoder.vector_keys == ["state"]
    conv_dim = 4 * 5 * 5  # 24 -> 11 -> 9 -> 7 -> 5
    assert encoder.trunk_dim == conv_dim + 3
    obs = random_batch(space)
    h = encoder.trunk(obs)
    np.testing.assert_array_equal(h[:, conv_dim:].detach().numpy(), obs["state"].numpy())  # the vector joins as it is
    assert encoder(obs).shape == (2, 8)


def test_several_image_keys_each_get_a_conv_trunk():
    space = spaces.Dict({"front": PIXELS, "side": spaces.Box(0, 255, (3, 32, 32), np.uint8), "joints": STATE})
    encoder = MultiInputEncoder(space, features_dim=8, num_filters=4)
    assert encoder.image_keys == ["front", "side"] and encoder.vector_keys == ["joints"]
    assert encoder.trunk.image_trunks["front"] is not encoder.trunk.image_trunks["side"]
    assert encoder.trunk_dim == 4 * 5 * 5 + 4 * 9 * 9 + 3
    assert encoder(random_batch(space)).shape == (2, 8)


def test_encoder_refusals_name_the_key():
    with pytest.raises(ValueError, match="needs a Dict observation space.*use 'CnnPolicy' for images"):
        MultiInputEncoder(PIXELS)
    with pytest.raises(ValueError, match=r"observation key 'mode' is Discrete\(3\); accepted: Box sub-spaces only"):
        MultiInputEncoder(spaces.Dict({"pixels": PIXELS, "mode": spaces.Discrete(3)}))
    tiny = spaces.Box(0, 255, (3, 8, 8), np.uint8)
    with pytest.raises(ValueError, match="observation key 'pixels'.*8x8 are too small for 4 conv layers"):
        MultiInputEncoder(spaces.Dict({"pixels": tiny, "state": STATE}))


# --- Training, saving ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", [DBCSAC, EncoderSAC])
def test_learns_on_a_dict_env_with_dict_replay(algo):
    model = algo("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    assert isinstance(model.policy, MultiInputPolicy)
    assert isinstance(model.policy.encoder, MultiInputEncoder)
    assert isinstance(model.replay_buffer, DictReplayBuffer)
    model.learn(40)
    assert model._n_updates == 8
    actions, _ = model.predict(dict_observations(TinyDictEnv()), deterministic=True)
    assert actions.shape == (4, 2) and np.all(np.abs(actions) <= 1)


def test_save_load_predicts_the_same(tmp_path):
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    model.learn(40)
    obs = dict_observations(TinyDictEnv())
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    loaded = DBCSAC.load(tmp_path / "model.zip", env=TinyDictEnv())
    assert isinstance(loaded.policy, MultiInputPolicy)
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    loaded.learn(10, reset_num_timesteps=False)  # and training goes on
    assert loaded._n_updates == model._n_updates + 10


# --- Gradient routing ------------------------------------------------------------------------------------------


@pytest.fixture
def model() -> DBCSAC:
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    model.learn(32)  # random steps only: learning_starts=32
    return model


def test_actor_loss_leaves_the_encoder_unchanged(model):
    data = model.replay_buffer.sample(16)
    h = model.policy.encoder.trunk(model.policy.preprocess(data.observations))
    assert model.actor.features_extractor.trunk is model.policy.encoder.trunk
    encoder, actor = snapshot(model.policy.encoder), snapshot(model.actor)
    model._update_actor_and_alpha(h.detach())
    assert not changed(encoder, model.policy.encoder)
    assert any(name.startswith("features_extractor.head.") for name in changed(actor, model.actor))


@pytest.mark.parametrize("loss", ["critic", "objective"])
def test_critic_and_objective_train_the_encoder_and_see_the_vector(model, loss):
    data = model.replay_buffer.sample(16)
    obs = model.policy.preprocess(data.observations)
    encoder = model.policy.encoder
    z = encoder(obs)
    if loss == "critic":
        value = model.policy.q_values(model.critic, z, data.actions).pow(2).mean()
    else:
        with th.no_grad():
            next_z = encoder(model.policy.preprocess(data.next_observations))
        value = model.policy.aux_objective(model._latent_batch(data, obs, z, next_z, next_z, model.gamma))["loss"]
    model.policy.encoder_optimizer.zero_grad()
    value.backward()
    conv_grad = encoder.trunk.image_trunks["pixels"].convs[0].weight.grad
    head_grad = encoder.head[0].weight.grad  # (latent, trunk_dim): the last 3 columns read the state vector
    assert conv_grad is not None and conv_grad.abs().sum() > 0
    assert head_grad[:, -3:].abs().sum() > 0  # the vector keys reach the latent, and their weights learn
    before = snapshot(encoder)
    (model.critic.optimizer if loss == "critic" else model.policy.encoder_optimizer).step()
    assert {"trunk.image_trunks.pixels.convs.0.weight", "head.0.weight"} <= changed(before, encoder)


def test_the_latent_depends_on_the_state_key(model):
    obs = model.policy.preprocess({key: th.as_tensor(value) for key, value in dict_observations(TinyDictEnv(), 2).items()})
    moved = {**obs, "state": obs["state"] + 1.0}
    with th.no_grad():
        assert not th.allclose(model.policy.encoder(obs), model.policy.encoder(moved))


# --- Preprocessing, augmentation, bf16 -------------------------------------------------------------------------


def test_preprocess_scales_images_only(model):
    batch = {"pixels": th.full((2, *PIXELS.shape), 255, dtype=th.uint8), "state": th.tensor([[3.0, -2.0, 0.5]] * 2)}
    obs = model.policy.preprocess(batch)
    assert obs["pixels"].dtype == th.float32 and float(obs["pixels"].max()) == 1.0
    assert th.equal(obs["state"], batch["state"])
    bf16 = model.policy.preprocess(batch, th.bfloat16)
    assert bf16["pixels"].dtype == th.bfloat16 and bf16["state"].dtype == th.float32


def test_shift_augmentation_moves_the_images_only():
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs(augmentation="shift"))
    model.learn(34)  # 2 updates through the augmented path
    data = model.replay_buffer.sample(16)
    th.manual_seed(0)
    augmented = augment_observations(
        data.observations, image_keys(model.observation_space), "shift", model.augmentation_kwargs
    )
    assert th.equal(augmented["state"], data.observations["state"])
    assert augmented["pixels"].dtype == th.uint8 and not th.equal(augmented["pixels"], data.observations["pixels"])


def test_augmentation_needs_an_image_key():
    env = TinyDictEnv()
    env.observation_space = spaces.Dict({"state": STATE})
    with pytest.raises(ValueError, match=r"augmentation='shift' shifts images.*or a Dict with an image key"):
        DBCSAC("MultiInputPolicy", env, **tiny_dbc_kwargs(augmentation="shift"))


@pytest.mark.skipif(not bf16_supported("cpu"), reason="this CPU has no native bfloat16 (AMX/AVX512-BF16)")
def test_bf16_trunk_joins_the_vector_in_bfloat16():
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs(precision="bf16"))
    model.learn(36)
    assert model._n_updates == 4
    data = model.replay_buffer.sample(8)
    model._input_dtype = th.bfloat16
    h = model._trunk(model.policy.encoder, model.policy.preprocess(data.observations, th.bfloat16))
    assert h.dtype == th.bfloat16
    assert model.policy.encoder.head(h).dtype == th.float32  # the head's LayerNorm and everything after: float32


# --- make_dmc_env(proprio=True) --------------------------------------------------------------------------------


def test_make_dmc_env_proprio_stacks_pixels_only():
    env = make_dmc_env("cartpole", "swingup", image_size=24, seed=0, proprio=True, render_quality="fast")
    assert isinstance(env.observation_space, spaces.Dict)
    assert env.observation_space["pixels"].shape == (9, 24, 24) and env.observation_space["pixels"].dtype == np.uint8
    assert env.observation_space["state"].shape == (5,) and env.observation_space["state"].dtype == np.float32
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    np.testing.assert_array_equal(obs["state"], info["state"].astype(np.float32))
    previous = obs
    obs, _, _, _, info = env.step(env.action_space.sample())
    np.testing.assert_array_equal(obs["state"], info["state"].astype(np.float32))  # the same step's state, not stacked
    np.testing.assert_array_equal(obs["pixels"][:-3], previous["pixels"][3:])
    env.close()


def test_dbcsac_learns_on_make_dmc_env_proprio():
    def make():
        return make_dmc_env("cartpole", "swingup", image_size=24, seed=0, proprio=True, render_quality="fast")

    model = DBCSAC("MultiInputPolicy", make(), **tiny_dbc_kwargs(buffer_size=100, learning_starts=20))
    model.learn(26)
    assert model._n_updates == 6  # steps 21..26
    actions, _ = model.predict(dict_observations(make(), 2), deterministic=True)
    assert actions.shape == (2, 1)


def test_proprio_needs_pixels():
    with pytest.raises(ValueError, match="proprio=True adds the state to pixel observations and needs from_pixels=True"):
        make_dmc_env("cartpole", "swingup", from_pixels=False, proprio=True)


# --- What stays refused ----------------------------------------------------------------------------------------


class SpaceEnv(TinyImageEnv):
    def __init__(self, observation_space: spaces.Space) -> None:
        super().__init__()
        self.observation_space = observation_space


@pytest.mark.parametrize(
    ("space", "message"),
    [
        (
            spaces.MultiDiscrete([3, 4]),
            r"cannot read MultiDiscrete observations \(MultiDiscrete\(\[3 4\]\)\); accepted: a Box",
        ),
        (spaces.MultiBinary(5), r"cannot read MultiBinary observations .*one-hot encode discrete observations"),
        (
            spaces.Dict({"pixels": PIXELS, "flags": spaces.MultiBinary(2)}),
            r"observation keys 'flags': MultiBinary\(2\) are not Box spaces; accepted: .*'MultiInputPolicy'",
        ),
    ],
)
def test_discrete_observations_are_refused(space, message):
    with pytest.raises(ValueError, match=message):
        DBCSAC("MultiInputPolicy", SpaceEnv(space), **tiny_dbc_kwargs())


def test_dict_needs_the_multi_input_policy():
    with pytest.raises(ValueError, match="You must use `MultiInputPolicy` when working with dict observation space"):
        DBCSAC("CnnPolicy", TinyDictEnv(), **tiny_dbc_kwargs())


def test_reconstruction_refuses_dict_observations():
    with pytest.raises(ValueError, match="ReconstructionObjective decodes one Box observation.*keys 'pixels', 'state'"):
        ReconstructionSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())


# --- The frame-once Dict replay buffer -------------------------------------------------------------------------


def dict_pair(buffer_size: int, frame_stack: int, n_envs: int, **kwargs):
    space = spaces.Dict(
        {"pixels": spaces.Box(0, 255, (frame_stack * 3, 3, 4), np.uint8), "state": spaces.Box(-1, 1, (2,), np.float32)}
    )
    action_space = spaces.Box(-1, 1, (2,), np.float32)
    reference = DictReplayBuffer(buffer_size, space, action_space, device="cpu", n_envs=n_envs, **kwargs)
    buffer = DictFrameStackReplayBuffer(buffer_size, space, action_space, device="cpu", n_envs=n_envs, **kwargs)
    return reference, buffer


@pytest.mark.parametrize("seed", range(6))
def test_dict_frame_stack_buffer_samples_like_dict_replay_buffer(seed):
    rng = np.random.default_rng(seed)
    n_envs, frame_stack = int(rng.integers(1, 3)), int(rng.integers(1, 4))
    reference, buffer = dict_pair(int(rng.integers(6, 12)) * n_envs, frame_stack, n_envs)
    stream = FrameStackStream(rng, n_envs, frame_stack, (3, 3, 4), max_episode=int(rng.integers(1, 6)))
    state = rng.standard_normal((n_envs, 2)).astype(np.float32)
    for step in range(3 * buffer.buffer_size):
        obs, next_obs, actions, rewards, dones, infos = stream.step(2)
        next_state = rng.standard_normal((n_envs, 2)).astype(np.float32)
        transition = ({"pixels": obs, "state": state}, {"pixels": next_obs, "state": next_state}, actions, rewards, dones)
        reference.add(*transition, infos)
        buffer.add(*transition, infos)
        state = next_state
        assert (buffer.pos, buffer.full, buffer.size()) == (reference.pos, reference.full, reference.size())
        np.random.seed(step)
        expected = reference.sample(8)
        np.random.seed(step)
        got = buffer.sample(8)
        for field in ("actions", "rewards", "dones"):
            assert th.equal(getattr(expected, field), getattr(got, field)), field
        for field in ("observations", "next_observations"):
            a, b = getattr(expected, field), getattr(got, field)
            assert list(a) == list(b)
            for key in a:
                assert a[key].dtype == b[key].dtype and th.equal(a[key], b[key]), (field, key)
    assert buffer.full


def test_dict_frame_stack_buffer_memory_and_choice():
    space = spaces.Dict({"pixels": spaces.Box(0, 255, (9, 84, 84), np.uint8), "state": spaces.Box(-1, 1, (17,), np.float32)})
    buffer = DictFrameStackReplayBuffer(1000, space, spaces.Box(-1, 1, (6,), np.float32), device="cpu")
    assert buffer.frame_key == "pixels" and buffer.frame_buffer.frame_stack == 3
    assert buffer.bytes_per_transition < 30_000  # DictReplayBuffer: 127,180 at these shapes
    # DBCSAC picks it for an env that declares its frame stack (TinyDictEnv does, as make_dmc_env(proprio=True)).
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    assert isinstance(model.replay_buffer, DictFrameStackReplayBuffer) and model.replay_buffer.frame_key == "pixels"
    with pytest.raises(
        ValueError, match=r"frame_key='state' is not an image key of the observation space; accepted: 'pixels'"
    ):
        DictFrameStackReplayBuffer(10, space, spaces.Box(-1, 1, (6,), np.float32), frame_key="state")


def test_dict_frame_stack_buffer_save_load(tmp_path):
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    model.learn(34)
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    np.random.seed(0)
    a = model.replay_buffer.sample(8)
    np.random.seed(0)
    b = loaded.replay_buffer.sample(8)
    assert all(th.equal(a.observations[key], b.observations[key]) for key in a.observations)
