"""benchmarks/driving.py: its configuration, one tiny run of each kind, resuming and publishing (small images, few steps)."""

from __future__ import annotations

import importlib.util
import json
import os
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402
import torch as th  # noqa: E402
from benchmark_modules import load_benchmark

from sb3_dbc.experiments.pool import run_sweep  # noqa: E402
from sb3_dbc.experiments.run_folders import load_result  # noqa: E402

HAS_HIGHWAY = importlib.util.find_spec("highway_env") is not None
needs_highway = pytest.mark.skipif(not HAS_HIGHWAY, reason='highway-env is not installed (pip install "sb3-dbc[driving]")')


def refuse_to_run(spec) -> dict:
    raise AssertionError(f"{spec.folder} has a result and must not run again")


def test_the_default_configuration_and_the_quick_one(tmp_path):
    driving = load_benchmark("driving")
    args = driving.parse_arguments(["--output", str(tmp_path)])
    assert (args.steps, args.image_size, args.batch_size, args.net_arch) == (15000, [48, 96], 64, [256, 256])
    assert args.precision == "bf16"
    assert (args.workers, args.eval_episodes, args.methods) == (2, 100, ["dbcsac", "dbcsac_c05", "sac", "zero", "random"])
    specs = {spec.method: spec for spec in driving.make_specs(args) if spec.seed == 0}
    assert specs["dbcsac_c05"].model_kwargs == {
        "batch_size": 64,
        "learning_starts": 1000,
        "policy_kwargs": {"net_arch": [256, 256], "features_extractor_kwargs": {"features_dim": 50}},
        "precision": "bf16",
    }
    # The references are evaluation-only: their settings do not depend on the learners'.
    assert (specs["zero"].steps, specs["zero"].model_kwargs, specs["zero"].curve_freq) == (0, {}, 0)
    assert specs["sac"].folder == str(tmp_path / "sac_seed0")
    quick = driving.parse_arguments(["--quick", "--output", str(tmp_path)])
    assert (quick.seeds, quick.steps, quick.output) == ([0], 300, str(tmp_path / "quick"))
    with pytest.raises(ValueError, match="Unknown method"):
        driving.DrivingRunSpec("dbc", 0, 10, str(tmp_path))


@needs_highway
def test_runs_resume_refuse_other_settings_and_publish(tmp_path, capsys):
    driving = load_benchmark("driving")
    small = {"image_size": (40, 80), "eval_episodes": 2, "eval_envs": 2}
    zero = driving.DrivingRunSpec("zero", 0, 0, str(tmp_path / "out" / "zero_seed0"), curve_episodes=0, **small)
    learner = driving.DrivingRunSpec(
        "dbcsac",
        0,
        60,
        str(tmp_path / "out" / "dbcsac_seed0"),
        model_kwargs={"batch_size": 8, "learning_starts": 50, "precision": "float32"},
        curve_freq=30,
        curve_episodes=1,
        **small,
    )
    threads = th.get_num_threads()
    try:
        results = [driving.train_driving_run(spec) for spec in (zero, learner)]
    finally:
        th.set_num_threads(threads)  # the run limits torch to one thread, as a sweep worker
    assert [entry["steps"] for entry in results[1]["curve"]] == [0, 30, 60]
    assert results[1]["training_episodes"] and results[1]["seconds_per_1000_steps"] > 0
    assert all(len(result["episodes"]["distance"]) == 2 for result in results)
    assert results[0]["metrics"]["steer"] == 0.0 and results[0]["metrics"]["brake"] == 0.0  # the zero action
    # A rerun finds both and trains nothing; a stored run with other settings is refused.
    assert run_sweep([zero, learner], workers=1, report=driving.report, run=refuse_to_run) == json.loads(json.dumps(results))
    assert "[stored]" in capsys.readouterr().out
    with pytest.raises(ValueError, match="written by a run with other settings"):
        load_result(replace(learner, steps=90))
    # Published runs (named after their folders) are put back into a fresh output folder.
    published = tmp_path / "published"
    published.mkdir()
    for result in results:
        (published / f"{Path(result['spec']['folder']).name}.json").write_text(json.dumps(result))
    fresh = [replace(spec, folder=str(tmp_path / "fresh" / Path(spec.folder).name)) for spec in (zero, learner)]
    assert driving.restore_published(fresh, published, driving.run_name) == 2
    assert load_result(fresh[1])["metrics"] == results[1]["metrics"]
    args = driving.parse_arguments(["--methods", "dbcsac", "zero", "--output", str(tmp_path)])
    text, summary = driving.summarize(results, args, "header")
    assert "success 100m %" in text and "zero action" in text and summary["methods"]["dbcsac"]["runs"] == 1
    assert driving.plot(results, args.methods, tmp_path / "curves.png").is_file()
    # --summary-only trains nothing, so its header names no wall time of its own.
    driving.main(
        ["--summary-only", "--methods", "zero", "--seeds", "0", "--image-size", "40", "80", "--eval-episodes", "2"]
        + ["--eval-envs", "2", "--output", str(tmp_path / "out")]
    )
    printed = capsys.readouterr().out
    assert "1 of 1 runs stored" in printed and "summarised from the stored runs" in printed
    assert "wall time" not in printed
