"""DBCSAC save/load round-trips everything: networks, targets, dynamics head, optimizers, counters."""

import inspect
import zipfile

import numpy as np
import pytest
import torch as th
from dbc_fakes import TinyImageEnv, TinyStateEnv, single_thread, tiny_dbc_kwargs  # noqa: F401  (single_thread: fixture)
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.logger import configure
from stable_baselines3.common.utils import set_random_seed

from sb3_dbc import DBCSAC, EncoderSAC, ObjectiveSAC, ReconstructionSAC, freeze_encoder
from sb3_dbc.objective_sac import ObjectiveSACPolicy

pytestmark = pytest.mark.usefixtures("single_thread")


def assert_same(a, b, where: str = "") -> None:
    """Recursive equality of (nested) state dicts, tensors and plain values."""
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, th.Tensor):
        assert th.equal(a, b), where
    else:
        assert a == b, where


def observations(env, n: int = 5) -> np.ndarray:
    env.reset(seed=1)
    return np.stack([env.step(env.action_space.sample())[0] for _ in range(n)])


@pytest.mark.parametrize(
    ("env_class", "policy", "overrides"),
    [
        (TinyImageEnv, "CnnPolicy", {}),
        (TinyImageEnv, "CnnPolicy", {"transition_model": "ensemble", "ensemble_size": 2, "update_order": "sequential"}),
        (TinyStateEnv, "MlpPolicy", {"transition_model": "deterministic", "ent_coef": 0.2, "bisim_distance": "l1"}),
        # A bisimulation variant: its options (and its objective) come back, and training continues exactly.
        (
            TinyImageEnv,
            "CnnPolicy",
            {
                "bisim_distance": "mico",
                "bisim_distance_kwargs": {"beta": 0.2},
                "latent_max_norm": 3.0,
                "intrinsic_reward_coef": 0.05,
            },
        ),
    ],
)
def test_round_trip(tmp_path, env_class, policy, overrides):
    model = DBCSAC(policy, env_class(), **tiny_dbc_kwargs(encoder_tau=0.07, actor_lr=3e-4, **overrides))
    model.learn(45)  # 13 updates: an odd count, so the global counter's parity matters for the next actor step
    obs = observations(env_class())
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")

    loaded = DBCSAC.load(tmp_path / "model.zip", env=env_class())
    loaded.load_replay_buffer(tmp_path / "buffer.pkl")
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], actions)
    assert loaded._n_updates == model._n_updates == 13
    for name in ("encoder_tau", "bisim_coef", "bisim_distance", "transition_model", "update_order", "actor_lr", "tau"):
        assert getattr(loaded, name) == getattr(model, name)
    for name in ("bisim_distance_kwargs", "latent_max_norm", "intrinsic_reward_coef"):
        default = inspect.signature(DBCSAC).parameters[name].default
        expected = overrides.get(name, default if default is not None or name != "bisim_distance_kwargs" else {})
        assert getattr(loaded, name) == getattr(model, name) == expected, name
    assert loaded.policy.aux_objective.distance_options == model.policy.aux_objective.distance_options
    assert type(loaded.policy.aux_objective) is type(model.policy.aux_objective)
    # Every state dict SB3 saves (policy with encoder, target encoder, actor head, critics, dynamics head and
    # reward decoder; every optimizer) and the entropy coefficient.
    state_dicts, variables = model._get_torch_save_params()
    expected = {"policy", "actor.optimizer", "critic.optimizer", "policy.encoder_optimizer", "policy.aux_optimizer"}
    assert expected <= set(state_dicts)
    for name, saved in model.get_parameters().items():
        assert_same(saved, loaded.get_parameters()[name], name)
    for name in variables:
        assert th.equal(getattr(model, name), getattr(loaded, name))
    assert any("aux_objective.transition_model" in key for key in loaded.policy.state_dict())
    assert any(key.startswith("critic_target.features_extractor.") for key in loaded.policy.state_dict())

    # Training continues exactly where the original would have gone.
    loaded.set_logger(configure(folder=None, format_strings=[]))  # learn() would set it up
    for agent in (model, loaded):
        set_random_seed(123)
        agent.train(gradient_steps=3, batch_size=16)
    assert_same(model.policy.state_dict(), loaded.policy.state_dict(), "policy after 3 more updates")
    loaded.learn(20, reset_num_timesteps=False)
    assert loaded._n_updates > model._n_updates


def test_learning_rate_schedules_and_groups_survive_loading(tmp_path):
    def schedule(progress: float) -> float:
        return 1e-3 * progress

    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(learning_rate=schedule, encoder_lr=2e-4, objective_lr=5e-4))
    model.learn(40)
    model.save(tmp_path / "model.zip")
    loaded = DBCSAC.load(tmp_path / "model.zip", env=TinyImageEnv())
    loaded.learn(40)
    assert loaded.actor.optimizer.param_groups[0]["lr"] < 1e-3  # the schedule decays with progress
    assert loaded.policy.encoder_optimizer.param_groups[0]["lr"] == pytest.approx(2e-4)
    assert loaded.policy.aux_optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    assert loaded.policy.aux_optimizer.param_groups[0]["weight_decay"] == pytest.approx(1e-7)


def test_policy_alone_round_trip(tmp_path):
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs(transition_model="ensemble", ensemble_size=2))
    model.learn(40)
    obs = observations(TinyImageEnv())
    model.policy.save(tmp_path / "policy.pt")
    policy = ObjectiveSACPolicy.load(tmp_path / "policy.pt")
    np.testing.assert_array_equal(policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert_same(model.policy.state_dict(), policy.state_dict())


def test_load_without_env_predicts(tmp_path):
    model = DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs())
    model.learn(40)
    model.save(tmp_path / "model.zip")
    loaded = DBCSAC.load(tmp_path / "model.zip")
    obs = observations(TinyStateEnv())
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])


# ---------------------------------------------------------------------------------------------------------------
# Loading what another class saved, or a damaged file
# ---------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("loader", [DBCSAC, EncoderSAC, ReconstructionSAC, ObjectiveSAC])
def test_load_of_a_plain_sac_zip_names_sac(tmp_path, loader):
    SAC("MlpPolicy", TinyStateEnv(), buffer_size=50, policy_kwargs=dict(net_arch=[8])).save(tmp_path / "sac")
    with pytest.raises(ValueError, match=r"sac.zip' was saved by stable_baselines3\.SAC .*SACPolicy.*not by "):
        loader.load(tmp_path / "sac.zip")
    with pytest.raises(ValueError, match=r"load it with stable_baselines3\.SAC\.load"):
        loader.load(tmp_path / "sac")  # without the suffix, as SB3 accepts


def test_load_of_an_on_policy_zip_names_its_algorithm(tmp_path):
    PPO("MlpPolicy", TinyStateEnv(), n_steps=8, batch_size=8, policy_kwargs=dict(net_arch=[8])).save(tmp_path / "ppo")
    with pytest.raises(ValueError, match=r"saved by stable_baselines3\.PPO .*stable_baselines3\.PPO\.load"):
        DBCSAC.load(tmp_path / "ppo.zip")


def test_load_of_a_sibling_methods_zip_names_it(tmp_path):
    DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs()).save(tmp_path / "dbc.zip")
    EncoderSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs()).save(tmp_path / "encoder.zip")
    with pytest.raises(ValueError, match=r"dbc.zip' was saved by DBCSAC \(sb3_dbc\.dbc\.dbc\.DBCSAC\), not by EncoderSAC"):
        EncoderSAC.load(tmp_path / "dbc.zip")
    with pytest.raises(ValueError, match=r"saved by DBCSAC .*not by ObjectiveSAC: load it with DBCSAC\.load"):
        ObjectiveSAC.load(tmp_path / "dbc.zip")  # it would rebuild the objective without DBCSAC's arguments
    with pytest.raises(ValueError, match=r"saved by EncoderSAC .*load it with EncoderSAC\.load"):
        DBCSAC.load(tmp_path / "encoder.zip")

    class MyDBCSAC(DBCSAC):
        pass

    # A subclass training the same objective loads its parent's zip, and saves as itself.
    loaded = MyDBCSAC.load(tmp_path / "dbc.zip")
    assert type(loaded) is MyDBCSAC and loaded._saved_class.endswith("MyDBCSAC")


def test_load_of_a_zip_that_names_no_saving_class_checks_the_objective(tmp_path):
    model = DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs())
    model.save(tmp_path / "old.zip", exclude=["_saved_class"])
    with pytest.raises(ValueError, match=r"training BisimulationObjective, not by EncoderSAC .*DBCSAC\.load"):
        EncoderSAC.load(tmp_path / "old.zip")
    assert DBCSAC.load(tmp_path / "old.zip")._saved_class == "sb3_dbc.dbc.dbc.DBCSAC"
    # A class that cannot be imported here (a script's own subclass): the objective decides too.
    model._saved_class = "no_such_module.MyDBCSAC"
    model.save(tmp_path / "script.zip")
    with pytest.raises(ValueError, match=r"training BisimulationObjective, not by EncoderSAC"):
        EncoderSAC.load(tmp_path / "script.zip")
    assert isinstance(DBCSAC.load(tmp_path / "script.zip"), DBCSAC)


def test_load_of_a_truncated_or_corrupt_file_says_so(tmp_path):
    DBCSAC("MlpPolicy", TinyStateEnv(), **tiny_dbc_kwargs()).save(tmp_path / "model.zip")
    content = (tmp_path / "model.zip").read_bytes()
    (tmp_path / "cut.zip").write_bytes(content[:-100])
    with pytest.raises(ValueError, match=r"Cannot load '.*cut\.zip': the file is truncated or is not a model zip"):
        DBCSAC.load(tmp_path / "cut.zip")
    damaged = bytearray(content)
    middle = len(content) // 2
    damaged[middle : middle + 64] = bytes(64)
    (tmp_path / "damaged.zip").write_bytes(bytes(damaged))
    with pytest.raises(ValueError, match=r"Cannot load '.*damaged\.zip': the file is corrupt"):
        DBCSAC.load(tmp_path / "damaged.zip")
    (tmp_path / "notes.zip").write_text("not a model")
    with pytest.raises(ValueError, match=r"notes\.zip': the file is truncated, corrupt or not a model zip"):
        DBCSAC.load(tmp_path / "notes.zip")
    with pytest.raises(FileNotFoundError, match="No model zip at"):
        DBCSAC.load(tmp_path / "missing")
    with open(tmp_path / "model.zip", "rb") as file:  # a file object is checked and read from its start
        assert isinstance(DBCSAC.load(file), DBCSAC)


# ---------------------------------------------------------------------------------------------------------------
# Saving without optimizer states; a frozen encoder
# ---------------------------------------------------------------------------------------------------------------


def test_save_without_optimizers_is_smaller_and_predicts_the_same(tmp_path):
    model = DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs())
    model.learn(45)
    obs = observations(TinyImageEnv())
    model.save(tmp_path / "full.zip")
    model.save(tmp_path / "shared.zip", include_optimizers=False)
    full, shared = ((tmp_path / name).stat().st_size for name in ("full.zip", "shared.zip"))
    assert shared < 0.6 * full, (shared, full)
    with zipfile.ZipFile(tmp_path / "shared.zip") as archive:
        assert not [name for name in archive.namelist() if "optimizer" in name]
    assert model._optimizers_saved  # the model itself still saves everything by default

    loaded = DBCSAC.load(tmp_path / "shared.zip", env=TinyImageEnv())
    np.testing.assert_array_equal(loaded.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0])
    assert_same(loaded.policy.state_dict(), model.policy.state_dict(), "policy")
    with pytest.warns(UserWarning, match="include_optimizers=False: training continues with fresh optimizers"):
        loaded.learn(30)
    loaded.save(tmp_path / "again.zip")  # after training, its own optimizer states are saved again
    with zipfile.ZipFile(tmp_path / "again.zip") as archive:
        assert "policy.encoder_optimizer.pth" in archive.namelist()
    with pytest.raises(ValueError, match="include_optimizers must be True or False, got 'no'"):
        model.save(tmp_path / "bad.zip", include_optimizers="no")


@pytest.mark.parametrize("algo", [DBCSAC, EncoderSAC])
def test_a_frozen_encoder_stays_frozen_after_save_and_load(tmp_path, algo):
    model = algo("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs())
    model.learn(40)
    freeze_encoder(model)
    assert model.encoder_frozen
    # The target encoder is frozen as it is (a Polyak average of the encoder so far).
    encoders = ("encoder", "target_encoder")
    frozen = {name: {k: v.clone() for k, v in getattr(model.policy, name).state_dict().items()} for name in encoders}
    model.save(tmp_path / "frozen.zip")

    loaded = algo.load(tmp_path / "frozen.zip", env=TinyImageEnv())
    assert loaded.encoder_frozen
    for encoder in (loaded.policy.encoder, loaded.policy.target_encoder):
        assert not list(encoder.parameters())
        assert not any(buffer.requires_grad for buffer in encoder.buffers())
    loaded.learn(40, reset_num_timesteps=False)
    for name in encoders:
        assert_same(getattr(loaded.policy, name).state_dict(), frozen[name], name)
    assert not DBCSAC("CnnPolicy", TinyImageEnv(), **tiny_dbc_kwargs()).encoder_frozen
