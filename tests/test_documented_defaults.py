"""The ``sb3-dbc`` commands as the README and the guides show them, every flag they leave out at its default.

Only the sizes of the configs are made tiny (a tiny copy of the real config entry at the path the command reads, or
the real sweep file with a smaller budget); no flag is added that would bypass a default, so a default that a later
check refuses (as the demo's ``-n -1`` once was) fails here. ``sb3-dbc demo`` has its own test (test_demo.py);
``sb3-dbc envs`` is run in test_registration.py; ``train --resume`` in test_checkpoints.py.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os

import pytest
import torch as th
import yaml
from cli_fixtures import REPO, write_config
from zoo_log_fakes import write_run

from sb3_dbc import __version__
from sb3_dbc.cli import main
from sb3_dbc.cli import sweep as sweep_cli
from sb3_dbc.cli.commands import shared as cli_shared

ENV_ID = "sb3_dbc/cartpole-swingup-v0"
RUN = "logs/dbcsac/sb3_dbc-cartpole-swingup-v0_1"
#: What shrinks a real config entry: its keys and the rest of its values stay. States, not pixels: rl_zoo3's enjoy
#: runs 1000 agent steps by default, and a software-rendered frame costs about 70 ms on a busy 2-core machine.
TINY_SIZES = {
    "n_timesteps": 60,
    "policy": "MlpPolicy",
    "buffer_size": 100,
    "batch_size": 16,
    "learning_starts": 30,
    "policy_kwargs": "dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=8))",
}
TINY_ENV = {"from_pixels": False, "frame_stack": 1, "action_repeat": 8, "task_kwargs": {"time_limit": 2}}


@pytest.fixture
def one_thread():
    threads = th.get_num_threads()
    yield
    th.set_num_threads(threads)  # the commands set their own thread count in this process


@pytest.fixture
def tiny_dbcsac_configs(tmp_path, monkeypatch):
    """``zoo_configs/dbcsac.yml`` under ``tmp_path`` (the working directory) and as the package's config folder:
    the real file's cartpole-swingup entry with :data:`TINY_SIZES` (25-step episodes of states)."""
    real = yaml.safe_load((REPO / "zoo_configs" / "dbcsac.yml").read_text())[ENV_ID]
    entry = {**real, **TINY_SIZES, "env_kwargs": {**real["env_kwargs"], **TINY_ENV}}
    configs = tmp_path / "zoo_configs"
    configs.mkdir()
    write_config(configs / "dbcsac.yml", {ENV_ID: entry})
    monkeypatch.setattr(cli_shared, "CONFIG_DIR", configs)
    monkeypatch.chdir(tmp_path)
    return configs


def test_version_and_usage(capsys):
    assert main(["--version"]) == 0 and capsys.readouterr().out == f"sb3-dbc {__version__}\n"
    assert main([]) == 2  # the usage, and a non-zero code: no command was given
    out = capsys.readouterr().out
    assert all(f"sb3-dbc {name}" in out for name in ("train", "enjoy", "export", "plot", "envs", "demo", "sweep"))


def test_train_enjoy_export_as_the_guides_show_them(tiny_dbcsac_configs, tmp_path, capsys, one_thread):
    # docs/guides/cli.md: `sb3-dbc train --algo dbcsac --env ... -conf zoo_configs/dbcsac.yml --seed 1`, here without
    # -conf ("the configs are found relative to the package"): -n (the config's n_timesteps), -f (logs), the
    # evaluation flags and the device at their defaults.
    assert main(["train", "--algo", "dbcsac", "--env", ENV_ID, "--seed", "1"]) == 0
    assert (tmp_path / RUN / "sb3_dbc-cartpole-swingup-v0.zip").is_file()
    capsys.readouterr()
    # `sb3-dbc enjoy --algo dbcsac --env ... -f logs --no-render`: rl_zoo3's 1000 steps (40 episodes of 25 steps).
    assert main(["enjoy", "--algo", "dbcsac", "--env", ENV_ID, "-f", "logs", "--no-render"]) == 0
    assert capsys.readouterr().out.count("Episode Length 25") == 40
    # docs/guides/sharing.md: `sb3-dbc export RUN FOLDER`, then `sb3-dbc enjoy --exported FOLDER` (5 episodes, seed 0).
    assert main(["export", RUN, "shared"]) == 0
    assert (tmp_path / "shared" / "model.safetensors").is_file()
    capsys.readouterr()
    assert main(["enjoy", "--exported", "shared"]) == 0
    printed = capsys.readouterr().out
    assert f"shared on {ENV_ID}: mean return" in printed and "over 5 episodes (deterministic actions)" in printed


def test_plot_with_its_defaults(tmp_path, monkeypatch, capsys):
    """`sb3-dbc plot --env ID`: -f logs, every algorithm folder, learning_curves.png and learning_curves.csv."""
    for algo, seed in (("dbcsac", 0), ("sac", 1)):
        write_run(tmp_path / "logs", algo, ENV_ID, 1, [10, 20], [[1.0], [2.0 + seed]], env_kwargs={"action_repeat": 8})
    monkeypatch.chdir(tmp_path)
    assert main(["plot", "--env", ENV_ID]) == 0
    assert (tmp_path / "learning_curves.png").stat().st_size > 0
    rows = (tmp_path / "learning_curves.csv").read_text().splitlines()[1:]
    assert {row.split(",")[1] for row in rows} == {"dbcsac", "sac"}


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs the ray extra")
def test_sweep_with_its_defaults_reaches_train(tmp_path, monkeypatch, capsys, one_thread):
    """`sb3-dbc sweep zoo_configs/sweeps/smoke.yml` (README, docs/sweeps.md) with --output, --address, --device and
    --checkpoint-freq at their defaults: the runs go to sweeps/smoke, on a local Ray, and a cell trains through
    `sb3-dbc train` with the flags the defaults give it. Ray itself is not started (`make test-ray` does that): the
    backend is replaced by one that trains the first cell in this process, with a budget of 120 agent steps."""
    real_load = sweep_cli.load_sweep

    def tiny_budget(path, output):
        return [
            dataclasses.replace(spec, hyperparams={**spec.hyperparams, "n_timesteps": 120}, eval_freq=100)
            for spec in real_load(path, output)
        ]

    seen = {}

    def first_cell_here(specs, workers, report, run, ray):
        seen.update(specs=specs, ray=ray)
        result = run(specs[0])
        print(report(result))
        return [result]

    monkeypatch.setattr(sweep_cli, "load_sweep", tiny_budget)
    monkeypatch.setattr(sweep_cli, "run_sweep", first_cell_here)
    for name in ("OMP_NUM_THREADS", "RAY_COLOR_PREFIX", "RAY_DEDUP_LOGS"):  # set by the command: restored afterwards
        monkeypatch.setenv(name, os.environ.get(name, "1"))
    monkeypatch.chdir(tmp_path)
    assert main(["sweep", str(REPO / "zoo_configs" / "sweeps" / "smoke.yml")]) == 0
    assert seen["ray"].address is None and seen["ray"].cpus_per_run == 1 and seen["ray"].gpus_per_run == 0
    first = seen["specs"][0]
    assert first.folder.startswith(os.path.join("sweeps", "smoke", "base"))
    printed = capsys.readouterr().out
    assert f"base dbcsac {ENV_ID} seed 0: return" in printed
    plot = f"plot: sb3-dbc plot -f {os.path.join('sweeps', 'smoke', 'base')} --env {ENV_ID}"
    assert plot in printed
    # The printed plot command, as docs/sweeps.md shows it, with its default output.
    assert main(plot.split()[2:]) == 0 and (tmp_path / "learning_curves.png").is_file()
