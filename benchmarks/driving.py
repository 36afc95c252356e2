"""Driving with visual redundancy: DBCSAC vs SAC (same encoder) on the highway stand-in for the paper's CARLA task.

Environment: :func:`sb3_dbc.make_highway_env` (top-down view, 3 frames, 0.2 s agent steps of 2 simulator ticks,
30 s episodes of 150 agent steps, 20 other vehicles in random colours, the off-road background replaced by a
distractor: "video" by default, i.e. the offline photo pans, or your Kinetics files with ``--video-dir``). The reward
is the paper's: progress along the road (m) - 1e-4 x collision impulse (proxy, N s) - |steer| per simulator tick.

Methods (``--methods``), same agent-step budget and seeds:

* ``dbcsac``: :class:`sb3_dbc.DBCSAC` ``CnnPolicy``, the authors' objective settings;
* ``dbcsac_c05``: DBCSAC with ``bisim_discount=0.5``, the configuration the invariance study recommends
  (``benchmarks/invariance_study.py``, ``docs/results.md``);
* ``sac``: :class:`sb3_dbc.EncoderSAC`, the paper's "SAC" baseline: DBCSAC's agent (the same encoder, 50-d latent,
  MLPs, optimisers and update schedule) with no auxiliary loss;
* ``sb3_sac`` (not run by default): SB3's ``SAC("CnnPolicy")`` with :class:`sb3_dbc.PixelEncoder` and DBCSAC's SAC
  settings (learning rate 1e-3, tau 0.01, gamma 0.99, initial temperature 0.1); SB3 gives the actor its own
  encoder copy; float32 only (SB3 has no ``precision``);
* ``zero`` (reference, no training): always ``[throttle, steer] = [0, 0]``, i.e. keep the lane at the start speed;
* ``random`` (reference, no training): uniform random actions.

The methods of :data:`sb3_dbc.experiments.methods.METHODS` are built by its ``make_model`` with the settings below,
and the runs go through its ``run_sweep`` (spawned workers, one torch thread each).

CPU-sized configuration (the default): 48x96 images (60 m of road across the width, 1.6 px/m), batch 64,
actor/critic MLPs [256, 256], ``precision="bf16"`` (at parity with float32 from pixels, ``docs/precision.md``),
15000 agent steps per run (the first 1000 random; replay capacity = the budget, one frame per transition), 100 final
evaluation episodes, a learning-curve evaluation every 2500 agent steps (10 episodes), two runs at a time (one torch
thread each). Measured in the full sweep (``docs/results/driving/summary.md``, two runs at a time on our 2-core Xeon):
112-116 s per 1000 agent steps once updating for DBCSAC (either discount), 82 s for SAC; 27-28 min per DBCSAC run and
20.5 min per SAC run, evaluation included; 122.3 min of wall time for the default grid (3 seeds of the three
learners and the two references). The authors' scale:
``--image-size 64 128 --batch-size 128 --net-arch 1024 1024 --precision float32`` with ``--steps 5000`` (an
estimated 6-12 hours for 3 seeds x 2 methods here).

After training, each agent drives ``--eval-episodes`` episodes (deterministic policy; episode k starts from
``reset(seed=seed + 1000 + k)``, ``--eval-envs`` envs side by side for batched policy calls) and the paper's
metrics are computed per seed, then shown as mean +- standard error over the seeds:

* success (100 m): % of episodes that covered at least 100 m along the road;
* distance (m): distance along the road per episode;
* crashes: % of episodes ended by a crash (another vehicle or leaving the road, which counts as a barrier);
* crash intensity: summed impulse proxy per episode (N s; 0 for episodes without a crash);
* average steer / average brake: mean over all steps of ``|steer|`` and ``max(0, -throttle)``, in %.

Learning curves: before the first update and every ``--curve-freq`` agent steps (default 2500), the deterministic
policy drives ``--curve-episodes`` episodes (``reset(seed=seed + 3000 + k)``, the same episodes at every checkpoint);
the training episodes' distances are recorded too (free; stochastic policy, random actions before ``learning_starts``).
The figure shows both, mean +- standard error over seeds, the references as flat lines.

This is a CPU-sized budget (the paper trained for 100k steps); the table is not comparable to the paper's CARLA
numbers, only DBCSAC vs SAC vs the references in the same run.

Resumable: each finished run writes ``<output>/<method>_seed<N>/result.json`` (its settings, the per-episode metrics,
the curves and its run time); a rerun skips finished runs, and a stored run with other settings is an error that
says so. ``--publish`` copies the per-run summaries to ``docs/results/driving/runs/`` with ``summary.md`` (the
verbatim table, machine and wall time), ``summary.json`` and ``driving_curves.png``; a fresh clone puts the
committed runs back into the default output folder before the sweep, so that it resumes instead of rerunning them.

Usage::

    python benchmarks/driving.py                      # the sweep: 3 seeds x (dbcsac, dbcsac_c05, sac, zero, random)
    python benchmarks/driving.py --publish            # the same, resuming, then copy the results to docs/results/
    python benchmarks/driving.py --summary-only       # no training: table and figure from the stored runs
    python benchmarks/driving.py --ray auto           # the cells as Ray tasks on a cluster (docs/sweeps.md)
    python benchmarks/driving.py --quick              # smoke run: 1 seed x 300 steps, 4 episodes (about a minute)
    python benchmarks/driving.py --distractor ideal_gas --steps 20000 --output /tmp/driving_gas  # another setting
    python benchmarks/env_speed.py --family highway   # ms per step of the env vs a plain highway-env loop
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sb3_dbc.common.checks import check_choice, check_int
from sb3_dbc.common.stats import format_mean_sem, mean_and_sem, mean_and_sem_along
from sb3_dbc.envs.distractor_registry import DISTRACTORS
from sb3_dbc.experiments.benchmark_cli import (
    BenchmarkGrid,
    add_sweep_arguments,
    collect_results,
    publish,
    sweep_header,
    write_summary,
)
from sb3_dbc.experiments.methods import CPU_MODEL_KWARGS, METHOD_LABELS, merge_kwargs
from sb3_dbc.experiments.pixel_run import prepare_run_process
from sb3_dbc.experiments.run_folders import restore_published as restore_published  # the tests put published runs back with it

OUTPUT = Path(__file__).resolve().parent / "output" / "driving"
PUBLISHED = Path(__file__).resolve().parents[1] / "docs" / "results" / "driving"

#: Learners built by sb3_dbc.experiments.methods.make_model (keys of its METHODS), and SB3's own SAC.
LEARNERS = ("dbcsac", "dbcsac_c05", "sac")
REFERENCES = ("zero", "random")
METHOD_CHOICES = (*LEARNERS, "sb3_sac", *REFERENCES)
DEFAULT_METHODS = (*LEARNERS, *REFERENCES)
NAMES = {
    **{method: METHOD_LABELS[method] for method in LEARNERS},
    "sb3_sac": "SB3 SAC (DBC encoder)",
    "zero": "zero action",
    "random": "random",
}
#: (key, column title, format) of the printed table; keys of :func:`episode_metrics`'s result.
COLUMNS = (
    ("success", "success 100m %", ".0f"),
    ("distance", "distance m", ".1f"),
    ("crashes", "crashes %", ".0f"),
    ("crash_intensity", "crash intensity", ".0f"),
    ("steer", "avg steer %", ".1f"),
    ("brake", "avg brake %", ".1f"),
)
SUCCESS_DISTANCE = 100.0  # metres, as the paper
ACTION_REPEAT = 2  # simulator ticks per agent step (make_highway_env's default)
FINAL_SEED, CURVE_SEED = 1000, 3000  # offsets of the evaluation episodes' reset seeds


@dataclass(frozen=True)
class DrivingRunSpec:
    """
    One run: a learner trained and evaluated, or a reference policy evaluated.

    :param method: one of :data:`METHOD_CHOICES`.
    :param seed: seeds the model and the training env; evaluation episodes ``k`` start from ``reset(seed=seed + 1000
        + k)`` (final) and ``seed + 3000 + k`` (learning curve).
    :param steps: agent steps of training (0 for the references).
    :param folder: the run's output folder.
    :param image_size: ``(height, width)`` of the frames.
    :param distractor: the off-road background, a key of :data:`~sb3_dbc.envs.distractor_registry.DISTRACTOR_KINDS`.
    :param video_dir: with ``"video"``: a folder or glob of videos (``None``: the offline photo pans).
    :param model_kwargs: constructor arguments of the learner (over the sweep's ``CPU_MODEL_KWARGS`` and the method's).
    :param eval_episodes: episodes of the final evaluation.
    :param eval_envs: envs driven side by side in the evaluations (batched policy calls).
    :param curve_freq: agent steps between learning-curve evaluations (0: none).
    :param curve_episodes: episodes per learning-curve evaluation.
    """

    method: str
    seed: int
    steps: int
    folder: str
    image_size: tuple[int, int] = (48, 96)
    distractor: str = "video"
    video_dir: str | None = None
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_episodes: int = 100
    eval_envs: int = 10
    curve_freq: int = 0
    curve_episodes: int = 10

    def __post_init__(self) -> None:
        check_choice("method", self.method, METHOD_CHOICES)
        check_int("steps", self.steps, minimum=0 if self.method in REFERENCES else 1)
        check_int("eval_episodes", self.eval_episodes, minimum=1)
        check_int("curve_freq", self.curve_freq, minimum=0)


def make_env(spec: DrivingRunSpec, seed: int) -> Any:
    from sb3_dbc import make_highway_env

    return make_highway_env(image_size=tuple(spec.image_size), seed=seed, distractor=spec.distractor, video_dir=spec.video_dir)


def make_learner(spec: DrivingRunSpec, env: Any) -> Any:
    """The learner of ``spec`` (sweep's ``make_model``, or SB3's SAC with the DBC encoder for ``sb3_sac``)."""
    from sb3_dbc.experiments.methods import make_model

    if spec.method != "sb3_sac":
        return make_model(spec, env)
    from stable_baselines3 import SAC

    from sb3_dbc import FrameStackReplayBuffer, PixelEncoder

    kwargs = merge_kwargs(
        {
            "learning_rate": 1e-3,
            "tau": 0.01,
            "gamma": 0.99,
            "ent_coef": "auto_0.1",
            "buffer_size": spec.steps,
            "policy_kwargs": {"features_extractor_kwargs": {"features_dim": 50}},
        },
        spec.model_kwargs,
    )
    kwargs["policy_kwargs"]["features_extractor_class"] = PixelEncoder
    return SAC("CnnPolicy", env, replay_buffer_class=FrameStackReplayBuffer, seed=spec.seed, verbose=0, **kwargs)


def drive(policy: Any, envs: list[Any], episodes: int, base_seed: int, rng: np.random.Generator) -> dict[str, Any]:
    """Drive ``episodes`` episodes with ``envs`` side by side; return the per-episode metrics and the ms per step.

    The policy acts on a batch of observations (one forward pass for all envs); episode ``k`` always starts from
    ``reset(seed=base_seed + k)``, whichever env runs it. ``policy``: a model, ``"zero"`` or ``"random"``.
    """
    envs = envs[:episodes]
    distances, intensities, crashes, steers, brakes = [], [], [], [], []
    pending = list(range(episodes))[::-1]  # pop() hands out episodes 0, 1, 2, ...
    observations = {i: env.reset(seed=base_seed + pending.pop())[0] for i, env in enumerate(envs)}
    steps, start = 0, time.perf_counter()
    while observations:
        ids = list(observations)
        if isinstance(policy, str) and policy == "zero":
            actions = np.zeros((len(ids), 2), dtype=np.float32)
        elif isinstance(policy, str) and policy == "random":
            actions = rng.uniform(-1.0, 1.0, size=(len(ids), 2)).astype(np.float32)
        else:
            actions, _ = policy.predict(np.stack([observations[i] for i in ids]), deterministic=True)
        for i, action in zip(ids, actions, strict=True):
            obs, _, terminated, truncated, info = envs[i].step(action)
            steers.append(info["steer"])
            brakes.append(info["brake"])
            steps += 1
            observations[i] = obs
            if terminated or truncated:
                distances.append(float(info["distance"]))
                intensities.append(float(info["crash_intensity"]))
                crashes.append(bool(info["crashed"]))
                if pending:
                    observations[i] = envs[i].reset(seed=base_seed + pending.pop())[0]
                else:
                    del observations[i]
    return {
        "distance": distances,
        "crash_intensity": intensities,
        "crashed": crashes,
        "steer": 100.0 * float(np.mean(steers)),
        "brake": 100.0 * float(np.mean(brakes)),
        "steps": steps,
        "ms_per_step": 1e3 * (time.perf_counter() - start) / max(steps, 1),
    }


def episode_metrics(episodes: dict[str, Any]) -> dict[str, float]:
    """The paper's metrics of one seed from :func:`drive`'s episodes."""
    return {
        "success": 100.0 * float(np.mean(np.asarray(episodes["distance"]) >= SUCCESS_DISTANCE)),
        "distance": float(np.mean(episodes["distance"])),
        "crashes": 100.0 * float(np.mean(episodes["crashed"])),
        "crash_intensity": float(np.mean(episodes["crash_intensity"])),
        "steer": episodes["steer"],
        "brake": episodes["brake"],
    }


def _curve_callback(spec: DrivingRunSpec, learning_starts: int) -> Any:
    """A callback that evaluates the policy every ``spec.curve_freq`` steps and records the training episodes."""
    from stable_baselines3.common.callbacks import BaseCallback

    class DrivingCurve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.curve: list[dict[str, float]] = []
            self.training_episodes: list[list[float]] = []  # [agent steps at the episode's end, distance, crashed]
            self.learning_started: float | None = None  # clock when the updates start
            self.eval_seconds_after_start = 0.0
            self.envs: list[Any] = []

        def _init_callback(self) -> None:
            if spec.curve_freq > 0:
                self.envs = [make_env(spec, spec.seed + CURVE_SEED) for _ in range(min(spec.eval_envs, spec.curve_episodes))]
                self._evaluate()

        def _evaluate(self) -> None:
            start = time.perf_counter()
            episodes = drive(self.model, self.envs, spec.curve_episodes, spec.seed + CURVE_SEED, np.random.default_rng(0))
            metrics = episode_metrics(episodes)
            self.curve.append({"steps": int(self.num_timesteps), **{key: metrics[key] for key in ("distance", "success")}})
            if self.learning_started is not None:
                self.eval_seconds_after_start += time.perf_counter() - start

        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                if done:
                    self.training_episodes.append([int(self.num_timesteps), float(info["distance"]), float(info["crashed"])])
            if self.learning_started is None and self.num_timesteps > learning_starts:
                self.learning_started = time.perf_counter()
            if spec.curve_freq > 0 and self.num_timesteps % spec.curve_freq == 0:
                self._evaluate()
            return True

        def _on_training_end(self) -> None:
            for env in self.envs:
                env.close()

    return DrivingCurve()


def train_driving_run(spec: DrivingRunSpec) -> dict[str, Any]:
    """Train (learners), evaluate and write ``<folder>/result.json``; return the result (run in a sweep worker)."""
    prepare_run_process()
    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    result: dict[str, Any] = {"spec": asdict(spec), "label": NAMES[spec.method]}
    policy: Any = spec.method
    if spec.method not in REFERENCES:
        env = make_env(spec, spec.seed)
        policy = make_learner(spec, env)
        curve = _curve_callback(spec, policy.learning_starts)
        policy.learn(total_timesteps=spec.steps, callback=curve)
        end = time.perf_counter()
        env.close()
        update_steps = spec.steps - policy.learning_starts
        updating = end - curve.learning_started - curve.eval_seconds_after_start if curve.learning_started else None
        result.update(
            curve=curve.curve,
            training_episodes=curve.training_episodes,
            train_seconds=end - start,
            # Seconds per 1000 agent steps once learning has started (one update per step), curve evaluations aside.
            seconds_per_1000_steps=1000 * updating / update_steps if updating and update_steps > 0 else None,
        )
        policy.save(folder / "model.zip")
    eval_start = time.perf_counter()
    envs = [make_env(spec, spec.seed + FINAL_SEED) for _ in range(min(spec.eval_envs, spec.eval_episodes))]
    episodes = drive(policy, envs, spec.eval_episodes, spec.seed + FINAL_SEED, np.random.default_rng(spec.seed))
    for env in envs:
        env.close()
    result.update(
        metrics=episode_metrics(episodes),
        episodes=episodes,
        eval_seconds=time.perf_counter() - eval_start,
        seconds=time.perf_counter() - start,
    )
    (folder / "result.json").write_text(json.dumps(result))
    return result


def model_kwargs(args: argparse.Namespace, method: str) -> dict[str, Any]:
    if method in REFERENCES:
        return {}
    kwargs: dict[str, Any] = {
        "batch_size": args.batch_size,
        "learning_starts": args.learning_starts,
        "policy_kwargs": {"net_arch": list(args.net_arch), "features_extractor_kwargs": {"features_dim": 50}},
    }
    if method != "sb3_sac":  # SB3's SAC has no precision: float32
        kwargs["precision"] = args.precision
    return kwargs


def make_specs(args: argparse.Namespace) -> list[DrivingRunSpec]:
    """Seed-major, so that an interrupted sweep has whole seeds of every method."""
    return [
        DrivingRunSpec(
            method=method,
            seed=seed,
            steps=0 if method in REFERENCES else args.steps,
            folder=str(Path(args.output) / f"{method}_seed{seed}"),
            image_size=tuple(args.image_size),
            distractor=args.distractor,
            video_dir=args.video_dir,
            model_kwargs=model_kwargs(args, method),
            eval_episodes=args.eval_episodes,
            eval_envs=args.eval_envs,
            curve_freq=0 if method in REFERENCES else args.curve_freq,
            curve_episodes=0 if method in REFERENCES else args.curve_episodes,
        )
        for seed in args.seeds
        for method in args.methods
    ]


def run_name(spec: DrivingRunSpec) -> str:
    """A run's file name in ``docs/results/driving/runs/`` (without ``.json``): its folder's name."""
    return Path(spec.folder).name


def report(result: dict[str, Any]) -> str:
    spec, metrics = result["spec"], result["metrics"]
    speed = result.get("seconds_per_1000_steps")
    speed_text = f", {speed:.0f} s / 1000 update steps" if speed else ""
    return (
        f"{NAMES[spec['method']]:>26} seed {spec['seed']}: distance {metrics['distance']:6.1f} m, success "
        f"{metrics['success']:3.0f}%, crashes {metrics['crashes']:3.0f}%; eval {result['episodes']['ms_per_step']:.1f} "
        f"ms/step{speed_text}"
    )


def table(results: list[dict[str, Any]], methods: list[str]) -> str:
    """The paper's table: one row per method, mean +- standard error over seeds of the per-seed metrics."""
    cells = {}
    for method in methods:
        rows = [result["metrics"] for result in results if result["spec"]["method"] == method]
        if rows:
            cells[method] = [
                format_mean_sem(*mean_and_sem([row[key] for row in rows]), spec, separator=" +- ") for key, _, spec in COLUMNS
            ]
    if not cells:
        return "(no runs)"
    name_width = max(len(NAMES[method]) for method in cells)
    widths = [max(len(title), *(len(c[i]) for c in cells.values())) for i, (_, title, _) in enumerate(COLUMNS)]
    lines = ["  ".join([" " * name_width] + [title.rjust(w) for (_, title, _), w in zip(COLUMNS, widths, strict=True)])]
    for method, row in cells.items():
        lines.append("  ".join([NAMES[method].ljust(name_width)] + [c.rjust(w) for c, w in zip(row, widths, strict=True)]))
    return "\n".join(lines)


def summarize(results: list[dict[str, Any]], args: argparse.Namespace, header: str) -> tuple[str, dict[str, Any]]:
    methods = [method for method in args.methods if any(result["spec"]["method"] == method for result in results)]
    learners = [result for result in results if result["spec"]["method"] not in REFERENCES]
    first = (learners or results)[0]["spec"]
    seeds = sorted({result["spec"]["seed"] for result in results})
    height, width = first["image_size"]
    setting = (
        f"highway ({first['distractor']} background, {height}x{width}), {first['steps']} agent steps, "
        f"seeds {seeds}, {first['eval_episodes']} evaluation episodes per seed; mean +- s.e. over seeds"
    )
    if learners:
        kwargs = merge_kwargs(CPU_MODEL_KWARGS, first["model_kwargs"])  # as make_model builds it
        setting += (
            f"\nbatch {kwargs['batch_size']}, net_arch {kwargs['policy_kwargs']['net_arch']}, "
            f"{kwargs['learning_starts']} random steps, precision {kwargs.get('precision', 'float32')}"
        )
    lines = [header, "", "```text", setting, table(results, methods), "```", "", "Minutes per run (mean over seeds):"]
    summary: dict[str, Any] = {"setting": setting, "methods": {}}
    for method in methods:
        runs = [result for result in results if result["spec"]["method"] == method]
        speeds = [run["seconds_per_1000_steps"] for run in runs if run.get("seconds_per_1000_steps")]
        row = {key: mean_and_sem([run["metrics"][key] for run in runs]) for key, _, _ in COLUMNS}
        row.update(
            runs=len(runs),
            minutes=statistics.mean(run["seconds"] / 60 for run in runs),
            seconds_per_1000_steps=statistics.mean(speeds) if speeds else None,
        )
        summary["methods"][method] = row
        speed = "" if not speeds else f" ({row['seconds_per_1000_steps']:.0f} s per 1000 agent steps once updating)"
        lines.append(f"- {NAMES[method]}: {row['minutes']:.1f} min over {len(runs)} runs{speed}")
    return "\n".join(lines), summary


def _binned_training_distance(run: dict[str, Any], bin_steps: int) -> np.ndarray:
    """Mean distance of the training episodes that ended in each bin of ``bin_steps`` agent steps (nan: none)."""
    n_bins = -(-run["spec"]["steps"] // bin_steps)
    values: list[list[float]] = [[] for _ in range(n_bins)]
    for steps, distance, _ in run["training_episodes"]:
        values[min((steps - 1) // bin_steps, n_bins - 1)].append(distance)
    return np.array([np.mean(v) if v else np.nan for v in values])


def plot(results: list[dict[str, Any]], methods: list[str], path: Path) -> Path | None:
    """Evaluation distance and training-episode distance over agent steps (x action repeat), mean +- SE over seeds."""
    from sb3_dbc.plotting import plot_learning_curves
    from sb3_dbc.zoo_logs import AggregateCurve, Run

    learners = [result for result in results if result["spec"]["method"] not in REFERENCES and result.get("curve")]
    if not learners:
        return None
    steps, freq = learners[0]["spec"]["steps"], learners[0]["spec"]["curve_freq"]
    evaluation = f"evaluation (deterministic, {learners[0]['spec']['curve_episodes']} episodes per checkpoint)"
    training = f"training episodes (stochastic policy; mean per {freq} agent steps)"
    curves: dict[str, dict[str, AggregateCurve]] = {evaluation: {}, training: {}}
    runs: dict[str, dict[str, list[Run]]] = {evaluation: {}, training: {}}
    for method in methods:
        chosen = [result for result in results if result["spec"]["method"] == method]
        if not chosen:
            continue
        label = NAMES[method]
        if method in REFERENCES:
            mean, sem = mean_and_sem([run["metrics"]["distance"] for run in chosen])
            x = np.array([0, steps * ACTION_REPEAT])
            curves[evaluation][f"{label} (no training)"] = AggregateCurve(x, np.full(2, mean), np.full(2, sem), len(chosen))
        else:
            x = np.array([entry["steps"] for entry in chosen[0]["curve"]]) * ACTION_REPEAT
            mean, sem = mean_and_sem_along(np.array([[e["distance"] for e in run["curve"]] for run in chosen]))
            curves[evaluation][label] = AggregateCurve(x, mean, sem, len(chosen))
            binned = np.array([_binned_training_distance(run, freq) for run in chosen])
            x_train = np.minimum(np.arange(1, binned.shape[1] + 1) * freq, steps) * ACTION_REPEAT
            columns = [column[np.isfinite(column)] for column in binned.T]  # a bin may have no episode end
            mean, sem = np.array([mean_and_sem(c) if c.size else (np.nan, np.nan) for c in columns]).T
            curves[training][label] = AggregateCurve(x_train, mean, sem, len(chosen))
        for panel in (evaluation, training):
            runs[panel][label] = [
                Run(method, panel, Path(run["spec"]["folder"]), run["spec"]["seed"], ACTION_REPEAT) for run in chosen
            ]
    return plot_learning_curves(
        curves,
        runs,
        path,
        title="highway driving: distance along the road per episode (m); mean ± 1 SE over seeds",
        y_label="distance per episode (m)",
        legend_outside=True,
    )


def parse_arguments(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--methods", nargs="+", default=list(DEFAULT_METHODS), choices=METHOD_CHOICES)
    parser.add_argument("--steps", type=int, default=15_000, help="agent steps per training run (default 15000)")
    parser.add_argument("--learning-starts", type=int, default=1000, help="random steps before the first update")
    parser.add_argument("--batch-size", type=int, default=64, help="default 64 (the authors': 128)")
    parser.add_argument("--net-arch", type=int, nargs="+", default=[256, 256], help="actor/critic MLP (authors': 1024 1024)")
    parser.add_argument("--precision", default="bf16", choices=["float32", "bf16", "auto"], help="default bf16")
    parser.add_argument("--image-size", type=int, nargs=2, default=[48, 96], metavar=("H", "W"), help="default 48 96")
    parser.add_argument("--eval-episodes", type=int, default=100, help="episodes of the final evaluation (default 100)")
    parser.add_argument("--eval-envs", type=int, default=10, help="envs driven side by side (batched policy calls)")
    parser.add_argument("--curve-freq", type=int, default=2500, help="agent steps between curve evaluations (0: none)")
    parser.add_argument("--curve-episodes", type=int, default=10, help="episodes per curve evaluation (default 10)")
    parser.add_argument("--distractor", default="video", choices=DISTRACTORS)
    parser.add_argument("--video-dir", default=None, help='with --distractor video: your videos (e.g. Kinetics "driving_car")')
    add_sweep_arguments(parser, output=OUTPUT, published=PUBLISHED)
    parser.add_argument(
        "--quick",
        action="store_true",
        help="smoke run into <output>/quick: 1 seed, 300 steps (200 random), batch 32, 4 episodes, curve every 100 steps",
    )
    args = parser.parse_args(argv)
    if args.quick:
        args.seeds, args.steps, args.learning_starts, args.batch_size = args.seeds[:1], 300, 200, 32
        args.eval_episodes, args.eval_envs, args.curve_freq, args.curve_episodes = 4, 4, 100, 2
        args.output = str(Path(args.output) / "quick")
    if not 0 < args.learning_starts < args.steps:
        parser.error(f"--learning-starts must be in (0, --steps={args.steps}), got {args.learning_starts}.")
    if args.quick and args.publish:
        parser.error("--publish is for the full sweep, not --quick")
    return args


def main(argv: list[str] | None = None) -> None:
    args = parse_arguments(argv)
    prepare_run_process()
    # The committed runs belong to the default folder only.
    restore = Path(args.output).resolve() == OUTPUT.resolve()
    grid = BenchmarkGrid(make_specs(args), report, run=train_driving_run, published_runs=PUBLISHED / "runs", restore=restore)
    results, wall = collect_results(grid, args)
    if not results:
        print("no stored runs to summarise")
        return
    header = sweep_header(results, len(grid.specs), args.workers, wall)
    text, summary = summarize(results, args, header)
    print(text)
    output = Path(args.output)
    files = write_summary(output, text, {"args": vars(args), "summary": summary})
    figure = plot(results, args.methods, output / "driving_curves.png")
    if figure is not None:
        print(f"figure: {figure}")
    if args.publish:
        publish(results, grid, PUBLISHED, [*files, *([figure] if figure else [])], indent=None)


if __name__ == "__main__":
    main()
