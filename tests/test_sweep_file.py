"""``sb3-dbc sweep``'s sweep files: the cells they make, and one-line errors before any run (no Ray needed)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

from sb3_dbc.cli import main
from sb3_dbc.cli.sweep import load_sweep, report, train_zoo_run

SWEEPS = Path(__file__).resolve().parents[1] / "zoo_configs" / "sweeps"
ENV = "sb3_dbc/cartpole-swingup-v0"


def sweep_file(tmp_path: Path, **overrides) -> Path:
    content = {
        "methods": {"dbcsac": {"hyperparams": {"batch_size": 16}}, "encodersac": None},
        "envs": {ENV: {"image_size": 32}},
        "seeds": [0, 1],
        "n_timesteps": 100,
    }
    content.update(overrides)
    path = tmp_path / "sweep.yml"
    path.write_text(yaml.safe_dump(content))
    return path


def run_cli(path: Path, tmp_path: Path, capsys) -> tuple[int, str]:
    code = main(["sweep", str(path), "--output", str(tmp_path / "out")])
    return code, capsys.readouterr().err.strip()


def test_the_cells_of_a_grid_and_their_folders(tmp_path):
    path = sweep_file(tmp_path, grid={"learning_rate": [0.001, 0.0003], "tau": [0.01]})
    specs = load_sweep(path, tmp_path / "out")
    assert len(specs) == 2 * 2 * 2  # methods x grid points x seeds
    first = specs[0]
    assert (first.method, first.algo, first.env_id, first.seed) == ("dbcsac", "dbcsac", ENV, 0)
    assert Path(first.folder) == tmp_path / "out" / "learning_rate=0.001,tau=0.01" / "dbcsac" / "sb3_dbc-cartpole-swingup-v0_1"
    assert first.hyperparams == {
        "policy": "CnnPolicy",
        "batch_size": 16,
        "learning_rate": 0.001,
        "tau": 0.01,
        "env_kwargs": {"image_size": 32},
        "n_timesteps": 100,
    }
    assert {Path(spec.folder).name for spec in specs} == {"sb3_dbc-cartpole-swingup-v0_1", "sb3_dbc-cartpole-swingup-v0_2"}


def test_a_config_entry_is_the_base_and_the_env_kwargs_merge_over_it():
    specs = load_sweep(SWEEPS / "paper.yml", "out")
    assert len(specs) == 2 * 4 * 10
    dbcsac = specs[0]
    assert dbcsac.hyperparams["bisim_coef"] == 0.5 and dbcsac.hyperparams["n_timesteps"] == 500_000
    assert dbcsac.hyperparams["env_kwargs"]["image_size"] == 84
    smoke = load_sweep(SWEEPS / "smoke.yml", "out")
    assert len(smoke) == 4 and {spec.method for spec in smoke} == {"dbcsac", "encodersac"}
    assert {spec.hyperparams["env_kwargs"]["image_size"] for spec in smoke} == {32}


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"seed": [0]}, "unknown key 'seed'; accepted: methods, envs, seeds"),
        ({"methods": {"dbcsac": {"hyperparameters": {}}}}, "unknown key methods.dbcsac.'hyperparameters'"),
        ({"envs": {"sb3_dbc/cartpole-swingup-v9": None}}, "envs: environment id 'sb3_dbc/cartpole-swingup-v9' is not"),
        ({"methods": {"dbc": None}}, "methods.dbc.algo: unknown algorithm 'dbc'"),
        ({"grid": {}}, "grid is empty"),
        ({"grid": {"learning_rate": []}}, "grid.learning_rate must be a non-empty list of values, got []"),
        ({"grid": {"bisim_coef": [0.5, 1.0]}}, "grid.bisim_coef: EncoderSAC takes no hyperparameter 'bisim_coef'"),
        (
            {"methods": {"encodersac": {"hyperparams": {"bisim_cof": 1}}}},
            "methods.encodersac.hyperparams.bisim_cof: EncoderSAC takes no hyperparameter 'bisim_cof'",
        ),
        ({"seeds": []}, "seeds is missing or empty"),
        ({"seeds": [0, 0]}, "seeds must be a list of distinct integers >= 0, got [0, 0]"),
        ({"n_timesteps": 0}, "n_timesteps must be an integer >= 1, got 0"),
        ({"methods": {"dbcsac": {"config": "missing.yml"}}}, "methods.dbcsac.config: missing.yml does not exist"),
        ({"envs": {ENV: {"imagesize": 32}}}, f"envs.{ENV}.imagesize (run "),
        (
            {"methods": {"dbcsac": {"hyperparams": {"eval_env_kwargs": {"distracter": "video"}}}}},
            "methods.dbcsac.hyperparams.eval_env_kwargs.distracter (run ",
        ),
        ({"grid": {"env_kwargs": [{"frame_stak": 2}]}}, "grid.env_kwargs.frame_stak (run "),
        ({"envs": {ENV: ["image_size", 32]}}, f"envs.{ENV} must be a mapping of env_kwargs (or empty)"),
    ],
)
def test_a_bad_sweep_file_is_one_line_naming_the_key_before_any_run(tmp_path, capsys, overrides, message):
    code, error = run_cli(sweep_file(tmp_path, **overrides), tmp_path, capsys)
    assert code == 2
    assert len(error.splitlines()) == 1 and error.startswith(f"sb3-dbc sweep: error: sweep file {tmp_path / 'sweep.yml'}: ")
    assert message in error
    assert not (tmp_path / "out").exists()  # nothing started


def test_a_misspelt_env_kwarg_names_the_run_and_the_accepted_keys_before_ray_starts(tmp_path, capsys, monkeypatch):
    import sb3_dbc.cli.sweep as sweep_module

    def no_ray(*args, **kwargs):
        raise AssertionError("Ray was started")

    monkeypatch.setattr(sweep_module, "import_ray", no_ray)
    code, error = run_cli(sweep_file(tmp_path, envs={ENV: {"image_size": 32, "imagesize": 32}}), tmp_path, capsys)
    assert code == 2 and len(error.splitlines()) == 1
    run = tmp_path / "out" / "base" / "dbcsac" / "sb3_dbc-cartpole-swingup-v0_1"
    assert f"envs.{ENV}.imagesize (run {run} and its 1 other seed(s)): unknown env keyword argument 'imagesize' " in error
    assert f"for {ENV} (did you mean 'image_size'?); accepted: action_repeat, background, " in error
    # The distractor options make_dmc_env hands to its distractor spec, and gym.make's own, are accepted.
    accepted = error.split("; accepted: ")[1].split(", ")
    assert {"video_dir", "video_count", "grayscale_background", "max_episode_steps", "task_kwargs"} <= set(accepted)
    assert len(error) < 1000 and not (tmp_path / "out").exists()
    good = {ENV: {"image_size": 32, "video_count": 2, "distractor": "video", "max_episode_steps": 10}}
    assert len(load_sweep(sweep_file(tmp_path, envs=good), tmp_path / "out")) == 4


def test_without_the_ray_extra_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    code, error = run_cli(sweep_file(tmp_path), tmp_path, capsys)
    assert code == 2 and len(error.splitlines()) == 1
    assert "running a sweep on Ray needs ray (pip install 'sb3-dbc[ray]')" in error
    assert not (tmp_path / "out").exists()


def test_bad_resources_are_refused(tmp_path, capsys):
    code = main(["sweep", str(sweep_file(tmp_path)), "--output", str(tmp_path / "out"), "--cpus-per-run", "0"])
    assert code == 2 and "cpus_per_run must be a number > 0, got 0.0" in capsys.readouterr().err


def test_a_run_that_finished_before_its_result_was_written_is_not_trained_again(tmp_path, capsys):
    """A worker that died after training, before writing result.json: the retry, from the run's checkpoints or
    afresh, writes the result and changes nothing else in the run's folder."""
    import torch as th

    tiny = {"buffer_size": 100, "batch_size": 8, "learning_starts": 20}
    tiny["policy_kwargs"] = "dict(net_arch=[16, 16], features_extractor_kwargs=dict(features_dim=8))"
    env_kwargs = {"image_size": 32, "action_repeat": 8, "render_quality": "fast", "task_kwargs": {"time_limit": 2}}
    path = sweep_file(
        tmp_path, methods={"dbcsac": {"hyperparams": tiny}}, envs={ENV: env_kwargs}, seeds=[0], n_timesteps=60, eval_freq=30
    )
    (spec,) = load_sweep(path, tmp_path / "out")
    threads = th.get_num_threads()
    try:
        first = train_zoo_run(spec, checkpoint_freq=25, device="cpu")
        folder = Path(spec.folder)
        assert first["counters"]["num_timesteps"] == 60 and first["final_return"] is not None
        (folder / "result.json").unlink()
        capsys.readouterr()

        def files() -> dict[str, tuple[int, bytes]]:
            return {
                str(item.relative_to(folder)): (item.stat().st_mtime_ns, item.read_bytes())
                for item in sorted(folder.rglob("*"))
                if item.is_file() and item.name != "result.json"
            }

        before = files()
        for checkpoint_freq in (25, 0):  # resumed from its checkpoints, or started afresh
            result = train_zoo_run(spec, checkpoint_freq=checkpoint_freq, device="cpu")
            out = capsys.readouterr().out
            assert f"{folder}: the run already finished at step 60 (its n_timesteps: 60); not trained again" in out
            assert files() == before
            assert result["counters"] == first["counters"] and result["final_return"] == first["final_return"]
            assert result["trained_before"] and "trained by an earlier attempt (not trained again)" in report(result)
            assert (folder / "result.json").is_file()
        # Another config entry in the same folder is another run: trained afresh.
        (folder / "result.json").unlink()
        (spec,) = load_sweep(
            sweep_file(
                tmp_path,
                methods={"dbcsac": {"hyperparams": {**tiny, "batch_size": 4}}},
                envs={ENV: env_kwargs},
                seeds=[0],
                n_timesteps=30,
            ),
            tmp_path / "out",
        )
        result = train_zoo_run(spec, checkpoint_freq=0, device="cpu")
        assert "trained_before" not in result and result["counters"]["num_timesteps"] == 30
    finally:
        th.set_num_threads(threads)
