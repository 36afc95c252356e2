"""Resumable checkpoints (sb3_dbc.checkpoints): a killed run resumes exactly where its last checkpoint stopped."""

import contextlib
import io
import json
import os
import pickle
import random
import re
import shutil
import signal
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from pathlib import Path

import numpy as np
import pytest
import torch as th
from dbc_fakes import FrameStackedTinyImageEnv, TinyStateEnv, single_thread, tiny, tiny_dbc_kwargs  # noqa: F401  (single_thread is a fixture)
from stable_baselines3 import SAC
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.save_util import load_from_pkl
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_dbc
from sb3_dbc import DBCSAC, ObjectiveSAC, ResumableCheckpoint
from sb3_dbc.buffers import FrameStackReplayBuffer
from sb3_dbc.checkpoints import (
    CheckpointError,
    CheckpointWriteError,
    complete_checkpoints,
    episode_seed,
    latest_checkpoint,
    load_checkpoint,
    start_fresh_episode,
    write_checkpoint,
)

pytestmark = pytest.mark.usefixtures("single_thread")

TESTS_DIR = Path(__file__).resolve().parent
TOTAL = 60


def pixel_env() -> FrameStackedTinyImageEnv:
    return FrameStackedTinyImageEnv(size=24, max_steps=15)


def pixel_model(env=None, **overrides) -> DBCSAC:
    return DBCSAC("CnnPolicy", env or pixel_env(), **tiny_dbc_kwargs(learning_starts=16, **overrides))


class FreshEpisodeAt(BaseCallback):
    """The uninterrupted reference: start a fresh episode at ``step`` exactly as a run resumed there does."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps == self.step:
            start_fresh_episode(self.model, episode_seed(self.model))

    def _on_step(self) -> bool:
        return True


def parameters(model) -> dict[str, th.Tensor]:
    return {key: value.detach().clone() for key, value in model.policy.state_dict().items()}


def optimizer_states(model) -> list[dict]:
    """Every optimizer's state: ours from the optimizer table (a group added to it is checked too), SB3 SAC's own."""
    if isinstance(model, ObjectiveSAC):
        return [optimizer.state_dict() for optimizer in model._optimizers().values()]
    optimizers = [model.actor.optimizer, model.critic.optimizer, model.ent_coef_optimizer]
    return [optimizer.state_dict() for optimizer in optimizers if optimizer is not None]


def assert_same_training_state(resumed, reference) -> None:
    """Counters, every policy tensor, every optimizer state and the entropy coefficient equal, bit for bit."""
    assert resumed._n_updates == reference._n_updates and resumed._episode_num == reference._episode_num
    ours, theirs = parameters(resumed), parameters(reference)
    assert ours.keys() == theirs.keys()
    for key in ours:
        assert th.equal(ours[key], theirs[key]), key
    for a, b in zip(optimizer_states(resumed), optimizer_states(reference), strict=True):
        for index, state in a["state"].items():
            for name, value in state.items():
                assert th.equal(value, b["state"][index][name]), name
    assert th.equal(resumed.log_ent_coef, reference.log_ent_coef)


def assert_same_buffer(a, b) -> None:
    assert (a.pos, a.full) == (b.pos, b.full)
    for name, value in vars(a).items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, getattr(b, name), err_msg=name)


# ----------------------------------------------------------------------------------------------------------------
# (a) A real SIGKILL after the first checkpoint
# ----------------------------------------------------------------------------------------------------------------

SCRIPT = """
import sys
import torch as th
th.set_num_threads(1)
sys.path.insert(0, {tests!r})
from test_checkpoints import TOTAL, pixel_model
import time
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from sb3_dbc import ResumableCheckpoint

class Slow(BaseCallback):
    # 20 ms per step: the kill (at most 0.4 s after the first checkpoint) lands well before the end.
    def _on_step(self):
        time.sleep(0.02)
        return True

checkpoints = ResumableCheckpoint({folder!r}, save_freq=10, keep_last=2, verbose=1)
pixel_model().learn(TOTAL, callback=CallbackList([checkpoints, Slow()]))
print("DONE", flush=True)
"""


def test_sigkill_after_first_checkpoint_then_resume(tmp_path):
    folder = tmp_path / "checkpoints"
    script = tmp_path / "train.py"
    script.write_text(textwrap.dedent(SCRIPT.format(tests=str(TESTS_DIR), folder=str(folder))))
    env = {**os.environ, "PYTHONPATH": str(TESTS_DIR.parent), "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen(
        [sys.executable, str(script)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True
    )
    try:
        lines = []
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            line = process.stdout.readline()
            assert line, f"the training script ended before its first checkpoint:\n{''.join(lines)}"
            lines.append(line)
            if line.startswith("Checkpoint at step"):
                break
        else:
            pytest.fail("no checkpoint within 240 s")
        time.sleep(random.uniform(0.0, 0.4))  # a random step after the first checkpoint, maybe mid-write
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=30)
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
        process.stdout.close()
    assert process.returncode == -signal.SIGKILL

    newest = latest_checkpoint(folder)
    manifest = json.loads((newest / "manifest.json").read_text())
    step = manifest["step"]
    assert step % 10 == 0 and 10 <= step < TOTAL
    model, _ = load_checkpoint(folder, pixel_env())
    # The buffer holds exactly the transitions of the first `step` steps: those of an in-process run to that step.
    reference = pixel_model()
    reference.learn(step)
    assert isinstance(model.replay_buffer, FrameStackReplayBuffer)
    assert model.replay_buffer.size() == step
    assert_same_buffer(model.replay_buffer, reference.replay_buffer)
    assert model.num_timesteps == step and model._n_updates == reference._n_updates == manifest["n_updates"]

    resumed = sb3_dbc.resume(folder, pixel_env())
    assert resumed.num_timesteps == TOTAL
    # One update per step after learning_starts (16): the counter continues from the saved one.
    assert manifest["n_updates"] == max(0, step - 16)
    assert resumed._n_updates == TOTAL - 16
    assert resumed.replay_buffer.size() == TOTAL
    assert not list(folder.glob(".step_*"))  # a write cut off by the kill was cleared by the resumed run
    assert [s for s, _ in complete_checkpoints(folder)] == [50, TOTAL]  # the last one at the run's end


# ----------------------------------------------------------------------------------------------------------------
# (b) Resumed == uninterrupted with a fresh episode at the same step
# ----------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("kind", ["dbcsac_pixels", "sb3_sac_state"])
def test_resumed_run_equals_uninterrupted_run_with_fresh_episode(tmp_path, kind):
    if kind == "dbcsac_pixels":
        make_env, make_model = pixel_env, pixel_model
    else:

        def make_env():
            return TinyStateEnv(max_steps=15)

        def make_model(env=None):
            return SAC("MlpPolicy", env or make_env(), **tiny(learning_starts=16, policy_kwargs={"net_arch": [16, 16]}))

    step = 35  # mid-episode (episodes of 15 steps): the resumed run cuts the episode in progress
    folder = tmp_path / "checkpoints"
    make_model().learn(TOTAL, callback=ResumableCheckpoint(folder, save_freq=step, keep_last=None, verbose=0))
    resumed = sb3_dbc.resume(folder / f"step_{step}", make_env(), checkpoint=False)

    reference = make_model()
    reference.learn(TOTAL, callback=FreshEpisodeAt(step))

    assert resumed.num_timesteps == reference.num_timesteps == TOTAL
    assert_same_training_state(resumed, reference)
    assert_same_buffer(resumed.replay_buffer, reference.replay_buffer)
    np.testing.assert_array_equal(resumed._last_obs, reference._last_obs)


# ----------------------------------------------------------------------------------------------------------------
# (c) Incomplete checkpoints are never picked; (d) disagreeing parts are refused; (e) keep_last
# ----------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> Path:
    """A folder with complete checkpoints at steps 20 and 40 (a tiny pixel run of 50 steps killed after step 40)."""
    th.set_num_threads(1)
    folder = tmp_path_factory.mktemp("written") / "checkpoints"
    pixel_model().learn(50, callback=ResumableCheckpoint(folder, save_freq=20, keep_last=None, verbose=0))
    shutil.rmtree(folder / "step_50")  # the run's last step: a run killed before it has none
    return folder


def test_incomplete_checkpoints_are_never_picked(tmp_path, written):
    folder = tmp_path / "checkpoints"
    shutil.copytree(written, folder)
    newest = folder / "step_40"
    # A write cut off before the rename: the temporary folder, even with every part in it.
    shutil.copytree(newest, folder / ".step_60.tmp-999999")
    # A folder without a manifest, one with a part missing, one with a truncated part.
    no_manifest = shutil.copytree(newest, folder / "step_70")
    (no_manifest / "manifest.json").unlink()
    missing = shutil.copytree(newest, folder / "step_80")
    (missing / "replay_buffer.pkl").unlink()
    truncated = shutil.copytree(newest, folder / "step_90")
    data = (truncated / "model.zip").read_bytes()
    (truncated / "model.zip").write_bytes(data[: len(data) // 2])
    garbled = shutil.copytree(newest, folder / "step_100")
    (garbled / "manifest.json").write_text('{"format": 1, "st')
    for path in (no_manifest, missing, truncated, garbled):
        manifest = path / "manifest.json"
        if manifest.exists() and path is not garbled:
            content = json.loads(manifest.read_text())
            content["step"] = int(path.name.split("_")[1])
            for entry in content["parts"].values():
                entry["step"] = content["step"]
            manifest.write_text(json.dumps(content))

    assert [step for step, _ in complete_checkpoints(folder)] == [20, 40]
    assert latest_checkpoint(folder) == newest
    model, manifest = load_checkpoint(folder, pixel_env())
    assert manifest["step"] == model.num_timesteps == 40
    with pytest.raises(CheckpointError, match="has no manifest.json"):
        load_checkpoint(no_manifest, pixel_env())
    with pytest.raises(CheckpointError, match="'replay_buffer' .* is missing"):
        load_checkpoint(missing, pixel_env())
    with pytest.raises(CheckpointError, match="bytes, the manifest says"):
        load_checkpoint(truncated, pixel_env())
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / ".step_10.tmp-1").mkdir()
    with pytest.raises(CheckpointError, match="holds no complete checkpoint"):
        sb3_dbc.resume(empty, pixel_env())


def _graft(folder: Path, part: str, source: Path) -> None:
    # Replace one part by the same part of another checkpoint, and fix the manifest's sizes so that only the
    # parts' own steps tell them apart.
    name = {"model": "model.zip", "replay_buffer": "replay_buffer.pkl", "state": "state.pt"}[part]
    shutil.copy(source / name, folder / name)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["parts"][part]["bytes"] = (folder / name).stat().st_size
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.mark.parametrize(
    ("part", "message"),
    [
        ("replay_buffer", "replay buffer step is 20, expected 40"),
        ("model", "model.num_timesteps is 20, expected 40"),
        ("state", "state step is 20, expected 40"),
    ],
)
def test_parts_from_different_steps_are_refused(tmp_path, written, part, message):
    folder = tmp_path / "checkpoints"
    shutil.copytree(written, folder)
    _graft(folder / "step_40", part, folder / "step_20")
    with pytest.raises(CheckpointError, match=f"parts of .*step_40 disagree.*{message}"):
        load_checkpoint(folder / "step_40", pixel_env())
    # A manifest naming another step for a part is refused before anything is loaded.
    manifest_path = folder / "step_20" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    manifest["parts"][part]["step"] = 10
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(CheckpointError, match=f"{part!r} is from step 10, the checkpoint from step 20"):
        load_checkpoint(folder / "step_20", pixel_env())


def test_keep_last_deletes_older_checkpoints_and_prints_disk_use(tmp_path, capsys):
    folder = tmp_path / "checkpoints"
    pixel_model().learn(TOTAL, callback=ResumableCheckpoint(folder, save_freq=10, keep_last=2, verbose=1))
    assert sorted(path.name for path in folder.iterdir()) == ["step_50", "step_60"]
    printed = capsys.readouterr().out
    assert printed.count("Checkpoint at step") == 6  # steps 10 to 50, and the run's last step
    assert "replay buffer" in printed and "per transition" in printed
    # A fresh run into a folder holding checkpoints is refused: nothing of the earlier run is deleted.
    with pytest.raises(ValueError, match="already holds checkpoints of another run"):
        pixel_model().learn(20, callback=ResumableCheckpoint(folder, save_freq=10))
    assert sorted(path.name for path in folder.iterdir()) == ["step_50", "step_60"]


def test_a_failed_write_keeps_the_previous_checkpoint_and_says_why(tmp_path):
    folder = tmp_path / "checkpoints"
    model = pixel_model()
    model.learn(20, callback=ResumableCheckpoint(folder, save_freq=10, keep_last=1, verbose=0))
    model.learn(10, reset_num_timesteps=False)  # on to step 30, without checkpoints
    assert [step for step, _ in complete_checkpoints(folder)] == [20]
    model.unpicklable = threading.Lock()  # what an env holding MuJoCo objects did to a resumed CLI model
    for _ in range(2):  # a new step, then (after a good write) the same step again
        with pytest.raises(CheckpointWriteError) as caught:
            write_checkpoint(model, folder, keep_last=1)
        message = str(caught.value)
        assert "The checkpoint at step 30 could not be written" in message
        assert "saving the model (model.zip) failed (TypeError: cannot pickle '_thread.lock' object)" in message
        kept = [path.name for _, path in complete_checkpoints(folder)]
        assert f"the complete checkpoints already there are kept ({', '.join(kept)})" in message
        assert sorted(path.name for path in folder.iterdir()) == kept  # no temporary folder left
        del model.unpicklable
        write_checkpoint(model, folder, keep_last=1)
        assert [step for step, _ in complete_checkpoints(folder)] == [30]  # keep_last deletes only after success
        model.unpicklable = threading.Lock()
    assert kept == ["step_30"]
    del model.unpicklable
    resumed, _ = load_checkpoint(folder, pixel_env())
    assert resumed.num_timesteps == 30


def test_generators_of_any_package_are_found_and_restored():
    """The search names no package: an env family from a package the checkpoint module has never heard of (a
    class of module ``some_env_family.sim``) has its generators, however deep, saved and put back."""
    from sb3_dbc.checkpoints import random_states, restore_random_states

    class Traffic:
        def __init__(self) -> None:
            self.np_random = np.random.default_rng(0)
            self.legacy = np.random.RandomState(0)

    class FamilyEnv(TinyStateEnv):
        def __init__(self) -> None:
            super().__init__()
            self.world = Traffic()
            self.world.lanes = {"rng": np.random.default_rng(1)}
            self.helper = len  # a function: not searched

    Traffic.__module__ = FamilyEnv.__module__ = "some_env_family.sim"
    model = SAC("MlpPolicy", FamilyEnv(), buffer_size=10, seed=0)
    world = model.get_env().envs[0].unwrapped.world
    states = random_states(model)
    assert {"env0.env.world.np_random", "env0.env.world.legacy", "env0.env.world.lanes[rng]"} <= set(states["env"])
    expected = (world.np_random.random(), world.legacy.rand(), world.lanes["rng"].random())
    assert restore_random_states(model, states) == []
    assert (world.np_random.random(), world.legacy.rand(), world.lanes["rng"].random()) == expected


def test_a_generator_reached_by_two_paths_counts_once():
    """A generator the saved env held at two paths (a wrapper's and, after a reset, its source's) is restored when
    the new env has it at one of them; one the new env has at neither is reported at both."""
    from sb3_dbc.checkpoints import random_states, restore_random_states

    class Source:
        def __init__(self) -> None:
            self.rng: np.random.Generator | None = None

    class SourceEnv(TinyStateEnv):
        def __init__(self) -> None:
            super().__init__()
            self.rng = np.random.default_rng(3)
            self.source = Source()

    saved_env = SourceEnv()
    saved_env.source.rng = saved_env.rng  # as a distractor source holds its wrapper's generator after a reset
    states = random_states(SAC("MlpPolicy", saved_env, buffer_size=10, seed=0))
    assert states["env_aliases"]["env0.env.source.rng"] == "env0.env.rng"
    expected = saved_env.rng.random()

    fresh = SAC("MlpPolicy", SourceEnv(), buffer_size=10, seed=0)  # its source has no generator yet
    assert restore_random_states(fresh, states) == []
    assert fresh.get_env().envs[0].unwrapped.rng.random() == expected

    without_generators = SAC("MlpPolicy", TinyStateEnv(), buffer_size=10, seed=0)
    assert restore_random_states(without_generators, states) == ["env0.env.rng", "env0.env.source.rng"]
    # A checkpoint from before the aliases were saved: each path is a generator of its own.
    older = {key: value for key, value in states.items() if key != "env_aliases"}
    assert restore_random_states(SAC("MlpPolicy", SourceEnv(), buffer_size=10, seed=0), older) == ["env0.env.source.rng"]


@pytest.mark.parametrize("distractor", ["none", "video", "ideal_gas"])
def test_readme_steps_on_a_dmc_env_restore_every_generator(tmp_path, distractor):
    """The long-runs guide's Python steps (docs/guides/long_runs.md: a model with a seed on ``make_dmc_env``,
    resumed onto a new one): every generator of the saved env is found in the new env, so resuming does not warn.
    Shimmy's dm-control env overrides ``np_random``; its gymnasium ``_np_random`` exists only after a seeded reset,
    which the new env has not had. A distractor source holds its wrapper's generator only after the first reset:
    the new env has that generator at the wrapper's path alone, which is enough."""

    def make_env():
        return sb3_dbc.make_dmc_env(
            "cartpole", "swingup", image_size=32, action_repeat=8, render_quality="fast", distractor=distractor
        )

    folder = tmp_path / "ckpt"
    model = DBCSAC("CnnPolicy", make_env(), **tiny_dbc_kwargs(seed=1, learning_starts=10))
    model.learn(30, callback=ResumableCheckpoint(folder, save_freq=20, keep_last=2, verbose=0))
    saved = th.load(folder / "step_20" / "state.pt", weights_only=False)["random_states"]["env"]
    assert any(path.endswith("._np_random") and "_task" not in path for path in saved)  # the lazily made one
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        resumed = sb3_dbc.resume(folder, make_env())
    assert resumed.num_timesteps == 30
    assert not [str(warning.message) for warning in caught if "random generator" in str(warning.message)]


def test_vecnormalize_statistics_are_restored(tmp_path):
    def make_env():
        return VecNormalize(DummyVecEnv([lambda: TinyStateEnv(max_steps=15)]))

    folder = tmp_path / "checkpoints"
    env = make_env()
    model = SAC("MlpPolicy", env, **tiny(learning_starts=16, policy_kwargs={"net_arch": [16, 16]}))
    model.learn(30, callback=ResumableCheckpoint(folder, save_freq=20, verbose=0))
    with open(folder / "step_20" / "vecnormalize.pkl", "rb") as file:
        saved = pickle.load(file)
    resumed_env = make_env()
    model, _ = load_checkpoint(folder / "step_20", resumed_env)
    # The saved statistics, then the fresh episode's first observation (VecNormalize updates them on reset).
    assert resumed_env.obs_rms.count == saved["obs_rms"].count + 1
    assert model.get_vec_normalize_env() is resumed_env
    with pytest.raises(CheckpointError, match="wrap env in VecNormalize"):
        load_checkpoint(folder, TinyStateEnv(max_steps=15))


def snapshot(folder: Path, leave_out: tuple[str, ...] = ()) -> dict[str, tuple[int, bytes]]:
    """Every file under ``folder`` (but those named ``leave_out``) with its modification time and content."""
    return {
        str(path.relative_to(folder)): (path.stat().st_mtime_ns, path.read_bytes())
        for path in sorted(folder.rglob("*"))
        if path.is_file() and path.name not in leave_out
    }


class StopAt(BaseCallback):
    """Stop ``learn`` (a callback returning False) once the run reaches ``step``."""

    def __init__(self, step: int) -> None:
        super().__init__()
        self.step = step

    def _on_step(self) -> bool:
        return self.model.num_timesteps < self.step


def test_a_finished_run_is_not_resumed_and_nothing_in_its_folder_changes(tmp_path):
    folder = tmp_path / "checkpoints"
    model = pixel_model()
    model.learn(TOTAL, callback=ResumableCheckpoint(folder, save_freq=25, keep_last=2, verbose=0))
    # The run's last step gets a checkpoint: the folder itself says that the run reached its total.
    assert [step for step, _ in complete_checkpoints(folder)] == [50, TOTAL]
    before = snapshot(folder)
    for path in (folder, folder / "step_50"):  # the folder, or an older checkpoint in it
        with pytest.warns(UserWarning, match=rf"^{re.escape(str(folder))}: the run already finished at step {TOTAL} "):
            resumed = sb3_dbc.resume(path, pixel_env())
        assert snapshot(folder) == before  # nothing trained, nothing written or deleted
        assert resumed.num_timesteps == TOTAL
        assert_same_training_state(resumed, model)  # the final model, as the run ended
    # An older checkpoint, asked for without writing checkpoints: it is trained from, and still nothing changes.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        branch = sb3_dbc.resume(folder / "step_50", pixel_env(), checkpoint=False)
    assert branch.num_timesteps == TOTAL and branch._n_updates == model._n_updates
    assert snapshot(folder) == before


def test_a_run_stopped_before_its_total_is_not_finished(tmp_path):
    folder = tmp_path / "checkpoints"
    pixel_model().learn(TOTAL, callback=[ResumableCheckpoint(folder, save_freq=25, verbose=0), StopAt(40)])
    assert [step for step, _ in complete_checkpoints(folder)] == [25]  # no checkpoint at the step it stopped at
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "already finished"
        resumed = sb3_dbc.resume(folder, pixel_env())
    assert resumed.num_timesteps == TOTAL
    assert [step for step, _ in complete_checkpoints(folder)] == [50, TOTAL]


def test_a_final_checkpoint_that_cannot_be_written_warns_and_the_run_still_ends(tmp_path):
    class LockAtTheEnd(BaseCallback):
        def _on_step(self) -> bool:
            if self.model.num_timesteps == TOTAL:  # after the last step: only the final checkpoint is left to write
                self.model.unpicklable = threading.Lock()
            return True

    folder = tmp_path / "checkpoints"
    model = pixel_model()
    with pytest.warns(UserWarning, match=f"reached its total of {TOTAL} steps, but its final checkpoint could not be"):
        model.learn(TOTAL, callback=[ResumableCheckpoint(folder, save_freq=25, keep_last=2, verbose=0), LockAtTheEnd()])
    assert model.num_timesteps == TOTAL
    assert [step for step, _ in complete_checkpoints(folder)] == [25, 50]


_ANALYSES: list[int] = []


def fail_the_first_analysis(model, spec) -> dict:
    """A benchmark's analysis that fails once: its run is killed after training, before its result is written."""
    _ANALYSES.append(int(model.num_timesteps))
    if len(_ANALYSES) == 1:
        raise RuntimeError("killed after training")
    return {}


def test_a_benchmark_run_killed_after_training_is_evaluated_without_training_again(tmp_path, capsys):
    from sb3_dbc.experiments.pixel_run import RunSpec, train_run

    env_kwargs = {"image_size": 32, "action_repeat": 8, "render_quality": "fast", "task_kwargs": {"time_limit": 2}}
    model_kwargs = {"batch_size": 8, "learning_starts": 20, "buffer_size": 100}
    model_kwargs["policy_kwargs"] = {"net_arch": [16, 16], "features_extractor_kwargs": {"features_dim": 8}}
    spec = RunSpec(
        "dbcsac", "cartpole", "swingup", 0, TOTAL, str(tmp_path / "run"), env_kwargs=env_kwargs,
        model_kwargs=model_kwargs, final_episodes=1, checkpoint_freq=25, analysis="fail_the_first_analysis",
        analysis_module=__name__,
    )  # fmt: skip
    _ANALYSES.clear()
    with pytest.raises(RuntimeError, match="killed after training"):
        train_run(spec)
    checkpoints = tmp_path / "run" / "checkpoints"
    final = latest_checkpoint(checkpoints)
    assert final.name == f"step_{TOTAL}"
    manifest = json.loads((final / "manifest.json").read_text())
    capsys.readouterr()
    result = train_run(spec)
    assert f"{tmp_path / 'run'}: the run already finished at step {TOTAL}; not trained again" in capsys.readouterr().out
    assert result["resumed_from"] == TOTAL and _ANALYSES == [TOTAL, TOTAL]
    assert result["counters"]["n_updates"] == manifest["n_updates"] == TOTAL - 20  # no update since the end
    assert [point["timesteps"] for point in result["curve"]] == [TOTAL]  # the final evaluation, once


def test_bad_arguments_name_the_value(tmp_path):
    with pytest.raises(ValueError, match="save_freq must be an integer >= 1, got 0"):
        ResumableCheckpoint(tmp_path, save_freq=0)
    with pytest.raises(ValueError, match="keep_last must be an integer >= 1 or None .*, got 0"):
        ResumableCheckpoint(tmp_path, save_freq=10, keep_last=0)
    with pytest.raises(TypeError, match="folder must be a path"):
        ResumableCheckpoint(3, save_freq=10)


# ----------------------------------------------------------------------------------------------------------------
# sb3-dbc train --checkpoint-freq / --resume
# ----------------------------------------------------------------------------------------------------------------


def test_cli_killed_run_resumes_in_the_same_folder(tmp_path):
    from cli_fixtures import ENV_ID, TINY_ENTRY, write_config

    config = write_config(tmp_path / "tiny.yml", {ENV_ID: {**TINY_ENTRY, "n_timesteps": 60, "learning_starts": 20}})
    logs = tmp_path / "logs"
    args = ["train", "--env", ENV_ID, "-conf", config, "-f", str(logs), "--eval-freq", "20", "--eval-episodes", "1"]
    args += ["--seed", "3", "--num-threads", "1", "--checkpoint-freq", "20"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    process = subprocess.Popen(
        [sys.executable, "-m", "sb3_dbc", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True
    )
    lines = []
    try:
        for line in process.stdout:
            lines.append(line)
            if line.startswith("Checkpoint at step 40"):
                os.kill(process.pid, signal.SIGKILL)
                break
        process.wait(timeout=60)
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
        process.stdout.close()
    assert process.returncode == -signal.SIGKILL, "".join(lines)
    run = logs / "dbcsac" / "sb3_dbc-cartpole-swingup-ideal_gas-v0_1"
    assert [step for step, _ in complete_checkpoints(run / "checkpoints")] == [20, 40]

    result = subprocess.run(
        [sys.executable, "-m", "sb3_dbc", "train", "--resume", str(run)], capture_output=True, text=True, env=env, timeout=300
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Resuming" in result.stdout and "at step 40" in result.stdout
    assert sorted(path.name for path in (logs / "dbcsac").iterdir()) == [run.name]  # no new run folder
    model = DBCSAC.load(run / "sb3_dbc-cartpole-swingup-ideal_gas-v0.zip", buffer_size=1)
    assert model.num_timesteps == 60 and model._n_updates == 40
    with np.load(run / "evaluations.npz") as evaluations:
        assert evaluations["timesteps"].tolist() == [20, 40, 60]  # appended after the checkpoint's, not restarted
    monitor = (run / "0.monitor.csv").read_text().splitlines()[2:]
    assert sum(int(row.split(",")[1]) for row in monitor) <= 60


def test_cli_resume_of_a_finished_run_says_so_and_changes_nothing(tmp_path, capsys):
    from cli_fixtures import ENV_ID, TINY_ENTRY, write_config

    from sb3_dbc.cli import main

    config = write_config(tmp_path / "tiny.yml", {ENV_ID: {**TINY_ENTRY, "n_timesteps": TOTAL, "learning_starts": 20}})
    logs = tmp_path / "logs"
    args = ["train", "--env", ENV_ID, "-conf", config, "-f", str(logs), "--eval-freq", "20", "--eval-episodes", "1"]
    assert main([*args, "--seed", "3", "--num-threads", "1", "--checkpoint-freq", "25"]) == 0
    run = logs / "dbcsac" / "sb3_dbc-cartpole-swingup-ideal_gas-v0_1"
    assert [step for step, _ in complete_checkpoints(run / "checkpoints")] == [50, TOTAL]
    capsys.readouterr()
    line = f"{run}: the run already finished at step {TOTAL} (its n_timesteps: {TOTAL}); nothing to resume, nothing changed"
    for written_before_final_checkpoints in (False, True):
        if written_before_final_checkpoints:
            # A run of an older sb3-dbc has no checkpoint at its last step: its final model says that it finished.
            shutil.rmtree(run / "checkpoints" / f"step_{TOTAL}")
        before = snapshot(run)
        for given in (run, run / "checkpoints"):
            assert main(["train", "--resume", str(given)]) == 0
            captured = capsys.readouterr()
            assert captured.out.strip() == line and not captured.err
            assert snapshot(run) == before  # no model, evaluation, monitor file or checkpoint rewritten
    # -n cannot change the total a resumed run continues to (it was ignored).
    assert main(["train", "--resume", str(run), "-n", "100"]) == 2
    error = capsys.readouterr().err
    assert error.startswith(f"sb3-dbc train: error: --resume {run} -n 100: a resumed run continues to the n_timesteps")
    assert f"it was started with ({TOTAL})" in error and len(error.splitlines()) == 1


def _train_until_killed(args, env, kill_after=None, delay=0.0):
    """Run ``python -m sb3_dbc <args>``; SIGKILL it ``delay`` seconds after it prints "Checkpoint at step
    <kill_after>:" (``None``: let it finish). Return its exit code and output."""
    process = subprocess.Popen(
        [sys.executable, "-m", "sb3_dbc", *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True
    )
    lines = []
    try:
        for line in process.stdout:
            lines.append(line)
            if kill_after is not None and line.startswith(f"Checkpoint at step {kill_after}:"):
                time.sleep(delay)  # a random step after the checkpoint: maybe mid-rollout, maybe mid-write
                os.kill(process.pid, signal.SIGKILL)
                break
        process.wait(timeout=120)
    finally:
        if process.poll() is None:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
        process.stdout.close()
    return process.returncode, "".join(lines)


def test_cli_run_killed_twice_at_random_points_equals_an_uninterrupted_run(tmp_path, monkeypatch):
    """Kill, resume, kill the resumed run, resume again: every resumed run writes checkpoints, evaluates and saves a
    best model, and the final model and replay buffer are bit for bit those of an uninterrupted run that starts a
    fresh episode at the two resumed steps."""
    from cli_fixtures import ENV_ID, TINY_ENTRY, write_config

    from sb3_dbc import zoo
    from sb3_dbc.cli import main

    # Killed at 60 and at 120 (the seeded choices below): the last run still writes three checkpoints before 200.
    total, every = 200, 20
    config = write_config(tmp_path / "tiny.yml", {ENV_ID: {**TINY_ENTRY, "n_timesteps": total, "learning_starts": 20}})
    common = ["train", "--env", ENV_ID, "-conf", config, "--eval-freq", str(every), "--eval-episodes", "1", "--seed", "5"]
    common += ["--num-threads", "1", "--checkpoint-freq", str(every), "--save-replay-buffer"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    rng = random.Random(27)  # the kill points
    logs = tmp_path / "logs"
    run = logs / "dbcsac" / "sb3_dbc-cartpole-swingup-ideal_gas-v0_1"
    name = "sb3_dbc-cartpole-swingup-ideal_gas-v0"

    code, output = _train_until_killed([*common, "-f", str(logs)], env, rng.choice([40, 60]), rng.uniform(0, 0.3))
    assert code == -signal.SIGKILL, output[-3000:]
    # Make the evaluations before the kill the worst possible, so that the resumed run's first one is a new best
    # and it saves best_model.zip (the save that shares the checkpoints' model.save()).
    evaluations_path = run / "evaluations.npz"
    with np.load(evaluations_path) as saved:
        evaluations = dict(saved)
    evaluations["results"] = np.full_like(evaluations["results"], -1e9)
    np.savez(evaluations_path, **evaluations)

    resumed_at = []
    for killed in (True, False):
        # The first resumed run is killed two or three checkpoints after its start, at a random moment.
        start = int(latest_checkpoint(run / "checkpoints").name.removeprefix("step_"))
        kill_after = start + every * rng.choice([2, 3]) if killed else None
        code, output = _train_until_killed(["train", "--resume", str(run)], env, kill_after, rng.uniform(0, 0.3))
        assert code == (-signal.SIGKILL if killed else 0), output[-3000:]
        step = int(re.search(r"Resuming .* at step (\d+)", output).group(1))
        resumed_at.append(step)
        assert "random generator" not in output  # every saved generator was restored
        checkpoints = [int(s) for s in re.findall(r"Checkpoint at step (\d+):", output)]
        assert len(checkpoints) >= 2 and checkpoints[0] == step + every, output[-3000:]
        assert len(re.findall(r"Eval num_timesteps=(\d+)", output)) >= 2
        if len(resumed_at) == 1:
            assert "New best mean reward!" in output
            best = DBCSAC.load(run / "best_model.zip", buffer_size=1)
            assert best.num_timesteps > step  # saved by the resumed run (its first evaluation was a new best)
    assert resumed_at[1] > resumed_at[0]
    assert not list((run / "checkpoints").glob(".step_*"))
    with np.load(evaluations_path) as saved:
        assert saved["timesteps"].tolist() == list(range(every, total + 1, every))

    # The uninterrupted reference: one run, in this process, with a fresh episode at each resumed step.
    original_create_callbacks = zoo.DBCExperimentManager.create_callbacks

    def create_callbacks(self):
        original_create_callbacks(self)
        self.callbacks += [FreshEpisodeAt(step) for step in resumed_at]

    monkeypatch.setattr(zoo.DBCExperimentManager, "create_callbacks", create_callbacks)
    reference_run = tmp_path / "reference" / "dbcsac" / run.name
    with contextlib.redirect_stdout(io.StringIO()):
        assert main([*common, "-f", str(tmp_path / "reference")]) == 0

    resumed = DBCSAC.load(run / f"{name}.zip", buffer_size=1)
    reference = DBCSAC.load(reference_run / f"{name}.zip", buffer_size=1)
    assert resumed.num_timesteps == reference.num_timesteps == total
    assert_same_training_state(resumed, reference)
    assert_same_buffer(load_from_pkl(run / "replay_buffer.pkl"), load_from_pkl(reference_run / "replay_buffer.pkl"))
