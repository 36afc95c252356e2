"""Learning-curve figures, final-return CSV files and observation strips (sb3_dbc.plotting), on synthetic runs."""

import csv
import math

import matplotlib.image
import numpy as np
import pytest
from zoo_log_fakes import write_run

from sb3_dbc import plotting
from sb3_dbc.zoo_logs import FINAL_RETURN_COLUMNS, Run


def test_summarize_runs_writes_png_and_final_return_csv(tmp_path):
    env_a, env_b = "sb3_dbc/cheetah-run-v0", "sb3_dbc/walker-walk-video-v0"
    logs = tmp_path / "logs"
    write_run(logs, "dbcsac", env_a, 1, [500, 1000], [[1.0], [10.0]], env_kwargs={"action_repeat": 2}, seed=1)
    write_run(logs, "dbcsac", env_a, 2, [500, 1000], [[3.0], [20.0]], env_kwargs={"action_repeat": 2}, seed=2)
    write_run(logs, "sac", env_a, 1, [500, 1000], [[0.0], [4.0]], env_kwargs={"action_repeat": 2}, seed=1)
    write_run(logs, "dbcsac", env_b, 1, [250, 500], [[2.0], [3.0]], env_kwargs={"action_repeat": 4}, seed=1)
    png, csv_path, rows = plotting.summarize_runs(logs, ["dbcsac", "sac"], [env_a, env_b], tmp_path / "out" / "c.png")
    assert csv_path == tmp_path / "out" / "c.csv"
    image = matplotlib.image.imread(png)
    assert image.ndim == 3 and image.shape[0] > 100 and image.shape[1] > 400  # two panels side by side

    with open(csv_path, newline="") as file:
        table = list(csv.DictReader(file))
    assert tuple(table[0]) == FINAL_RETURN_COLUMNS
    assert len(table) == 4 + 3  # a row per run, a mean row per (env, algo)
    mean_dbc = next(row for row in table if row["row"] == "mean" and row["algo"] == "dbcsac" and row["env"] == env_a)
    assert float(mean_dbc["final_return"]) == 15.0
    assert math.isclose(float(mean_dbc["sem"]), 5.0)
    assert (mean_dbc["n_runs"], mean_dbc["env_steps"], mean_dbc["agent_steps"]) == ("2", "2000", "1000")
    run_b = next(row for row in table if row["row"] == "run" and row["env"] == env_b)
    assert (run_b["action_repeat"], run_b["agent_steps"], run_b["env_steps"], run_b["seed"]) == ("4", "500", "2000", "1")
    assert rows[-1]["env"] == env_b


def test_summarize_runs_without_runs_names_the_expected_folder(tmp_path):
    with pytest.raises(FileNotFoundError, match="No run of \\['dbcsac'\\].*dbcsac/sb3_dbc-cheetah-run-v0_1"):
        plotting.summarize_runs(tmp_path, ["dbcsac"], ["sb3_dbc/cheetah-run-v0"], tmp_path / "c.png")


def test_repeat_label_lists_each_algorithms_repeat_when_they_differ(tmp_path):
    runs = {"dbcsac": [Run("dbcsac", "e", tmp_path, 0, 2)], "sac": [Run("sac", "e", tmp_path, 0, 4)]}
    assert plotting._repeat_label(runs) == "action repeat dbcsac: 2, sac: 4"
    assert plotting._repeat_label({"dbcsac": runs["dbcsac"]}) == "action repeat 2"


def test_save_observation_rows(tmp_path):
    # Two 2-frame RGB stacks per row; the newest frame is the last 3 channels.
    obs = np.zeros((6, 16, 16), dtype=np.uint8)
    obs[3:] = 200
    path = plotting.save_observation_rows(
        [("train", [obs, obs]), ("eval", [obs])], tmp_path / "f.png", frame_labels=["a", "b"], title="t"
    )
    assert matplotlib.image.imread(path).ndim == 3
    with pytest.raises(ValueError, match="at least one observation"):
        plotting.save_observation_rows([("empty", [])], tmp_path / "g.png")


def test_single_run_is_drawn_without_error_band_and_its_sem_written_as_not_available(tmp_path):
    env_id = "sb3_dbc/cheetah-run-v0"
    write_run(tmp_path / "logs", "dbcsac", env_id, 1, [10, 20], [[1.0], [2.0]], env_kwargs={"action_repeat": 2})
    png, csv_path, rows = plotting.summarize_runs(tmp_path / "logs", ["dbcsac"], [env_id], tmp_path / "c.png")
    assert matplotlib.image.imread(png).ndim == 3
    with open(csv_path, newline="") as file:
        mean_row = next(row for row in csv.DictReader(file) if row["row"] == "mean")
    assert mean_row["sem"] == "n/a" and mean_row["n_runs"] == "1"
    assert math.isnan(rows[-1]["sem"])


def test_step_ticks_are_short_labels():
    from sb3_dbc.plotting import _steps_label

    assert [_steps_label(x) for x in (0, 950, 20_000, 100_000, 1_500_000)] == ["0", "950", "20k", "100k", "1.5M"]


def test_plot_names_the_asked_for_algorithms_and_envs_that_have_no_runs(tmp_path, capsys):
    from sb3_dbc.cli import main

    env_a, env_b, env_c = "sb3_dbc/cheetah-run-v0", "sb3_dbc/walker-walk-v0", "sb3_dbc/finger-spin-v0"
    logs = tmp_path / "logs"
    write_run(logs, "dbcsac", env_a, 1, [10, 20], [[1.0], [2.0]], env_kwargs={"action_repeat": 4})
    write_run(logs, "dbcsac", env_b, 1, [10, 20], [[1.0], [2.0]], env_kwargs={"action_repeat": 2})
    write_run(logs, "drq", env_b, 1, [10, 20], [[1.0], [5.0]], env_kwargs={"action_repeat": 2})
    write_run(logs, "drq", env_a, 2, None, None, env_kwargs={"action_repeat": 4})  # crashed before its first evaluation
    png = str(tmp_path / "c.png")

    def plot(*args: str) -> tuple[int, list[str]]:
        code = main(["plot", "-f", str(logs), "-o", png, *args])
        return code, capsys.readouterr().err.splitlines()

    code, lines = plot("--algos", "dbcsac", "sac", "--env", env_a)
    assert code == 0
    assert lines == [
        f"sb3-dbc plot: warning: no run of sac (--algos) for {env_a} under {logs} (it has no folder sac; its algorithm "
        "folders: dbcsac, drq): it is not in the figure"
    ]
    code, lines = plot("--algos", "dbcsac", "drq", "dbcsca", "--env", env_a, env_b, env_c)
    assert code == 0
    assert lines[0].startswith(f"sb3-dbc plot: warning: Skipped run {logs / 'drq' / 'sb3_dbc-cheetah-run-v0_2'}: ")
    assert lines[1:] == [
        f"sb3-dbc plot: warning: no run of dbcsac, drq, dbcsca for {env_c} (--env) under {logs} has a curve: it has no panel",
        f"sb3-dbc plot: warning: no run of drq (--algos) for {env_a} under {logs} with a curve (the skipped runs are "
        "named above): those panels have no line for it",
        f"sb3-dbc plot: warning: no run of dbcsca (--algos) for {env_a}, {env_b} under {logs} (it has no folder dbcsca; "
        "its algorithm folders: dbcsac, drq): it is not in the figure",
    ]
    # Every folder (no --algos) is no request for each algorithm: only the env without a panel is named.
    code, lines = plot("--env", env_a, env_c)
    assert code == 0 and lines[1:] == [
        f"sb3-dbc plot: warning: no run of dbcsac, drq for {env_c} (--env) under {logs} has a curve: it has no panel"
    ]
    # None of the asked-for algorithms has a run: an error.
    code, lines = plot("--algos", "sac", "ppo", "--env", env_a)
    assert code == 2 and lines == [
        f"sb3-dbc plot: error: No run of ['sac', 'ppo'] on ['{env_a}'] under {logs} (expected folders like "
        f"{logs / 'sac' / 'sb3_dbc-cheetah-run-v0_1'})"
    ]
