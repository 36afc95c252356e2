"""benchmarks/bisim_vs_drq.py: the selection never looks at held-out clips or final seeds, the rule that chooses,
the grid's runs (same seeds and backgrounds for both methods) and the summary rows the issue asks for."""

import argparse

import pytest
from benchmark_modules import load_benchmark

from sb3_dbc.envs.video import HELD_OUT_CLIPS, TRAIN_CLIPS
from sb3_dbc.experiments.methods import METHOD_CLASSES, METHOD_KWARGS

study = load_benchmark("bisim_vs_drq")


def args_for(stage: str, **overrides) -> argparse.Namespace:
    selection = stage == "selection"
    settings = dict(
        stage=stage,
        chosen=None,
        settings=list(study.SETTINGS),
        seeds=list(study.SELECTION_SEEDS if selection else study.GRID_SEEDS),
        image_sizes=[64 if selection else 84],
        env_steps=study.SELECTION_ENV_STEPS if selection else study.GRID_ENV_STEPS,
        eval_every=study.EVAL_EVERY_ENV_STEPS,
        eval_episodes=study.EVAL_EPISODES,
        precision="float32",
        quick=False,
        output="/tmp/bisim_vs_drq",
    )
    return argparse.Namespace(**{**settings, **overrides})


def test_variants_are_drq_plus_dbcs_objective_each_with_its_scale_fix():
    for variant in study.VARIANTS:
        assert METHOD_CLASSES[variant] == "DBCSAC"
        kwargs = METHOD_KWARGS[variant]
        assert {key: kwargs[key] for key in METHOD_KWARGS["drq"]} == METHOD_KWARGS["drq"], variant  # DrQ's recipe
    assert METHOD_KWARGS["drq_bisim_c05"]["bisim_discount"] == 0.5
    assert METHOD_KWARGS["drq_bisim_norm"]["bisim_reward_norm"] == "running"
    assert METHOD_KWARGS["drq_bisim_simsr"]["bisim_distance"] == "simsr"
    assert len(study.VARIANTS) <= 4


def test_selection_trains_on_the_training_clips_and_never_sees_held_out_clips_or_grid_seeds():
    specs = study.make_specs(args_for("selection"))
    assert len(specs) == len(study.VARIANTS) * len(study.SELECTION_SEEDS)
    assert not set(study.SELECTION_SEEDS) & set(study.GRID_SEEDS)
    for spec in specs:
        assert spec.env_kwargs["distractor_kwargs"]["clips"] == list(TRAIN_CLIPS)
        assert spec.env_kwargs["image_size"] == 64 and spec.steps * spec.env_kwargs["action_repeat"] == 50_000
        assert spec.eval_env_kwargs == {} and spec.zero_shot == {}  # scored on the training clips only
        assert spec.checkpoint_freq > 0
    # Seed by seed: the first runs cover every variant.
    assert [spec.method for spec in specs[: len(study.VARIANTS)]] == list(study.VARIANTS)


def test_grid_gives_both_methods_the_same_seeds_and_backgrounds_and_evaluates_held_out_clips():
    with pytest.raises(SystemExit, match="--chosen"):
        study.make_specs(args_for("grid"))
    specs = study.make_specs(args_for("grid", chosen="drq_bisim_norm"))
    assert len(specs) == 2 * 2 * 5
    by_method = {}
    for spec in specs:
        by_method.setdefault(spec.method, []).append((spec.seed, repr(spec.env_kwargs), repr(spec.zero_shot)))
    assert set(by_method) == {"drq", "drq_bisim_norm"} and by_method["drq"] == by_method["drq_bisim_norm"]
    video = [spec for spec in specs if spec.env_kwargs["distractor"] == "video"]
    assert all(spec.zero_shot["held_out"]["distractor_kwargs"]["clips"] == list(HELD_OUT_CLIPS) for spec in video)
    clean = [spec for spec in specs if spec.env_kwargs["distractor"] == "none"]
    assert all(set(spec.zero_shot) == {"zero_shot_video", "zero_shot_ideal_gas"} for spec in clean)
    assert len({spec.folder for spec in specs}) == len(specs)


def _result(method, seed, final_return, zero_shot=None, setting="video"):
    distractor = {"distractor": "video"} if setting == "video" else {"distractor": "none"}
    spec = {
        "method": method,
        "domain": "cartpole",
        "task": "swingup",
        "seed": seed,
        "steps": 6250,
        "env_kwargs": {"image_size": 64, "action_repeat": 8, **distractor},
    }
    result = {"spec": spec, "final_return": final_return, "env_steps": 50_000, "curve": [], "seconds": 60.0}
    if zero_shot:
        result["zero_shot"] = {name: {"final_return": value} for name, value in zero_shot.items()}
    return result


def test_summary_rows_have_the_issues_keys_with_one_row_per_evaluation():
    rows = study.summary_rows([_result("drq", 0, 300.0, {"held_out": 120.0})])
    assert [set(row) for row in rows] == [
        {"task", "method", "setting", "eval", "seed", "env_steps", "image_size", "final_return"}
    ] * 2
    assert [(row["setting"], row["eval"], row["final_return"]) for row in rows] == [
        ("video", "train_backgrounds", 300.0),
        ("video", "held_out", 120.0),
    ]


def test_choose_variant_waits_for_every_run_then_takes_the_best_training_clip_mean():
    seeds = study.SELECTION_SEEDS
    results = [_result("drq_bisim_c05", seeds[0], 200.0), _result("drq_bisim_norm", seeds[0], 300.0)]
    waiting = study.choose_variant(study.summary_rows(results))
    assert waiting["chosen"] is None and len(waiting["missing"]) == 4
    results += [
        _result("drq_bisim_c05", seeds[1], 260.0),
        _result("drq_bisim_norm", seeds[1], 100.0),
        _result("drq_bisim_simsr", seeds[0], 230.0),
        _result("drq_bisim_simsr", seeds[1], 230.0),
    ]
    chosen = study.choose_variant(study.summary_rows(results))
    # Means 230, 200, 230: a tie between c05 and simsr goes to the earlier variant.
    assert chosen["means"] == {"drq_bisim_c05": 230.0, "drq_bisim_norm": 200.0, "drq_bisim_simsr": 230.0}
    assert chosen["chosen"] == "drq_bisim_c05" and chosen["missing"] == []
    # A row of a held-out evaluation is refused: the selection must not look at it.
    with pytest.raises(ValueError, match=r"training backgrounds only, got rows of \['held_out'\]"):
        study.choose_variant(study.summary_rows([_result("drq_bisim_c05", seeds[0], 1.0, {"held_out": 1.0})]))


def test_difference_lines_give_the_chosen_minus_drq_with_the_se_of_a_difference():
    rows = study.summary_rows(
        [
            _result("drq", 0, 100.0),
            _result("drq", 1, 200.0),
            _result("drq_bisim_c05", 0, 250.0),
            _result("drq_bisim_c05", 1, 350.0),
        ]
    )
    lines = study.difference_lines(rows, "drq_bisim_c05")
    # Means 150 and 300, each SE 50: difference 150 ± sqrt(50^2 + 50^2) = 70.7; ratio 2.00.
    assert lines[2] == "| video | train_backgrounds | 64 | 150.0 ± 70.7 | 2.00 |"
