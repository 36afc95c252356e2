"""benchmarks/cartpole_behaviour.py: a policy's episode described from the physics."""

from benchmark_modules import load_benchmark

from sb3_dbc import DBCSAC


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
