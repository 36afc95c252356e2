"""sb3_dbc.common.augmentation: DrQ's random shift and its averaging over augmented copies, against hand-computed
examples."""

from types import SimpleNamespace

import pytest
import torch as th
from dbc_fakes import TinyDictEnv, TinyImageEnv, tiny_dbc_kwargs

from sb3_dbc import DBCSAC, EncoderSAC
from sb3_dbc.common.augmentation import check_augmentation, random_shift, shift_images

IMAGE = th.arange(16, dtype=th.uint8).reshape(1, 1, 4, 4)  # rows 0-3, 4-7, 8-11, 12-15


def test_identity_offset_returns_the_image():
    assert th.equal(shift_images(IMAGE, th.tensor([[1, 1]]), pad=1), IMAGE)


def test_known_shift_replicates_the_border():
    # Offset (0, 2) with pad 1: the window starts one row above (replicated row 0) and one column right.
    out = shift_images(IMAGE, th.tensor([[0, 2]]), pad=1)
    expected = th.tensor([[1, 2, 3, 3], [1, 2, 3, 3], [5, 6, 7, 7], [9, 10, 11, 11]], dtype=th.uint8)
    assert th.equal(out[0, 0], expected)
    # Offset (2, 0): one row down, one column left.
    out = shift_images(IMAGE, th.tensor([[2, 0]]), pad=1)
    expected = th.tensor([[4, 4, 5, 6], [8, 8, 9, 10], [12, 12, 13, 14], [12, 12, 13, 14]], dtype=th.uint8)
    assert th.equal(out[0, 0], expected)


def test_matches_replicate_pad_then_crop():
    images = th.rand(5, 3, 7, 6)
    shifts = th.tensor([[0, 0], [4, 4], [1, 3], [2, 2], [3, 0]])
    padded = th.nn.functional.pad(images, (2, 2, 2, 2), mode="replicate")
    expected = th.stack([padded[i, :, dy : dy + 7, dx : dx + 6] for i, (dy, dx) in enumerate(shifts.tolist())])
    assert th.equal(shift_images(images, shifts, pad=2), expected)


def test_channels_of_a_sample_move_together():
    frames = IMAGE.repeat(1, 3, 1, 1)  # three identical "stacked frames"
    out = random_shift(frames.repeat(8, 1, 1, 1), pad=2)
    assert th.equal(out[:, 0], out[:, 1]) and th.equal(out[:, 0], out[:, 2])


def test_shape_and_dtype_are_kept_and_pad_zero_is_identity():
    images = th.randint(0, 256, (6, 9, 12, 12), dtype=th.uint8)
    out = random_shift(images, pad=4)
    assert out.shape == images.shape and out.dtype == th.uint8
    assert th.equal(random_shift(images, pad=0), images)


def test_samples_get_independent_shifts_from_torch_rng():
    images = th.arange(16 * 16, dtype=th.float32).reshape(1, 1, 16, 16).repeat(32, 1, 1, 1)
    th.manual_seed(0)
    out = random_shift(images, pad=4)
    distinct = {tuple(sample.flatten().tolist()) for sample in out}
    assert len(distinct) > 1
    th.manual_seed(0)
    assert th.equal(random_shift(images, pad=4), out)  # seeding reproduces it


def test_check_augmentation():
    assert check_augmentation(None, None) == {}
    assert check_augmentation("shift", None) == {"pad": 4, "target_copies": 1, "q_copies": 1}
    assert check_augmentation("shift", {"pad": 2, "q_copies": 2}) == {"pad": 2, "target_copies": 1, "q_copies": 2}
    with pytest.raises(ValueError, match="Unknown augmentation 'crop'.*accepted: shift"):
        check_augmentation("crop", None)
    with pytest.raises(ValueError, match=r"Unknown augmentation_kwargs.*\['padding'\].*accepted: pad"):
        check_augmentation("shift", {"padding": 2})
    with pytest.raises(ValueError, match="pad'\\] must be an integer >= 0, got -1"):
        check_augmentation("shift", {"pad": -1})
    with pytest.raises(ValueError, match="need an augmentation"):
        check_augmentation(None, {"pad": 2})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"target_copies": 0}, r"augmentation_kwargs\['target_copies'\] must be an integer >= 1, got 0"),
        ({"q_copies": 1.5}, r"augmentation_kwargs\['q_copies'\] must be an integer >= 1, got 1.5"),
        ({"copies": 2}, r"Unknown augmentation_kwargs.*copies.*accepted: pad, q_copies, target_copies"),
    ],
)
def test_copy_counts_are_checked(kwargs, message):
    with pytest.raises((TypeError, ValueError), match=message):
        check_augmentation("shift", kwargs)


# --- DrQ's averaging over augmented copies (target_copies K, q_copies M) ----------------------------------------


def _stub_networks(model, log_probs: list[float]) -> None:
    """Replace the actor's sampling and the Q heads by functions of their inputs that a test can compute by hand: the
    next action is 0 with the given log-probabilities, and the Q heads read the first two latent coordinates."""
    action_dim = model.action_space.shape[0]
    model.actor.action_log_prob_from_trunk = lambda h: (th.zeros(len(h), action_dim), th.tensor(log_probs[: len(h)]))
    model.policy.q_values = lambda critic, z, actions: z[:, :2]


def test_td_target_is_the_mean_of_the_targets_of_k_copies():
    model = EncoderSAC("CnnPolicy", TinyImageEnv(size=24), **tiny_dbc_kwargs(augmentation="shift"))
    _stub_networks(model, [1.0, 2.0, 3.0, 4.0])
    # Two samples, two copies stacked: rows 0-1 are copy 1, rows 2-3 copy 2. min over the two heads: 10, 18, 14, 26;
    # minus alpha log pi (alpha 0.5): 9.5, 17, 12.5, 24; mean over the copies: 11 and 20.5.
    target_next_z = th.tensor([[10.0, 12.0], [20.0, 18.0], [14.0, 16.0], [30.0, 26.0]])
    data = SimpleNamespace(rewards=th.tensor([[1.0], [2.0]]), dones=th.tensor([[0.0], [1.0]]))
    target = model.policy.soft_td_target(
        data.rewards, data.dones, th.zeros(4, 8), target_next_z, th.tensor(0.5), 0.9, copies=2
    )
    assert th.allclose(target, th.tensor([[1.0 + 0.9 * 11.0], [2.0]]))
    # One copy: the first copy's target alone (9.5 for the first sample).
    one = model.policy.soft_td_target(data.rewards, data.dones, th.zeros(2, 8), target_next_z[:2], th.tensor(0.5), 0.9)
    assert th.allclose(one, th.tensor([[1.0 + 0.9 * 9.5], [2.0]]))


def test_critic_loss_sums_the_losses_of_m_copies():
    model = EncoderSAC("CnnPolicy", TinyImageEnv(size=24), **tiny_dbc_kwargs(augmentation="shift"))
    _stub_networks(model, [0.0] * 4)
    z = th.tensor([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0], [7.0, 8.0]])  # copy 1: rows 0-1, copy 2: rows 2-3
    target = th.tensor([[1.0], [2.0]])
    actions = th.zeros(2, model.action_space.shape[0])
    # MSEs against the targets 1, 2: Q1 copy 1 (0, 1) 0.5, copy 2 (4, 5) 20.5; Q2 copy 1 (1, 2) 2.5, copy 2 (5, 6)
    # 30.5. SB3's 0.5 x the sum over heads and copies: 27.
    assert model.policy.critic_loss(z, actions, target, copies=2).item() == pytest.approx(27.0)
    assert model.policy.critic_loss(z[:2], actions, target).item() == pytest.approx(0.5 * (0.5 + 2.5))


@pytest.mark.parametrize("method", [EncoderSAC, DBCSAC])
@pytest.mark.parametrize("update_order", ["fused", "sequential"])
def test_a_step_encodes_m_and_k_copies_and_the_objective_reads_the_first(method, update_order):
    model = method(
        "CnnPolicy",
        TinyImageEnv(size=24),
        **tiny_dbc_kwargs(
            augmentation="shift", augmentation_kwargs={"target_copies": 3, "q_copies": 2}, update_order=update_order
        ),
    )
    model.learn(40)  # a few updates through the averaged path
    batch_sizes = []
    hook = model.policy.encoder.trunk.register_forward_pre_hook(lambda module, args: batch_sizes.append(len(args[0])))
    objective_batches = []
    original = model.policy.aux_objective.forward
    model.policy.aux_objective.forward = lambda batch: objective_batches.append(batch) or original(batch)
    data = model.replay_buffer.sample(8)
    model._gradient_step(data)
    hook.remove()
    # The online trunk: next observations (3 copies, no gradient), then the observations (2 copies, with gradient);
    # the sequential order re-encodes the first copy of each after the critic step for an objective that trains the
    # encoder (DBCSAC's). Both orders skip the objective that trains nothing (EncoderSAC's), and the sequential one
    # its two passes: its only further pass is the actor's (every actor_update_freq updates).
    assert batch_sizes[:2] == [24, 16]
    trains = model.policy.aux_objective.trains_encoder
    if update_order == "sequential" and trains:
        assert batch_sizes[2:4] == [8, 8]
    if update_order == "sequential" and not trains:
        assert batch_sizes[2:] in ([], [8])
    if trains:
        assert len(objective_batches) == 1 and len(objective_batches[0].z) == 8
    else:
        assert objective_batches == []


def test_identical_copies_average_to_one_copy():
    # pad 0: every copy is the batch itself. With the actor's sampling made deterministic, K copies give the one-copy
    # target and M copies M times the one-copy critic loss, through the whole gradient step (from the same weights:
    # the loss is computed before any optimizer steps).
    model = EncoderSAC(
        "CnnPolicy", TinyImageEnv(size=24), **tiny_dbc_kwargs(augmentation="shift", augmentation_kwargs={"pad": 0})
    )
    model.learn(40)
    dim = model.action_space.shape[0]
    model.actor.action_log_prob_from_trunk = lambda h: (th.tanh(h[:, :dim]), h[:, 0])
    weights = {key: value.clone() for key, value in model.policy.state_dict().items()}
    data = model.replay_buffer.sample(8)
    losses = {}
    for copies in (1, 2, 3):
        model.policy.load_state_dict(weights)
        model.augmentation_kwargs.update(target_copies=copies, q_copies=copies)
        losses[copies] = model._gradient_step(data)["critic_loss"].item()
    assert losses[1] > 0
    assert losses[2] == pytest.approx(2 * losses[1], rel=1e-5) and losses[3] == pytest.approx(3 * losses[1], rel=1e-5)


def test_dict_observations_take_the_copies():
    model = DBCSAC(
        "MultiInputPolicy",
        TinyDictEnv(),
        **tiny_dbc_kwargs(augmentation="shift", augmentation_kwargs={"target_copies": 2, "q_copies": 2}),
    )
    model.learn(36)
    assert model._n_updates > 0
