"""sb3_dbc.common.torch_layers: the pixel and state encoders and their initialisation."""

import warnings

import numpy as np
import pytest
import torch as th
from dbc_fakes import TinyDictEnv, TinyStateEnv, image_env, single_thread, tiny_dbc_kwargs  # noqa: F401  (a fixture)
from gymnasium import spaces
from stable_baselines3 import A2C, PPO, SAC, TD3
from torch import nn

from sb3_dbc import DBCSAC, PixelEncoder
from sb3_dbc.common.torch_layers import MlpEncoder, MultiInputEncoder, orthogonal_init

pytestmark = pytest.mark.usefixtures("single_thread")


def image_space(channels: int = 9, size: int = 84) -> spaces.Box:
    return spaces.Box(0, 255, (channels, size, size), np.uint8)


@pytest.mark.parametrize(("size", "side"), [(84, 35), (64, 25), (32, 9)])
def test_pixel_encoder_flatten_size_follows_the_input(size, side):
    # 84 -> 41 -> 39 -> 37 -> 35 (the authors' 39200 = 32 * 35 * 35); other sizes are computed, not looked up.
    encoder = PixelEncoder(image_space(size=size))
    assert encoder.trunk_dim == 32 * side * side
    assert encoder.features_dim == 50
    z = encoder(th.rand(2, 9, size, size))
    assert z.shape == (2, 50)
    assert [type(m) for m in encoder.head] == [nn.Linear, nn.LayerNorm]  # no tanh by default (authors' code)
    assert encoder.head[1].elementwise_affine


def test_pixel_encoder_options():
    encoder = PixelEncoder(image_space(channels=3, size=40), features_dim=16, num_filters=8, num_layers=2, use_tanh=True)
    assert isinstance(encoder.head[-1], nn.Tanh)
    z = encoder(th.rand(4, 3, 40, 40) * 50)
    assert z.shape == (4, 16) and z.abs().max() <= 1.0
    assert encoder.trunk_dim == 8 * 17 * 17
    assert type(encoder.make_head()) is type(encoder.head) and encoder.make_head() is not encoder.head


def test_channels_last_layout_does_not_change_the_values():
    th.manual_seed(0)
    fast = PixelEncoder(image_space(size=36), channels_last=True)
    plain = PixelEncoder(image_space(size=36), channels_last=False)
    plain.load_state_dict(fast.state_dict())
    x = th.rand(3, 9, 36, 36)
    assert th.allclose(fast(x), plain(x), atol=1e-5)


def test_encoder_errors():
    with pytest.raises(ValueError, match="needs channel-first image observations.*Use 'MlpPolicy'"):
        PixelEncoder(spaces.Box(-1, 1, (5,), np.float32))
    with pytest.raises(ValueError, match="needs channel-first image observations"):
        PixelEncoder(spaces.Box(0, 1, (9, 32, 32), np.float32))  # float images need normalized_image=True
    PixelEncoder(spaces.Box(0, 1, (9, 32, 32), np.float32), normalized_image=True)
    with pytest.raises(ValueError, match="too small for 4 conv layers"):
        PixelEncoder(image_space(size=14))
    PixelEncoder(image_space(size=15))  # the smallest size that 4 layers accept
    with pytest.raises(ValueError, match="features_dim must be an integer >= 1"):
        PixelEncoder(image_space(size=32), features_dim=0)
    with pytest.raises(ValueError, match="needs a Box observation space"):
        MlpEncoder(spaces.Discrete(3))


def test_state_encoder():
    space = spaces.Box(-np.inf, np.inf, (5,), np.float32)
    encoder = MlpEncoder(space, features_dim=50, hidden_sizes=(64, 32))
    assert encoder.trunk_dim == 32
    z = encoder(th.randn(7, 5) * 100)
    assert z.shape == (7, 50)
    # Bounded by default: the authors' per-coordinate bisimulation target makes an unbounded state latent explode.
    assert isinstance(encoder.head[-1], nn.Tanh) and z.abs().max() <= 1.0
    assert not isinstance(MlpEncoder(space, use_tanh=False).head[-1], nn.Tanh)
    flat = MlpEncoder(space)  # default: the flattened state is the trunk
    assert flat.trunk_dim == 5 and not list(flat.trunk.parameters())


def test_orthogonal_init_is_delta_orthogonal_for_convs():
    conv, linear = nn.Conv2d(32, 32, 3), nn.Linear(20, 10)
    orthogonal_init(conv)
    orthogonal_init(linear)
    kernel = conv.weight.detach()
    centre = kernel[:, :, 1, 1]
    assert th.count_nonzero(kernel) == th.count_nonzero(centre)  # zeros away from the kernel centre
    gain = nn.init.calculate_gain("relu")
    assert th.allclose(centre @ centre.T, gain**2 * th.eye(32), atol=1e-4)
    assert th.allclose(linear.weight @ linear.weight.T, th.eye(10), atol=1e-5)
    assert th.equal(conv.bias, th.zeros(32)) and th.equal(linear.bias, th.zeros(10))
    # Transposed convolutions (the reconstruction decoder) get the same kernel: orthogonal (in, out) at the centre.
    deconv = nn.ConvTranspose2d(16, 8, 3)
    orthogonal_init(deconv)
    centre = deconv.weight.detach()[:, :, 1, 1]  # (in, out)
    assert th.count_nonzero(deconv.weight) == th.count_nonzero(centre)
    assert th.allclose(centre.T @ centre, gain**2 * th.eye(8), atol=1e-4) and th.equal(deconv.bias, th.zeros(8))


def test_orthogonal_init_with_drq_conv_kernels():
    # DrQ's kernels: the (out, in * k * k) matrix has orthonormal rows times the ReLU gain, every tap in use.
    conv = nn.Conv2d(9, 32, 3, stride=2)
    orthogonal_init(conv, conv_init="orthogonal")
    matrix = conv.weight.detach().reshape(32, -1)
    gain = nn.init.calculate_gain("relu")
    assert th.allclose(matrix @ matrix.T, gain**2 * th.eye(32), atol=1e-4)
    assert th.count_nonzero(conv.weight[:, :, 0, 0]) > 0 and th.equal(conv.bias, th.zeros(32))
    linear = nn.Linear(20, 10)
    orthogonal_init(linear, conv_init="orthogonal")  # Linear layers as with delta-orthogonal kernels
    assert th.allclose(linear.weight @ linear.weight.T, th.eye(10), atol=1e-5)
    with pytest.raises(ValueError, match="Unknown conv_init 'xavier'; accepted: delta_orthogonal, orthogonal"):
        orthogonal_init(conv, conv_init="xavier")


@pytest.mark.parametrize("algo", [PPO, A2C, TD3, SAC])
@pytest.mark.parametrize("channels_last", [True, False])
def test_every_sb3_algorithm_can_use_the_dbc_encoder(algo, channels_last):
    # PPO and A2C initialise their extractors with nn.init.orthogonal_, which views each conv kernel as a matrix.
    policy_kwargs = dict(
        features_extractor_class=PixelEncoder,
        features_extractor_kwargs=dict(features_dim=8, channels_last=channels_last),
        net_arch=[16],
    )
    if algo in (PPO, A2C):
        extra = dict(n_steps=8, **({"batch_size": 8} if algo is PPO else {}))
    else:
        extra = dict(buffer_size=200, learning_starts=20, batch_size=8)
    model = algo("CnnPolicy", image_env(), policy_kwargs=policy_kwargs, seed=0, **extra)
    encoder = model.policy.features_extractor if algo in (PPO, A2C) else model.actor.features_extractor
    assert isinstance(encoder, PixelEncoder)
    before = [p.detach().clone() for p in encoder.parameters()]
    model.learn(40)
    after = list(encoder.parameters())
    assert any(not th.equal(b, a) for b, a in zip(before, after, strict=True)), "the encoder did not learn"
    assert model.predict(image_env().observation_space.sample(), deterministic=True)[0].shape == (2,)


# --- SB3 compatibility: CombinedExtractor's cnn_output_dim, one use_tanh rule, MlpPolicy on images --------------


def test_multi_input_encoder_accepts_sb3s_cnn_output_dim():
    """SB3's ``CombinedExtractor(cnn_output_dim=...)``: the size each image key's CNN outputs, here a Linear -> ReLU
    per image key after its conv maps, before the vector keys join."""
    space = spaces.Dict({"front": image_space(3, 24), "side": image_space(3, 24), "joints": spaces.Box(-1, 1, (3,))})
    conv_dim = 4 * 5 * 5  # 24 -> 11 -> 9 -> 7 -> 5
    encoder = MultiInputEncoder(space, features_dim=8, num_filters=4, cnn_output_dim=16)
    assert encoder.trunk_dim == 16 + 16 + 3
    for key in ("front", "side"):
        linear, relu = encoder.trunk.projections[key]
        assert (linear.in_features, linear.out_features) == (conv_dim, 16) and isinstance(relu, nn.ReLU)
    assert encoder.trunk.projections["front"] is not encoder.trunk.projections["side"]
    obs = {key: th.as_tensor(np.stack([s.sample() for _ in range(2)])).float() for key, s in space.spaces.items()}
    h = encoder.trunk(obs)
    assert h.shape == (2, 35) and (h[:, :32] >= 0).all()  # the ReLU of each projection
    assert th.equal(h[:, 32:], obs["joints"])
    assert encoder(obs).shape == (2, 8)
    # Left out: no projection, and the state dict a saved model holds stays what it was.
    plain = MultiInputEncoder(space, features_dim=8, num_filters=4)
    assert plain.trunk_dim == 2 * conv_dim + 3 and not any("projections" in name for name in plain.state_dict())
    with pytest.raises(ValueError, match=r"cnn_output_dim must be an integer >= 1 \(or None: no projection\), got 0"):
        MultiInputEncoder(space, cnn_output_dim=0)


def test_multi_input_policy_trains_and_reloads_with_cnn_output_dim(tmp_path):
    kwargs = tiny_dbc_kwargs(
        policy_kwargs=dict(net_arch=[16], features_extractor_kwargs=dict(features_dim=8, cnn_output_dim=12))
    )
    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **kwargs).learn(40)
    projection = model.policy.encoder.trunk.projections["pixels"][0]
    assert projection.out_features == 12 and model.policy.encoder.trunk_dim == 12 + 3
    model.save(tmp_path / "model")
    loaded = DBCSAC.load(tmp_path / "model")
    obs = TinyDictEnv().observation_space.sample()
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


def test_use_tanh_defaults_follow_one_rule():
    """Conv encoders follow the authors' code (no tanh); the state encoder ends with tanh (see the module docs)."""
    dict_space = spaces.Dict({"pixels": image_space(9, 24), "state": spaces.Box(-1, 1, (3,))})
    assert not isinstance(PixelEncoder(image_space(size=24)).head[-1], nn.Tanh)
    assert not isinstance(MultiInputEncoder(dict_space).head[-1], nn.Tanh)
    assert isinstance(MlpEncoder(spaces.Box(-1, 1, (3,))).head[-1], nn.Tanh)


def test_mlp_policy_on_images_warns_and_points_to_cnn_policy():
    with pytest.warns(UserWarning, match=r"flattens their 9216 pixels into a Linear layer; use 'CnnPolicy' for images"):
        DBCSAC("MlpPolicy", image_env(), **tiny_dbc_kwargs())
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # state vectors: not a word
        DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs())
