"""benchmarks/cartpole_behaviour.py: a policy's episode described from the physics."""

import numpy as np
import pytest
import torch as th
from benchmark_modules import load_benchmark

from sb3_dbc import DBCSAC, EncoderSAC


def test_an_episode_is_described_by_the_poles_angle_speed_and_the_carts_place(tmp_path):
    behaviour = load_benchmark("cartpole_behaviour")
    env_kwargs = {"image_size": 32, "action_repeat": 8, "frame_stack": 3}
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, **env_kwargs)
    DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [8]}, seed=0).save(tmp_path / "model.zip")
    model = behaviour.load_model(str(tmp_path / "model.zip"))
    assert isinstance(model, DBCSAC)
    episode = behaviour.episode_behaviour(model, seed=1, env_kwargs=env_kwargs)
    assert episode["agent_steps"] == 125  # 1000 physics steps at action repeat 8
    assert 0 <= episode["upright"] <= 1 and 0 <= episode["below_horizontal"] <= 1
    assert episode["upright"] + episode["below_horizontal"] <= 1
    assert episode["angular_speed"] >= 0 and episode["cart_distance"] >= 0
    assert len(episode["cosines"]) == 13 and all(-1 <= c <= 1 for c in episode["cosines"])
    # The swing-up task starts with the pole hanging down.
    assert episode["cosines"][0] < -0.9


def test_the_actors_saturation_and_both_entropy_estimates_at_visited_states(tmp_path):
    behaviour = load_benchmark("cartpole_behaviour")
    env_kwargs = {"image_size": 32, "action_repeat": 8, "frame_stack": 3}
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, **env_kwargs)
    model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [8]}, seed=0)
    observations = np.stack([env.reset(seed=seed)[0] for seed in range(3)])
    wide = behaviour.actor_saturation(model, observations, samples=256)
    assert wide["saturated"] < 0.05 and wide["mean_saturated"] == 0  # an untrained actor: std about 1, mean about 0
    # Unsaturated, the two log-determinants agree to ~1e-6 per draw.
    assert abs(wide["entropy_epsilon"] - wide["entropy_exact"]) < 1e-3
    # A mean far out in the tail: every draw saturates, SB3's estimate stops at log(1e-6) and the exact one does not.
    with th.no_grad():
        model.policy.actor.mu.bias.fill_(20.0)
        model.policy.actor.mu.weight.zero_()
    far = behaviour.actor_saturation(model, observations, samples=256)
    assert far["saturated"] == 1 and far["mean_saturated"] == 1
    # Per draw: exact log|da/du| is about 2 log 2 - 2u = -38.6 at u = 20; SB3's is log(1e-6) = -13.8.
    assert far["entropy_epsilon"] - far["entropy_exact"] == pytest.approx(-13.8155 + 38.6137, abs=0.5)
    assert behaviour.actor_saturation(model, observations, samples=256) == far  # seeded draws


def test_the_critics_spread_over_actions_is_zero_for_a_critic_blind_to_actions(tmp_path):
    behaviour = load_benchmark("cartpole_behaviour")
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, image_size=32, action_repeat=8, frame_stack=3)
    model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [8]}, seed=0)
    observations = np.stack([env.reset(seed=seed)[0] for seed in range(3)])
    spread = behaviour.critic_readout(model, observations)
    # By hand, one state and one action at a time: the batched grid pairs each state with every action.
    by_hand = []
    with th.no_grad():
        for observation in observations:
            obs, _ = model.policy.obs_to_tensor(observation[None])
            q = [min(float(v) for v in model.critic(obs, th.tensor([[a]], dtype=th.float32))) for a in np.linspace(-1, 1, 21)]
            by_hand.append((max(q) - min(q), max(q)))
    assert spread["spread"] == pytest.approx(float(np.median([d for d, _ in by_hand])), rel=1e-4, abs=1e-6)
    assert spread["q"] == pytest.approx(float(np.median([m for _, m in by_hand])), rel=1e-4, abs=1e-6)
    assert spread["spread"] > 0
    with th.no_grad():  # Q = the last layer's bias + w * ReLU(...) with w = 0 on everything: the same Q everywhere
        for q_net in model.critic.q_networks:
            q_net[-1].weight.zero_()
            q_net[-1].bias.fill_(3.0)
    blind = behaviour.critic_readout(model, observations)
    assert (blind["spread"], blind["q"]) == (0.0, 3.0)


def test_the_latent_scale_of_a_tanh_latent_is_bounded_by_one_per_dimension(tmp_path):
    behaviour = load_benchmark("cartpole_behaviour")
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, image_size=32, action_repeat=8, frame_stack=3)
    observations = np.stack([env.reset(seed=seed)[0] for seed in range(4)])
    for use_tanh in (False, True):
        policy_kwargs = {"net_arch": [8], "features_extractor_kwargs": {"features_dim": 6, "use_tanh": use_tanh}}
        model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs=policy_kwargs, seed=0)
        with th.no_grad():  # LayerNorm's gain scaled up: an unbounded latent grows, a tanh one saturates at 1
            model.critic.features_extractor.head[1].weight.fill_(10.0)
        scale = behaviour.critic_readout(model, observations)
        with th.no_grad():
            z = model.critic.extract_features(model.policy.obs_to_tensor(observations)[0], model.critic.features_extractor)
        assert scale["l1"] == pytest.approx(float(z.abs().sum(1).median()), rel=1e-5)
        assert scale["max_abs"] <= 1.0 if use_tanh else scale["max_abs"] > 5.0
        assert scale["layer_norm_gain"] == pytest.approx(10.0)
        assert scale["dim_std"] >= 0


def test_the_action_share_of_the_critic_s_first_layer_by_hand():
    behaviour = load_benchmark("cartpole_behaviour")
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, image_size=32, action_repeat=8, frame_stack=3)
    observations = np.stack([env.reset(seed=seed)[0] for seed in range(4)])
    policy_kwargs = {"net_arch": [3], "features_extractor_kwargs": {"features_dim": 2}}
    model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs=policy_kwargs, seed=0)
    with th.no_grad():
        z = model.critic.extract_features(model.policy.obs_to_tensor(observations)[0], model.critic.features_extractor)
        # Units: z_0 + 2 a, 0, 3 a. Latent variance: Var(z_0); action variance: (4 + 9) / 3.
        weight = th.tensor([[1.0, 0.0, 2.0], [0.0, 0.0, 0.0], [0.0, 0.0, 3.0]])
        for q_net in model.critic.q_networks:
            q_net[0].weight.copy_(weight)
    latent_variance = float(z[:, 0].var(unbiased=False))
    assert latent_variance > 0
    expected = (13 / 3) / (13 / 3 + latent_variance)
    assert behaviour.critic_readout(model, observations)["action_share"] == pytest.approx(expected, rel=1e-5)
    with th.no_grad():  # no weight on the action: the first layer sees only the state
        for q_net in model.critic.q_networks:
            q_net[0].weight[:, 2] = 0.0
    assert behaviour.critic_readout(model, observations)["action_share"] == 0.0


def test_the_env_follows_the_models_image_size_and_the_benchmarks_setting(tmp_path):
    behaviour = load_benchmark("cartpole_behaviour")
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, image_size=32, action_repeat=8, frame_stack=3)
    model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [8]}, seed=0)
    assert behaviour.env_kwargs_for(model) == {"image_size": 32, "action_repeat": 8, "frame_stack": 3, "distractor": "none"}
    video = behaviour.env_kwargs_for(model, "video")
    assert video["distractor"] == "video" and video["distractor_kwargs"]["photos"][0] == "astronaut"  # the training half
    episode = behaviour.episode_behaviour(model, seed=1, env_kwargs=video)
    assert episode["agent_steps"] == 125
    with pytest.raises(ValueError, match="setting must be one of \\['none', 'video'\\], got 'gas'"):
        behaviour.env_kwargs_for(model, "gas")


def test_the_bisimulation_scale_of_a_model_by_hand():
    behaviour = load_benchmark("cartpole_behaviour")
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, image_size=32, action_repeat=8, frame_stack=3)
    policy_kwargs = {"net_arch": [8], "features_extractor_kwargs": {"features_dim": 6}}
    model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs=policy_kwargs, bisim_discount=0.5, seed=0)
    # default_rng(0).permutation(3) pairs (0, 3), (0.5, 0), (3, 0.5): smooth-L1 gaps 2.5, 0.125, 2.0.
    scale = behaviour.bisimulation_scale(model, np.array([0.0, 0.5, 3.0]))
    assert scale["distance"] == "smooth_l1_per_dim" and scale["discount"] == 0.5
    assert scale["reward_term"] == pytest.approx(4.625 / 3)
    assert scale["target"] == pytest.approx(2 * 4.625 / 3)
    assert scale["gap"] == pytest.approx(2 * 4.625 / 3 + 0.5)  # smooth-L1 inverted above 0.5
    assert scale["gain"] == pytest.approx((2 * 4.625 / 3 + 0.5) * np.sqrt(np.pi) / 2)
    # The paper's L1 spreads the target over the 6 coordinates; gamma (0.99) when no bisimulation discount is given.
    model_l1 = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs=policy_kwargs, bisim_distance="l1", seed=0)
    scale = behaviour.bisimulation_scale(model_l1, np.array([0.0, 0.5, 3.0]))
    assert scale["gap"] == pytest.approx(6.0 / 3 / 0.01 / 6)
    assert (
        behaviour.bisimulation_scale(EncoderSAC("CnnPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [8]}), [0, 1])
        is None
    )


def test_the_latents_pair_gap_is_over_a_permutations_pairs():
    behaviour = load_benchmark("cartpole_behaviour")
    env = behaviour.make_dmc_env("cartpole", "swingup", seed=0, image_size=32, action_repeat=8, frame_stack=3)
    observations = np.stack([env.reset(seed=seed)[0] for seed in range(3)])
    model = DBCSAC("CnnPolicy", env, buffer_size=10, policy_kwargs={"net_arch": [8]}, seed=0)
    with th.no_grad():
        z = model.critic.extract_features(model.policy.obs_to_tensor(observations)[0], model.critic.features_extractor)
    expected = (z - z[[2, 0, 1]]).abs().mean()  # default_rng(0).permutation(3) is [2, 0, 1]
    assert behaviour.critic_readout(model, observations)["pair_gap"] == pytest.approx(float(expected), rel=1e-5)
