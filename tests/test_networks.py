"""sb3_dbc.objectives.networks: latent dynamics, reward decoder, observation decoders, Castro's pair distance."""

import pytest
import torch as th
from torch import nn

from sb3_dbc.objectives.networks import (
    EnsembleTransitionModel,
    PairDistanceNetwork,
    PixelDecoder,
    RewardDecoder,
    TransitionModel,
    VectorDecoder,
    make_transition_model,
)


def test_transition_models_and_reward_decoder():
    z, a = th.randn(6, 10), th.rand(6, 3) * 2 - 1
    mu, sigma = TransitionModel(10, 3)(z, a)
    assert mu.shape == sigma.shape == (6, 10)
    assert (sigma >= 1e-4).all() and (sigma <= 10.0).all()
    deterministic = make_transition_model("deterministic", 10, 3)
    mu, sigma = deterministic(z, a)
    assert th.equal(sigma, th.ones_like(mu)) and th.equal(deterministic.sample(mu, sigma), mu)
    ensemble = make_transition_model("ensemble", 10, 3, ensemble_size=4)
    assert isinstance(ensemble, EnsembleTransitionModel) and isinstance(ensemble.members, nn.ModuleList)
    assert len(ensemble.state_dict()) == 4 * len(TransitionModel(10, 3).state_dict())  # every member is saved
    mu, sigma = ensemble(z, a)
    assert mu.shape == sigma.shape == (4, 6, 10)
    assert ensemble.sample(mu, sigma).shape == (6, 10)
    assert RewardDecoder(10)(z).shape == (6, 1)
    with pytest.raises(
        ValueError, match="Unknown transition_model 'linear'; accepted: probabilistic, deterministic, ensemble"
    ):
        make_transition_model("linear", 10, 3)
    with pytest.raises(ValueError, match="ensemble_size must be an integer >= 1"):
        make_transition_model("ensemble", 10, 3, ensemble_size=0)


@pytest.mark.parametrize(("size", "side", "padding"), [(32, 9, 1), (48, 17, 1), (64, 25, 1), (84, 35, 1), (33, 10, 0)])
def test_pixel_decoder_output_matches_the_input_shape(size, side, padding):
    decoder = PixelDecoder(8, (9, size, size))
    assert decoder.map_shape == (32, side, side)  # the encoder's last feature map (35 x 35 at 84 x 84)
    assert decoder(th.randn(2, 8)).shape == (2, 9, size, size)
    deconvs = [m for m in decoder.deconvs if isinstance(m, nn.ConvTranspose2d)]
    # The paper: a fully connected layer, then four 3x3 deconvolutions, 32 channels, stride 1 except the last (2).
    assert [d.stride for d in deconvs] == [(1, 1), (1, 1), (1, 1), (2, 2)]
    assert all(d.kernel_size == (3, 3) for d in deconvs)
    assert [d.out_channels for d in deconvs] == [32, 32, 32, 9]
    assert deconvs[-1].output_padding == (padding, padding)
    assert sum(isinstance(m, nn.ReLU) for m in decoder.deconvs) == 3  # ReLU between, none after the last
    assert not isinstance(decoder.deconvs[-1], nn.ReLU)


def test_pixel_decoder_rectangular_images_and_errors():
    assert PixelDecoder(4, (3, 40, 57), num_filters=8, num_layers=2)(th.randn(1, 4)).shape == (1, 3, 40, 57)
    with pytest.raises(ValueError, match="too small for 4 layers"):
        PixelDecoder(4, (9, 14, 14))
    with pytest.raises(ValueError, match=r"needs a \(channels, height, width\) shape"):
        PixelDecoder(4, (9, 14))
    with pytest.raises(ValueError, match="num_filters must be an integer >= 1"):
        PixelDecoder(4, (9, 32, 32), num_filters=0)


def test_vector_decoder():
    decoder = VectorDecoder(4, 7, hidden_dim=16)
    assert decoder(th.randn(3, 4)).shape == (3, 7)
    with pytest.raises(ValueError, match="hidden_dim must be an integer >= 1"):
        VectorDecoder(4, 7, hidden_dim=0)


def test_pair_distance_network_pairwise_equals_concatenated_pairs():
    psi = PairDistanceNetwork(3, hidden_dim=7).double()
    z = th.randn(5, 3, dtype=th.float64)
    i, j = th.arange(5).repeat_interleave(5), th.arange(5).repeat(5)
    assert th.allclose(psi.pairwise(z).reshape(-1), psi(z[i], z[j]))
    assert psi.hidden.in_features == 6 and psi.hidden.out_features == 7 and psi.out.out_features == 1
    assert PairDistanceNetwork(50).hidden.out_features == 729  # the DBC paper's width
    with pytest.raises(ValueError, match="hidden_dim must be an integer >= 1"):
        PairDistanceNetwork(3, hidden_dim=0)
