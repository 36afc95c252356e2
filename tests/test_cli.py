"""The ``sb3-dbc`` command line: bad input, a tiny train / enjoy / plot, two Optuna workers on one journal file.

Runs use the real DBCSAC on a registered distractor id with tiny settings (32x32 frames, action repeat 8, 2-second
episodes = 25 agent steps, a few hundred agent steps). Log folders live under pytest's tmp_path.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import optuna
import pytest
from cli_fixtures import ENV_ID, REPO, TINY_ENTRY, error_of, tiny_config_fixture, write_config  # noqa: F401  (the tiny_config fixture)

from sb3_dbc import zoo, zoo_logs
from sb3_dbc.cli import main
from sb3_dbc.cli.commands import CLIError, resolve_config
from sb3_dbc.envs.registration import DISTRACTOR_ID_KWARGS


def run_cli(args, cwd, timeout=300):
    """``python -m sb3_dbc <args>`` in a fresh process (as the console script would run)."""
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    return subprocess.run(
        [sys.executable, "-m", "sb3_dbc", *args], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )


# ----------------------------------------------------------------------------------------------------------------
# Bad input: one message, exit code 2
# ----------------------------------------------------------------------------------------------------------------


def test_unknown_command_and_help(capsys):
    assert "unknown command 'fit'; commands: train, enjoy, plot, envs, demo" in error_of(capsys, ["fit"])
    assert main(["--help"]) == 0
    assert "sb3-dbc" in capsys.readouterr().out


def test_unknown_algo_lists_known_ones(capsys, tiny_config):
    err = error_of(capsys, ["train", "--algo", "dbc", "--env", ENV_ID, "-conf", tiny_config])
    assert "sb3-dbc train: error: unknown algorithm 'dbc'; known algorithms: a2c," in err
    assert "dbcsac" in err and "sac" in err


def test_unknown_env_id_names_it_and_suggests_ids(capsys, tiny_config):
    err = error_of(capsys, ["train", "--env", "sb3_dbc/cheetah-runn-v0", "-conf", tiny_config])
    assert "environment id 'sb3_dbc/cheetah-runn-v0' is not registered" in err
    assert "did you mean sb3_dbc/cheetah-run-v0" in err and "sb3-dbc envs" in err
    # The variants named are the registered ones: each distractor kind and each difficulty preset.
    assert all(f"'-{infix}-v0'" in err for infix in DISTRACTOR_ID_KWARGS)
    assert "cannot import 'no_such_module'" in error_of(capsys, ["train", "--env", ENV_ID, "--gym-packages", "no_such_module"])


def test_default_config_files():
    import rl_zoo3

    assert resolve_config("dbcsac", None) == (str(REPO / "zoo_configs" / "dbcsac.yml"), True)  # added as -conf
    assert resolve_config("sac", None) == (str(Path(rl_zoo3.__file__).parent / "hyperparams" / "sac.yml"), False)
    with pytest.raises(CLIError, match="neither a .yml/.yaml/.py file nor an importable Python module"):
        resolve_config("sac", "no_such_package.hyperparams")


def test_missing_env_and_missing_config_file(capsys, tmp_path):
    assert "--env is required" in error_of(capsys, ["train", "-conf", "x.yml"])
    missing = tmp_path / "nope.yml"
    assert f"config file {missing} does not exist" in error_of(capsys, ["train", "--env", ENV_ID, "-conf", str(missing)])


def test_config_without_entry_for_the_env_lists_its_entries(capsys, tmp_path):
    conf = write_config(tmp_path / "c.yml", {"sb3_dbc/walker-walk-v0": TINY_ENTRY, "sb3_dbc/finger-spin-v0": TINY_ENTRY})
    err = error_of(capsys, ["train", "--env", ENV_ID, "-conf", conf])
    assert f"config file {conf} has no entry for env '{ENV_ID}'" in err
    assert "its entries: sb3_dbc/finger-spin-v0, sb3_dbc/walker-walk-v0" in err


def test_config_entry_with_bad_env_kwargs_or_yaml(capsys, tmp_path):
    conf = write_config(tmp_path / "c.yml", {ENV_ID: {**TINY_ENTRY, "env_kwargs": "image_size=32"}})
    assert "env_kwargs of entry" in error_of(capsys, ["train", "--env", ENV_ID, "-conf", conf])
    broken = tmp_path / "broken.yml"
    broken.write_text("a: [1, 2\n")
    assert "is not valid YAML" in error_of(capsys, ["train", "--env", ENV_ID, "-conf", str(broken)])


def test_bad_storage(capsys, tiny_config):
    err = error_of(capsys, ["train", "--env", ENV_ID, "-conf", tiny_config, "-optimize", "--storage", "study.db"])
    assert "--storage 'study.db' is neither a database URL" in err and ".log or .journal" in err


@pytest.mark.parametrize(
    ("flags", "expected"),
    [
        (["-params", "bisim_coeff:0.5"], "unknown arguments 'bisim_coeff' (did you mean 'bisim_coef'?); accepted: "),
        (
            ["-params", "bisim_coef:-1"],
            "hyperparameters (config entry and -params): bisim_coef must be a number >= 0, got -1",
        ),
        (["--env-kwargs", "image_size:8"], "image_size must be an integer in [16, 512], got 8"),
        (
            ["--env-kwargs", "imag_size:32"],
            "env keyword argument 'imag_size' (did you mean 'image_size'?); accepted: ",
        ),
        # Values of the wrong type: the env's own check, which Gymnasium re-raises as its own TypeError.
        (
            ["--env-kwargs", "image_size:'32'"],
            "image_size must be an int or a (height, width) pair of ints in [16, 512], got '32' (str)",
        ),
        (["--env-kwargs", "image_size:(32,)"], "image_size must be an int or a (height, width) pair of ints"),
        (["--env-kwargs", "seed:'x'"], "seed must be an integer in [0, 4294967295], got 'x' (str)"),
        # Items rl_zoo3 cannot evaluate: the accepted form, with the user's own key and value.
        (
            ["--env-kwargs", "render_quality:fast"],
            "--env-kwargs 'render_quality:fast': fast is not a Python value (name 'fast' is not defined); a string "
            "needs quotes inside the shell's quotes: render_quality:\"'fast'\"",
        ),
        (["-params", "bisim_coef=0.5"], "-params 'bisim_coef=0.5' is not name:value (did you mean bisim_coef:0.5?)"),
        (
            ["--eval-env-kwargs", "image_size:(32"],
            "--eval-env-kwargs 'image_size:(32': the value '(32' is not a Python expression (SyntaxError: ",
        ),
        (["-n", "-5"], "-n / --n-timesteps must be an integer >= 1 (agent steps; leave it out for the config's"),
        (["-n", "0"], "-n / --n-timesteps must be an integer >= 1"),
    ],
)
def test_bad_params_and_env_kwargs_stop_before_training(capsys, tiny_config, tmp_path, flags, expected):
    args = ["train", "--env", ENV_ID, "-conf", tiny_config, "-f", str(tmp_path / "logs"), "--num-threads", "1", *flags]
    err = error_of(capsys, args)
    assert err.startswith("sb3-dbc train: error: ") and expected in err
    assert err.count("\n") == 1 and "Traceback" not in err and "was raised from the environment creator" not in err
    assert not (tmp_path / "logs").exists()  # a refused run writes nothing: no empty run folder


def test_a_refused_run_removes_only_its_own_run_folder(capsys, tiny_config, tmp_path):
    earlier = tmp_path / "logs" / "dbcsac" / "sb3_dbc-cartpole-swingup-ideal_gas-v0_1"
    earlier.mkdir(parents=True)
    (earlier / "0.monitor.csv").write_text("a user's run\n")
    args = ["train", "--env", ENV_ID, "-conf", tiny_config, "-f", str(tmp_path / "logs"), "--num-threads", "1"]
    assert "image_size must be" in error_of(capsys, [*args, "--env-kwargs", "image_size:8"])
    assert [path.name for path in (tmp_path / "logs" / "dbcsac").iterdir()] == [earlier.name]
    assert (earlier / "0.monitor.csv").read_text() == "a user's run\n"


def test_bad_params_through_the_console_entry_point(tiny_config, tmp_path):
    result = run_cli(
        ["train", "--env", ENV_ID, "-conf", tiny_config, "-f", str(tmp_path), "-params", "bisim_coeff:0.5"], tmp_path
    )
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines() == [result.stderr.strip()]  # one line
    assert "(did you mean 'bisim_coef'?)" in result.stderr


def test_only_the_package_checks_count_as_input_errors():
    from sb3_dbc.common.checks import check_int

    def raised(function, *args):
        try:
            function(*args)
        except (TypeError, ValueError) as error:
            return error
        raise AssertionError("no error")

    assert zoo.is_input_check(raised(check_int, "image_size", 8, 16))
    assert not zoo.is_input_check(raised(np.zeros, -1))  # numpy's own error: not an input check, keeps its traceback
    assert not zoo.is_input_check(raised(zoo.convert_dbcsac_params, {"batch_size_pow": "x"}))  # an operation, no raise


def test_enjoy_and_plot_without_runs(capsys, tmp_path):
    err = error_of(capsys, ["enjoy", "--env", ENV_ID, "-f", str(tmp_path), "--no-render"])
    assert f"no trained dbcsac model for {ENV_ID} under '{tmp_path}'" in err
    assert "log folder" in error_of(capsys, ["plot", "-f", str(tmp_path / "nothing"), "--env", ENV_ID])
    (tmp_path / "dbcsac").mkdir()
    assert "No run of ['dbcsac']" in error_of(capsys, ["plot", "-f", str(tmp_path), "--env", ENV_ID])


def test_plot_skips_a_crashed_run_and_shows_one_runs_sem_as_na(capsys, tmp_path):
    from zoo_log_fakes import write_run

    write_run(tmp_path, "dbcsac", ENV_ID, 1, [10, 20], [[1.0], [3.0]], env_kwargs={"action_repeat": 8}, seed=0)
    crashed = write_run(tmp_path, "dbcsac", ENV_ID, 2, None, None, env_kwargs={"action_repeat": 8}, seed=1)
    assert main(["plot", "-f", str(tmp_path), "--env", ENV_ID, "-o", str(tmp_path / "c.png")]) == 0
    captured = capsys.readouterr()
    assert captured.err.startswith(f"sb3-dbc plot: warning: Skipped run {crashed}: ")
    assert "crashed or was stopped before its first evaluation" in captured.err and captured.err.count("\n") == 1
    assert f"{ENV_ID} dbcsac: final return 3.0 +- n/a (sem, 1 runs) at 160 env steps" in captured.out
    (tmp_path / "dbcsac" / "sb3_dbc-cartpole-swingup-ideal_gas-v0_1" / "evaluations.npz").unlink()
    err = error_of(capsys, ["plot", "-f", str(tmp_path), "--env", ENV_ID, "-o", str(tmp_path / "c.png")])
    assert err.splitlines()[-1].startswith("sb3-dbc plot: error: No run of ['dbcsac']") and "has a curve" in err


def test_envs_lists_distractor_ids(capsys):
    assert main(["envs"]) == 0
    listed = capsys.readouterr().out.split()
    assert {"sb3_dbc/cheetah-run-v0", "sb3_dbc/cheetah-run-ideal_gas-v0", "sb3_dbc/cheetah-run-video-v0"} <= set(listed)


# ----------------------------------------------------------------------------------------------------------------
# train -> enjoy -> plot
# ----------------------------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_config):
    work = tmp_path_factory.mktemp("train")
    args = ["train", "--env", ENV_ID, "-conf", tiny_config, "-f", str(work / "logs"), "--eval-freq", "50"]
    args += ["--eval-episodes", "1", "--seed", "3", "--num-threads", "1", "--env-kwargs", "frame_stack:3"]
    result = run_cli(args, cwd=work)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    return work / "logs", result


def test_train_writes_rl_zoo3_layout_with_effective_env_kwargs(trained):
    logs, result = trained
    run = logs / "dbcsac" / "sb3_dbc-cartpole-swingup-ideal_gas-v0_1"
    name = "sb3_dbc-cartpole-swingup-ideal_gas-v0"
    assert (run / f"{name}.zip").is_file() and (run / "0.monitor.csv").is_file()
    with np.load(run / "evaluations.npz") as data:
        assert list(data["timesteps"]) == [50, 100]
        assert data["ep_lengths"].tolist() == [[25], [25]]  # 2-second episodes at action repeat 8
    config = zoo_logs.read_run_file(run / name / "config.yml")
    merged = {**TINY_ENTRY["env_kwargs"], "frame_stack": 3}  # --env-kwargs merged over the YAML, key by key
    assert config["env_kwargs"] == merged
    assert config["eval_env_kwargs"] == {**merged, "distractor": "video"}
    assert zoo_logs.read_run_file(run / name / "args.yml")["env_kwargs"] == merged
    assert "eval_env_kwargs=" in result.stdout and "'distractor': 'video'" in result.stdout


def test_enjoy_runs_the_trained_model(trained, tmp_path):
    logs, _ = trained
    result = run_cli(
        ["enjoy", "--env", ENV_ID, "-f", str(logs), "--no-render", "-n", "60", "--num-threads", "1"], cwd=tmp_path
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert result.stdout.count("Episode Length 25") == 2


def test_plot_turns_the_run_into_png_and_csv(trained, tmp_path, capsys):
    logs, _ = trained
    png, csv_path = tmp_path / "curves.png", tmp_path / "final.csv"
    args = ["plot", "-f", str(logs), "--algos", "dbcsac", "--env", ENV_ID, "-o", str(png), "--csv", str(csv_path)]
    assert main(args) == 0
    assert "at 800 env steps (action repeat 8)" in capsys.readouterr().out
    assert png.stat().st_size > 10_000
    header, *rows = csv_path.read_text().splitlines()
    assert header.startswith("row,algo,env,run,seed,action_repeat,agent_steps,env_steps,final_return")
    assert [row.split(",")[0] for row in rows] == ["run", "mean"]
    assert rows[0].split(",")[4:8] == ["3", "8", "100", "800"]


# ----------------------------------------------------------------------------------------------------------------
# Hyperparameter search: two workers, one journal file, one study
# ----------------------------------------------------------------------------------------------------------------


def test_two_workers_share_one_study_through_a_journal_file(tmp_path, tiny_config):
    journal = tmp_path / "optuna" / "study.log"
    common = ["train", "--env", ENV_ID, "-conf", tiny_config, "-optimize", "--n-trials", "1", "--n-jobs", "1"]
    common += ["--storage", str(journal), "--study-name", "tiny", "-n", "50", "--eval-episodes", "1"]
    common += ["--num-threads", "1", "--no-optim-plots", "-f", str(tmp_path / "logs"), "--n-startup-trials", "1"]
    common += ["--pruner", "none"]  # a median pruner could stop the second trial: both must complete
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    workers = [
        subprocess.Popen(
            [sys.executable, "-m", "sb3_dbc", *common, "--seed", str(seed)],
            cwd=tmp_path,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for seed in (1, 2)
    ]
    outputs = [worker.communicate(timeout=300)[0] for worker in workers]
    for worker, output in zip(workers, outputs, strict=True):
        assert worker.returncode == 0, output[-3000:]
    study = optuna.load_study(study_name="tiny", storage=zoo.resolve_storage(str(journal)))
    complete = [trial for trial in study.trials if trial.state == optuna.trial.TrialState.COMPLETE]
    assert len(complete) == 2
    assert len({trial.user_attrs[zoo.WORKER_ATTR] for trial in complete}) == 2  # one trial from each worker
    assert sorted(trial.number for trial in complete) == [0, 1]
    assert {"bisim_coef", "encoder_tau", "transition_model"} <= set(complete[0].params)
    assert len(list((tmp_path / "logs" / "dbcsac").glob("report_*.csv"))) == 2
