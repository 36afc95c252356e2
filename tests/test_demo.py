"""``sb3-dbc demo`` (sb3_dbc.cli.demo) with a tiny config; ``make demo`` runs ``zoo_configs/demo.yml``."""

import pytest
from cli_fixtures import ENV_ID, TINY_ENTRY, error_of, tiny_config_fixture, write_config  # noqa: F401  (the tiny_config fixture)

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
