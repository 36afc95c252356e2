"""benchmarks/planet100k.py and the resumable runs it is built on (sb3_dbc.experiments.pixel_run, checkpoint_freq)."""

import argparse
import json
import multiprocessing
import time
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import yaml
from benchmark_modules import load_benchmark

from sb3_dbc.experiments import methods
from sb3_dbc.experiments.curves import CurveEvaluation
from sb3_dbc.experiments.methods import merge_kwargs
from sb3_dbc.experiments.pixel_run import RunSpec, train_run
from sb3_dbc.experiments.run_folders import load_result

planet = load_benchmark("planet100k")
CONFIGS = Path(__file__).resolve().parents[1] / "zoo_configs"


def tiny_spec(folder: Path, **overrides) -> RunSpec:
    settings = dict(
        method="drq",
        domain="cartpole",
        task="swingup",
        seed=3,
        steps=160,
        folder=str(folder),
        # 2-second episodes (25 agent steps): each of the 9 evaluations of a run renders 25 frames, not 125.
        env_kwargs={"image_size": 32, "action_repeat": 8, "render_quality": "fast", "task_kwargs": {"time_limit": 2}},
        model_kwargs={"batch_size": 8, "learning_starts": 10, "policy_kwargs": {"net_arch": [16, 16]}},
        eval_freq=20,
        eval_episodes=1,
        final_episodes=1,
        checkpoint_freq=20,
    )
    return RunSpec(**{**settings, **overrides})


def test_a_killed_run_continues_from_its_checkpoint_and_keeps_its_curve(tmp_path):
    reference = train_run(tiny_spec(tmp_path / "uninterrupted"))
    assert reference["resumed_from"] is None
    assert [point["timesteps"] for point in reference["curve"]] == list(range(20, 161, 20))
    assert not (tmp_path / "uninterrupted" / "checkpoints").exists()  # removed once the run is complete
    # Every point holds the means of what training logged since the previous one (training starts at step 10).
    for point in reference["curve"]:
        assert {"ent_coef", "entropy", "critic_loss", "actor_loss"} <= set(point["train"]), point["train"]
        assert "n_updates" not in point["train"] and 0 < point["train"]["ent_coef"] < 1

    spec = tiny_spec(tmp_path / "killed")
    process = multiprocessing.get_context("spawn").Process(target=train_run, args=(spec,))
    process.start()
    checkpoints = tmp_path / "killed" / "checkpoints"
    deadline = time.monotonic() + 120
    while not list(checkpoints.glob("step_*/manifest.json")) and time.monotonic() < deadline:
        time.sleep(0.02)
    process.kill()  # SIGKILL: no clean-up runs
    process.join()
    assert not (tmp_path / "killed" / "result.json").exists(), "the run finished before it could be killed"

    result = train_run(spec)
    step = result["resumed_from"]
    assert step is not None and step % 20 == 0 and 0 < step < 160
    assert [point["timesteps"] for point in result["curve"]] == list(range(20, 161, 20))
    # The evaluations before the checkpoint are the uninterrupted run's: same weights, same seeded fresh envs.
    before = [point["mean_return"] for point in result["curve"] if point["timesteps"] <= step]
    assert before == [point["mean_return"] for point in reference["curve"][: len(before)]]
    assert result["curve"][-1]["mean_return"] == result["final_return"]
    assert set(result["loop_seconds"]) == {"acting", "updates_and_checkpoints", "evaluations", "final_evaluation"}
    assert not checkpoints.exists()
    stored = json.loads((tmp_path / "killed" / "result.json").read_text())
    assert load_result(spec) == stored  # a rerun of the sweep skips it


def test_a_curve_point_holds_the_means_of_the_training_values_logged_since_the_previous_point(tmp_path):
    curve = CurveEvaluation(tiny_spec(tmp_path), make_env=None)
    curve.record_training({"train/ent_coef": 0.1, "train/critic_loss": 4.0, "train/n_updates": 5, "rollout/ep_len": 9})
    curve.record_training({"train/ent_coef": 0.3, "train/learning_rate": 1e-3})
    curve.add(20, [1.0])
    curve.add(40, [2.0])  # nothing logged in between: no training values
    first, second = json.loads((tmp_path / "curve.json").read_text())
    assert first["train"] == pytest.approx({"ent_coef": 0.2, "critic_loss": 4.0})
    assert "train" not in second and second["env_steps"] == 40 * 8


def test_checkpointed_specs_refuse_probes_and_bad_frequencies(tmp_path):
    with pytest.raises(ValueError, match="checkpoint_freq must be an integer >= 0, got -1"):
        tiny_spec(tmp_path, checkpoint_freq=-1)
    with pytest.raises(ValueError, match="checkpoint_freq and probes cannot be combined"):
        tiny_spec(tmp_path, probes={"held-out video": "probe.npy"})


def test_drq_method_has_the_values_of_zoo_configs_drq_yml():
    entry = yaml.safe_load((CONFIGS / "drq.yml").read_text())["sb3_dbc/cartpole-swingup-v0"]
    kwargs = methods.METHODS["drq"].kwargs()
    merged = merge_kwargs(methods.PLANET_MODEL_KWARGS, kwargs)
    keys = ("augmentation", "augmentation_kwargs", "encoder_tau", "ent_coef_lr", "batch_size", "learning_starts")
    for key in (*keys, "update_order", "ent_coef_loss_on"):
        assert merged[key] == entry[key], key
    assert list(merged["ent_coef_betas"]) == entry["ent_coef_betas"]
    expected_policy_kwargs = {
        "net_arch": [1024, 1024],
        "features_extractor_kwargs": {"features_dim": 50, "use_tanh": True},
        "conv_init": "orthogonal",
    }
    assert merged["policy_kwargs"] == expected_policy_kwargs
    assert eval(entry["policy_kwargs"]) == expected_policy_kwargs  # noqa: S307 (the zoo's own format)
    assert entry["buffer_size"] == merged["buffer_size"] == 100_000


def _args(**overrides) -> argparse.Namespace:
    settings = dict(
        tasks=["cartpole-swingup"],
        settings=["none"],
        methods=["drq", "dbcsac"],
        seeds=[0, 1],
        image_sizes=[84],
        env_steps=100_000,
        eval_every=10_000,
        eval_episodes=10,
        precision="bf16",
        output="out",
        quick=False,
    )
    return argparse.Namespace(**{**settings, **overrides})


def test_specs_follow_the_benchmark_protocol():
    specs = planet.make_specs(_args())
    assert len(specs) == 4
    spec = specs[0]
    assert (spec.method, spec.steps, spec.eval_freq, spec.checkpoint_freq) == ("drq", 12_500, 1250, 1250)
    assert spec.env_kwargs == {"image_size": 84, "action_repeat": 8, "frame_stack": 3, "distractor": "none"}
    assert spec.eval_episodes == spec.final_episodes == 10
    assert set(spec.zero_shot) == {"natural video", "ideal gas"}
    assert spec.model_kwargs["precision"] == "bf16" and spec.model_kwargs["batch_size"] == 128
    assert Path(spec.folder).name == "cartpole-swingup_none_drq_s0_84px_100000"
    video = planet.make_specs(_args(settings=["video"], methods=["sac"], seeds=[0]))[0]
    assert video.env_kwargs["distractor"] == "video" and video.zero_shot == {}


def test_several_image_sizes_make_one_grid():
    specs = planet.make_specs(_args(image_sizes=[84, 64], settings=["none", "video"], methods=["drq"], seeds=[0]))
    names = [Path(spec.folder).name for spec in specs]
    assert names == [
        "cartpole-swingup_none_drq_s0_84px_100000",
        "cartpole-swingup_video_drq_s0_84px_100000",
        "cartpole-swingup_none_drq_s0_64px_100000",
        "cartpole-swingup_video_drq_s0_64px_100000",
    ]
    assert [spec.env_kwargs["image_size"] for spec in specs] == [84, 84, 64, 64]


def test_a_method_s_own_settings_win_over_the_benchmark_scale_and_precision_names_the_folder():
    paper = planet.make_specs(_args(methods=["drq_paper"], seeds=[0], precision="float32"))[0]
    kwargs = merge_kwargs(methods.CPU_MODEL_KWARGS, methods.METHOD_KWARGS["drq_paper"], paper.model_kwargs)
    assert kwargs["batch_size"] == 512 and kwargs["precision"] == "float32"
    assert kwargs["policy_kwargs"] == {
        "net_arch": [1024, 1024],
        "features_extractor_kwargs": {"features_dim": 50, "use_tanh": True},
        "conv_init": "orthogonal",
        "squash_log_det": "exact",
    }
    assert kwargs["augmentation_kwargs"] == {"pad": 4, "target_copies": 2, "q_copies": 2}
    # A float32 run never continues a bf16 run's checkpoints: its folder says float32 (bf16 folders keep their names).
    assert Path(paper.folder).name == "cartpole-swingup_none_drq_paper_s0_84px_100000_float32"
    drq = planet.make_specs(_args(methods=["drq"], seeds=[0], precision="float32"))[0]
    assert Path(drq.folder).name == "cartpole-swingup_none_drq_s0_84px_100000_float32"
    assert drq.model_kwargs["batch_size"] == 128


def _fake_result(spec: RunSpec, final: float, zero_shot: float) -> dict:
    curve = [{"timesteps": 1250, "env_steps": 10_000, "mean_return": final / 2, "returns": [final / 2], "seconds": 60}]
    return {
        "spec": asdict(spec),
        "final_return": final,
        "env_steps": 100_000,
        "seconds": 3600.0,
        "curve": curve,
        "zero_shot": {name: {"final_return": zero_shot} for name in spec.zero_shot},
    }


def test_summary_puts_ours_next_to_the_published_rows_and_judges_the_drq_aim():
    specs = planet.make_specs(_args())
    finals = {("drq", 0): 700.0, ("drq", 1): 660.0, ("dbcsac", 0): 300.0, ("dbcsac", 1): 320.0}
    results = [_fake_result(spec, finals[spec.method, spec.seed], 100.0) for spec in specs]
    rows = planet.summary_rows(results)
    assert rows[0] == {
        "task": "cartpole-swingup",
        "method": "drq",
        "setting": "none",
        "seed": 0,
        "image_size": 84,
        "precision": "bf16",
        "env_steps": 100_000,
        "final_return": 700.0,
        "wall_s": 3600.0,
        "agent_steps_per_s": 12_500 / 3600,
        "zero_shot_natural_video": 100.0,
        "zero_shot_ideal_gas": 100.0,
    }
    text = planet.summarize(results, _args())
    assert "| ours: DrQ (K = M = 2) | no distractor | 84 | 2 | 680.0 ± 20.0 | 60 | 3.47 |" in text
    assert "| published: DrQ | no distractor | 84 | 10 | 759 ± 92 (std) | | |" in text
    assert "680.0 ± 20.0, which meets the aim of 667" in text
    assert "| DBCSAC | 84 | 2 | 310.0 ± 10.0 | 100.0 ± 0.0 | 100.0 ± 0.0 | 0.32 | 0.32 |" in text
    short = [replace(spec) for spec in specs if spec.method == "drq"]
    text = planet.summarize([_fake_result(spec, 600.0, 0.0) for spec in short], _args())
    assert "which falls short of the aim of 667" in text
    # Runs in another precision are rows of their own, named by it.
    float32 = planet.make_specs(_args(methods=["drq"], seeds=[0], precision="float32"))
    text = planet.summarize(results + [_fake_result(spec, 750.0, 0.0) for spec in float32], _args())
    assert "| ours: DrQ (K = M = 2) | no distractor | 84 | 2 | 680.0 ± 20.0 | 60 | 3.47 |" in text
    assert "| ours: DrQ (K = M = 2), float32 | no distractor | 84 | 1 | 750.0 ± n/a | 60 | 3.47 |" in text
    assert "Our DrQ (K = M = 2), float32 (1 seed): 750.0 ± n/a, which meets the aim of 667" in text


def test_a_run_s_curve_line_names_its_image_size_and_a_precision_other_than_bf16():
    """Runs of one method and seed at two image sizes, or in two precisions, get lines that tell them apart."""
    specs = planet.make_specs(_args(methods=["drq"], seeds=[0], image_sizes=[84, 64]))
    specs += planet.make_specs(_args(methods=["drq"], seeds=[0], precision="float32"))
    lines = [planet.report(_fake_result(spec, 500.0, 0.0)) for spec in specs]
    assert [line.split(": return")[0] for line in lines] == [
        "cartpole-swingup none drq seed 0 (84 px)",
        "cartpole-swingup none drq seed 0 (64 px)",
        "cartpole-swingup none drq seed 0 (84 px, float32)",
    ]
    assert lines[0].endswith(": return 500.0 in 60.0 min [10k:250]"), lines[0]


def test_the_published_seed_range_brackets_the_published_mean_curve():
    for task, curve in planet.DRQ_PUBLISHED_CURVE.items():
        ranges = planet.DRQ_PUBLISHED_RANGE[task]
        assert list(ranges) == list(curve)
        assert all(ranges[steps][0] <= mean <= ranges[steps][1] for steps, mean in curve.items())


def test_summary_gives_the_return_kept_under_natural_video_per_method_and_image_size():
    args = _args(settings=["none", "video"], methods=["sac", "drq"], image_sizes=[64])
    finals = {("none", 0): 400.0, ("none", 1): 600.0, ("video", 0): 200.0, ("video", 1): 300.0}
    results = [
        _fake_result(spec, finals[planet.setting_of({"spec": asdict(spec)}), spec.seed], 0.0)
        for spec in planet.make_specs(args)
        # DrQ without its natural-video runs: no row of its own in the table.
        if not (spec.method == "drq" and spec.env_kwargs["distractor"] == "video")
    ]
    text = planet.summarize(results, args)
    # sac: 500 ± 100 clean, 250 ± 50 video; kept 0.5, SE sqrt(50^2/500^2 + 250^2 * 100^2/500^4) = sqrt(0.02) = 0.14.
    label = planet.method_label("sac", "bf16")
    assert f"| {label} | 64 | 2 / 2 | 500.0 ± 100.0 | 250.0 ± 50.0 | 0.50 ± 0.14 |" in text
    kept_rows = [line for line in text.splitlines() if line.startswith("| ") and " 2 / " in line]
    assert len(kept_rows) == 1
    # Without natural-video runs there is no table.
    clean_only = [result for result in results if planet.setting_of(result) == "none"]
    assert "Return kept when trained with" not in planet.summarize(clean_only, args)
