"""``sb3-dbc sweep``'s sweep files: the cells they make, and one-line errors before any run (no Ray needed)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
import yaml

from sb3_dbc.cli import main
from sb3_dbc.cli.sweep import load_sweep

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
    ],
)
def test_a_bad_sweep_file_is_one_line_naming_the_key_before_any_run(tmp_path, capsys, overrides, message):
    code, error = run_cli(sweep_file(tmp_path, **overrides), tmp_path, capsys)
    assert code == 2
    assert len(error.splitlines()) == 1 and error.startswith(f"sb3-dbc sweep: error: sweep file {tmp_path / 'sweep.yml'}: ")
    assert message in error
    assert not (tmp_path / "out").exists()  # nothing started


def test_without_the_ray_extra_the_command_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    code, error = run_cli(sweep_file(tmp_path), tmp_path, capsys)
    assert code == 2 and len(error.splitlines()) == 1
    assert "running a sweep on Ray needs ray (pip install 'sb3-dbc[ray]')" in error
    assert not (tmp_path / "out").exists()


def test_bad_resources_are_refused(tmp_path, capsys):
    code = main(["sweep", str(sweep_file(tmp_path)), "--output", str(tmp_path / "out"), "--cpus-per-run", "0"])
    assert code == 2 and "cpus_per_run must be a number > 0, got 0.0" in capsys.readouterr().err
