"""``sb3-dbc demo`` (sb3_dbc.cli.demo) with a tiny config; ``make demo`` runs ``zoo_configs/demo.yml``."""

import pytest
import yaml
from cli_fixtures import (  # noqa: F401  (the tiny_config fixture)
    ENV_ID,
    REPO,
    TINY_ENTRY,
    error_of,
    tiny_config_fixture,
    write_config,
)

from sb3_dbc.cli import demo, main


def test_demo_writes_model_curve_and_frames(tmp_path, tiny_config, capsys):
    out = tmp_path / "demo"
    args = ["demo", "--output", str(out), "-conf", tiny_config, "-n", "50", "--eval-freq", "25", "--n-frames", "3"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    assert "budget: 50 agent steps = 400 environment steps (action repeat 8)" in printed
    for name in ("learning_curve.png", "final_returns.csv", "observation_frames.png", "summary.txt"):
        assert (out / name).stat().st_size > 0, name
    assert list((out / "logs" / "dbcsac").glob("*/sb3_dbc-cartpole-swingup-ideal_gas-v0.zip"))
    assert "distractor': 'video'" in (out / "summary.txt").read_text()  # evaluation setting of the tiny config
    # A rerun replaces its own log folder (one run in the plot), but never a folder it did not make.
    assert main(args) == 0
    assert len(list((out / "logs" / "dbcsac").glob("sb3_dbc-*_[0-9]"))) == 1
    (tmp_path / "other" / "logs").mkdir(parents=True)
    err = error_of(capsys, ["demo", "--output", str(tmp_path / "other"), "-conf", tiny_config])
    assert "exists and was not made by `sb3-dbc demo`" in err


def test_demo_is_dispatched_by_the_cli_and_checks_its_arguments_before_training(capsys, tmp_path, tiny_config):
    with pytest.raises(SystemExit) as exit_info:
        main(["demo", "--help"])
    assert exit_info.value.code == 0 and "observation frames" in capsys.readouterr().out
    out = str(tmp_path / "out")
    missing = tmp_path / "missing.yml"
    assert f"config file {missing} does not exist" in error_of(capsys, ["demo", "-o", out, "-conf", str(missing)])
    assert "--n-frames must be >= 1, got 0" in error_of(capsys, ["demo", "-o", out, "-conf", tiny_config, "--n-frames", "0"])
    assert "--eval-freq and --eval-episodes must be >= 1" in error_of(
        capsys, ["demo", "-o", out, "-conf", tiny_config, "--eval-episodes", "0"]
    )
    two = write_config(tmp_path / "two.yml", {ENV_ID: TINY_ENTRY, "sb3_dbc/walker-walk-v0": TINY_ENTRY})
    assert "has several entries: choose one with --env" in error_of(capsys, ["demo", "-o", out, "-conf", two])
    assert not (tmp_path / "out").exists()  # nothing written before the arguments are checked
    assert demo.DEMO_MARKER == ".sb3_dbc_demo"


def test_demo_runs_with_its_default_arguments(tmp_path, monkeypatch, capsys):
    """``make demo`` runs ``sb3-dbc demo --output demo_output`` and nothing else: every other argument is a default.

    Only the sizes of ``zoo_configs/demo.yml`` are made tiny (its entry, algorithm and keys stay), so a default of the
    command that breaks (as ``-n -1`` once did) fails here.
    """
    real = yaml.safe_load((REPO / "zoo_configs" / "demo.yml").read_text())
    ((env_id, entry),) = real.items()
    env_kwargs = {**entry["env_kwargs"], "image_size": 32, "frame_stack": 2, "task_kwargs": {"time_limit": 2}}
    # n_timesteps reaches one evaluation at the default --eval-freq (500 agent steps); the rest is as small as it gets.
    tiny = {**entry, "n_timesteps": 500, "buffer_size": 500, "batch_size": 16, "learning_starts": 30}
    tiny.update(env_kwargs=env_kwargs, policy_kwargs="dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=8))")
    configs = tmp_path / "zoo_configs"
    configs.mkdir()
    write_config(configs / "demo.yml", {env_id: tiny})
    monkeypatch.setattr(demo, "CONFIG_DIR", configs)
    monkeypatch.chdir(tmp_path)
    assert main(["demo"]) == 0
    printed = capsys.readouterr().out
    assert "budget: 500 agent steps = 4000 environment steps (action repeat 8)" in printed
    out = tmp_path / "demo_output"  # the Makefile's --output is the default's value
    for name in ("learning_curve.png", "observation_frames.png", "final_returns.csv", "summary.txt"):
        assert (out / name).stat().st_size > 0, name
    assert list((out / "logs" / "dbcsac").glob(f"*/{env_id.replace('/', '-')}.zip"))
    assert "-n" not in printed.split("[demo] sb3-dbc train", 1)[1].splitlines()[0].split()
