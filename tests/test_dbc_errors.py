"""Bad input to DBCSAC fails at construction with a message naming the value and what is accepted."""

import gymnasium as gym
import numpy as np
import pytest
from dbc_fakes import TinyImageEnv, TinyStateEnv, single_thread, tiny_dbc_kwargs  # noqa: F401  (single_thread: fixture)
from gymnasium import spaces
from stable_baselines3.common.torch_layers import NatureCNN

from sb3_dbc import DBCSAC
from sb3_dbc.objectives.distances import BISIM_DISTANCES

pytestmark = pytest.mark.usefixtures("single_thread")


class DictObsEnv(gym.Env):
    observation_space = spaces.Dict({"image": spaces.Box(0, 255, (9, 32, 32), np.uint8)})
    action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)


class DiscreteActionEnv(TinyImageEnv):
    def __init__(self) -> None:
        super().__init__()
        self.action_space = spaces.Discrete(3)


def test_cnn_policy_needs_images():
    with pytest.raises(ValueError, match="needs channel-first image observations.*Use 'MlpPolicy' for state vectors"):
        DBCSAC("CnnPolicy", TinyStateEnv(), **tiny_dbc_kwargs())


def test_dict_observations_need_multi_input_policy_and_discrete_actions_are_refused():
    with pytest.raises(ValueError, match="You must use `MultiInputPolicy` when working with dict observation space"):
        DBCSAC("CnnPolicy", DictObsEnv(), **tiny_dbc_kwargs())
    with pytest.raises(ValueError, match=r"needs a continuous \(Box\) action space, got Discrete\(3\)"):
        DBCSAC("CnnPolicy", DiscreteActionEnv(), **tiny_dbc_kwargs())


def test_unknown_policy_alias():
    with pytest.raises(ValueError, match="Policy LstmPolicy unknown"):
        DBCSAC("LstmPolicy", TinyImageEnv(), **tiny_dbc_kwargs())


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"batch_size": 1}, r"batch_size must be an integer >= 2 \(the objective compares pairs\), got 1"),
        ({"batch_size": 0}, "batch_size must be an integer >= 2"),
        (
            {"transition_model": "gaussian"},
            "Unknown transition_model 'gaussian'; accepted: probabilistic, deterministic, ensemble",
        ),
        ({"bisim_distance": "l2"}, f"Unknown bisim_distance 'l2'; accepted: {', '.join(BISIM_DISTANCES)}$"),
        ({"bisim_distance": "cosine"}, f"Unknown bisim_distance 'cosine'; accepted: {', '.join(BISIM_DISTANCES)}$"),
        ({"latent_max_norm": -1}, r"latent_max_norm must be a number > 0 \(or None: off\), got -1"),
        ({"latent_max_norm": 0.0}, "latent_max_norm must be a number > 0 .* got 0.0"),
        ({"intrinsic_reward_coef": -0.5}, "intrinsic_reward_coef must be a number >= 0, got -0.5"),
        (
            {"bisim_distance": "mico", "bisim_distance_kwargs": {"beta": -0.1}},
            r"bisim_distance_kwargs\['beta'\] must be a number >= 0, got -0.1",
        ),
        (
            {"bisim_distance": "simsr", "bisim_distance_kwargs": {"reward_scale": -1.0}},
            r"bisim_distance_kwargs\['reward_scale'\] must be a number >= 0, got -1.0",
        ),
        # An option of another distance is refused rather than ignored.
        (
            {"bisim_distance": "l1", "bisim_distance_kwargs": {"beta": 0.3}},
            r"Unknown bisim_distance_kwargs for bisim_distance='l1' \['beta'\]; accepted: none",
        ),
        (
            {"bisim_distance": "mico", "bisim_distance_kwargs": {"reward_scale": 0.1}},
            r"Unknown bisim_distance_kwargs for bisim_distance='mico' \['reward_scale'\]; accepted: beta",
        ),
        # A misspelt or removed argument names itself, with the closest accepted one.
        ({"bisim_coeff": 0.3}, r"DBCSAC got unknown arguments 'bisim_coeff' \(did you mean 'bisim_coef'\?\)"),
        ({"mico_beta": 0.3}, "DBCSAC got unknown arguments 'mico_beta'.*accepted: .*bisim_distance_kwargs"),
        ({"bisim_distance": "simsr", "latent_max_norm": 1.0}, "latent_max_norm has no effect with bisim_distance='simsr'"),
        ({"bisim_distance": "mico", "bisim_coef": -1.0}, "bisim_coef must be a number >= 0, got -1.0"),
        ({"update_order": "parallel"}, "Unknown update_order 'parallel'; accepted: fused, sequential"),
        ({"bisim_coef": -0.5}, "bisim_coef must be a number >= 0, got -0.5"),
        ({"objective_weight_decay": -1e-7}, "objective_weight_decay must be a number >= 0, got -1e-07"),
        ({"encoder_tau": -0.1}, r"encoder_tau must be a number in \[0, 1\], got -0.1"),
        ({"tau": 1.5}, r"tau must be a number in \[0, 1\], got 1.5"),
        ({"gamma": -0.9}, r"gamma must be a number in \[0, 1\]"),
        ({"actor_update_freq": 0}, "actor_update_freq must be an integer >= 1, got 0"),
        ({"target_update_interval": 0}, "target_update_interval must be an integer >= 1, got 0"),
        ({"transition_model": "ensemble", "ensemble_size": 0}, "ensemble_size must be an integer >= 1, got 0"),
        ({"learning_rate": -1e-3}, r"learning_rate must be > 0 \(or a schedule\), got -0.001"),
        ({"actor_lr": 0.0}, "actor_lr must be > 0"),
        ({"critic_lr": -1.0}, "critic_lr must be > 0"),
        ({"encoder_lr": -1.0}, "encoder_lr must be > 0"),
        ({"objective_lr": -1.0}, "objective_lr must be > 0"),
        ({"ent_coef_lr": -1.0}, "ent_coef_lr must be > 0"),
        ({"ent_coef": -0.1}, "ent_coef must be a number >= 0, 'auto' or 'auto_<initial value > 0>', got -0.1"),
        ({"ent_coef": "auto_-1"}, "ent_coef must be a number >= 0"),
        ({"ent_coef": "automatic"}, "ent_coef must be a number >= 0"),
        ({"actor_betas": (0.9, 1.5)}, r"actor_betas must be two numbers in \[0, 1\)"),
        ({"ent_coef_betas": (0.5,)}, r"ent_coef_betas must be two numbers in \[0, 1\)"),
        ({"ent_coef_loss_on": "alpha"}, "Unknown ent_coef_loss_on 'alpha'.*; accepted: log_ent_coef, ent_coef"),
        (
            {"ent_coef_loss_on": "ent_coef", "ent_coef": 0.1},
            "ent_coef_loss_on='ent_coef' is the loss of a learned entropy coefficient, but ent_coef=0.1 is fixed",
        ),
        (
            {"policy_kwargs": {"aux_objective_kwargs": {}}},
            r"DBCSAC trains BisimulationObjective, .* remove policy_kwargs\['aux_objective_kwargs'\]",
        ),
        (
            {"objective": "reconstruction"},
            "DBCSAC trains BisimulationObjective, configured by its own arguments; remove objective",
        ),
        ({"policy_kwargs": {"optimizer_kwargs": {"betas": (0.9, 0.9)}}}, "Set Adam betas per network"),
        ({"policy_kwargs": {"features_extractor_class": NatureCNN}}, "needs a features extractor split into a shared trunk"),
        ({"policy_kwargs": {"log_std_bounds": (2.0, -10.0)}}, r"log_std_bounds must be \(low, high\) with low < high"),
        ({"policy_kwargs": {"conv_init": "xavier"}}, "Unknown conv_init 'xavier'; accepted: delta_orthogonal, orthogonal"),
        (
            {"policy_kwargs": {"ortho_init": False, "conv_init": "orthogonal"}},
            "conv_init='orthogonal' chooses the kernels of ortho_init=True, but ortho_init is False",
        ),
        ({"policy_kwargs": {"squash_log_det": "clip"}}, "Unknown squash_log_det 'clip'; accepted: epsilon, exact"),
        (
            {"use_sde": True, "policy_kwargs": {"squash_log_det": "exact"}},
            "squash_log_det='exact' replaces the squashed Gaussian's log-determinant, but use_sde=True",
        ),
    ],
)
def test_bad_arguments(overrides, message):
    with pytest.raises((ValueError, TypeError), match=message):
        DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(**overrides))


def test_scaffold_arguments_fail_before_any_buffer_or_network_is_built(monkeypatch):
    # The algorithm's checks run first: a bad value never reaches SB3's setup (which allocates the replay buffer).
    monkeypatch.setattr(DBCSAC, "_setup_model", lambda self: pytest.fail("_setup_model ran"))
    with pytest.raises(ValueError, match="encoder_tau"):
        DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(encoder_tau=2.0))
    with pytest.raises(ValueError, match="batch_size"):
        DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(batch_size=1))


def test_objective_arguments_are_checked_by_the_objective(monkeypatch):
    # The objective's own arguments are checked once, by the objective, when the policy builds it (construction).
    with pytest.raises(ValueError, match="bisim_coef"):
        DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(bisim_coef=-1.0))
    with pytest.raises(ValueError, match="intrinsic_reward_coef"):
        DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(bisim_distance="mico", intrinsic_reward_coef=-1.0))


@pytest.mark.parametrize(
    ("total", "error", "message"),
    [
        (-5, ValueError, r"total_timesteps must be an integer >= 0 \(agent steps to train for\), got -5"),
        ("100", TypeError, r"total_timesteps must be an integer >= 0 .*, got '100' \(str\)"),
        (2.5, TypeError, r"total_timesteps must be an integer >= 0 .*, got 2.5 \(float\)"),
    ],
)
def test_learn_refuses_a_bad_number_of_steps(total, error, message):
    # SB3 itself returns at once for a negative total and fails inside its loop for a string.
    model = DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs())
    with pytest.raises(error, match=message):
        model.learn(total)
    assert model.learn(2.0).num_timesteps == 2  # a float with an integer value (learn(1e5)) is that integer


def test_predict_checks_the_observation():
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs())
    obs = model.observation_space.sample()
    actions, _ = model.predict(obs, deterministic=True)
    # A list of observations is the batch it stands for (SB3 fails on lists of images with AttributeError).
    # A batch of two may take other kernels than a batch of one (CPU-dependent rounding): equal to float32 precision.
    np.testing.assert_allclose(
        model.predict([obs, obs], deterministic=True)[0], np.stack([actions, actions]), rtol=1e-5, atol=1e-6
    )
    np.testing.assert_array_equal(model.predict(obs.tolist(), deterministic=True)[0], actions)
    with pytest.raises(ValueError, match=r"must be an image of integers in \[0, 255\] .*\(uint8\), got float32 values in \[0"):
        model.predict(obs.astype(np.float32) / 255)  # already scaled: the policy would divide by 255 again
    with pytest.raises(ValueError, match=r"got int64 values in \[256, "):
        model.predict(obs.astype(np.int64) + 256)
    with pytest.raises(ValueError, match=r"one image of shape \(9, 24, 24\) or a batch \(n_envs, 9, 24, 24\), got .*\(3,\)"):
        model.predict([1, 2, 3])
    with pytest.raises(ValueError, match="must be one array of numbers; this list cannot be made into one"):
        model.predict([obs, obs[:3]])
    with pytest.raises(TypeError, match="observation must be a numpy array of numbers as the env returns it, got str"):
        model.predict("obs")
    with pytest.raises(ValueError, match="You are probably mixing Gym API with SB3 VecEnv API"):
        model.predict((obs, {}))  # SB3's own message for `env.reset()`'s (obs, info)


def test_predict_checks_dict_observations():
    from dbc_fakes import TinyDictEnv

    model = DBCSAC("MultiInputPolicy", TinyDictEnv(), **tiny_dbc_kwargs())
    obs = model.observation_space.sample()
    model.predict(obs)
    with pytest.raises(ValueError, match=r"observation\['pixels'\] must be an image of integers .*got float64"):
        model.predict({**obs, "pixels": obs["pixels"] / 255.0})
    with pytest.raises(ValueError, match=r"observation lacks the keys \['state'\]"):
        model.predict({"pixels": obs["pixels"]})
    with pytest.raises(ValueError, match=r"Unknown keys of observation \['pixel'\] \(did you mean 'pixels'\?\)"):
        model.predict({**obs, "pixel": obs["pixels"]})
    with pytest.raises(TypeError, match=r"must be a dict of numpy arrays with the keys \['pixels', 'state'\]"):
        model.predict(obs["pixels"])
