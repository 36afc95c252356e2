"""Resumable sweeps of CPU-scale pixel training runs (``benchmarks/invariance_study.py``, ``driving.py``, ...).

A sweep is a list of :class:`RunSpec`; :func:`run_sweep` trains them in worker processes (one torch thread each, so
two workers fill a 2-core machine), writes each run's ``result.json`` (and SB3's ``evaluations.npz``) into its own
folder, and skips runs whose ``result.json`` already exists, so an interrupted sweep resumes where it stopped.

Every method is DBCSAC's agent (same encoder, MLPs, batch, optimisers, update schedule); only the auxiliary
objective differs:

- ``dbcsac``: :class:`sb3_dbc.DBCSAC` (bisimulation loss, transition and reward models);
- ``sac``: :class:`sb3_dbc.EncoderSAC` (the paper's "SAC" baseline: the critic alone trains the encoder);
- ``reconstruction``: :class:`sb3_dbc.ReconstructionSAC` (the paper's autoencoder baseline);
- ``dbcsac_robust`` (not run by default): DBCSAC with the robust-DBC guards of ``zoo_configs/dbcsac_robust.yml``
  (intrinsic reward from the dynamics model's error, max-norm projection of the latents);
- ``dbcsac_bf16`` (not run by default): DBCSAC with ``precision="bf16"`` (``benchmarks/precision_parity.py``);
- the ablations of ``benchmarks/invariance_study.py`` (``dbcsac_eq4``, ``dbcsac_detached``, ...: :data:`METHODS`).

A run can also score its encoder's background invariance during training (``probes``: rendered observations of
fixed states under fixed backgrounds, :func:`sb3_dbc.analysis.render_probe`, saved as ``.npy`` files).
"""

from __future__ import annotations

import copy
import json
import multiprocessing
import os
import platform
import shutil
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

from sb3_dbc.common.checks import check_choice, check_int

#: Each method: (class name in :mod:`sb3_dbc`, label, constructor arguments beyond the class's defaults). The
#: ``dbcsac_*`` variants beyond the robust guards and bf16 are the ablations of ``benchmarks/invariance_study.py``.
METHODS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "dbcsac": ("DBCSAC", "DBCSAC", {}),
    "sac": ("EncoderSAC", "SAC (same encoder)", {}),
    "reconstruction": ("ReconstructionSAC", "reconstruction", {}),
    # The values of zoo_configs/dbcsac_robust.yml.
    "dbcsac_robust": ("DBCSAC", "DBCSAC, robust guards", {"intrinsic_reward_coef": 0.1, "latent_max_norm": 100.0}),
    "dbcsac_bf16": ("DBCSAC", "DBCSAC, bf16 mixed precision", {"precision": "bf16"}),
    "dbcsac_eq4": ("DBCSAC", "DBCSAC, Eq. 4 (L1)", {"bisim_distance": "l1"}),
    "dbcsac_detached": ("DBCSAC", "DBCSAC, dynamics on detached latents", {"detach_dynamics": True}),
    "dbcsac_c05": ("DBCSAC", "DBCSAC, bisim discount 0.5", {"bisim_discount": 0.5}),
    "dbcsac_c09": ("DBCSAC", "DBCSAC, bisim discount 0.9", {"bisim_discount": 0.9}),
    "dbcsac_tanh": ("DBCSAC", "DBCSAC, tanh latent", {"policy_kwargs": {"features_extractor_kwargs": {"use_tanh": True}}}),
    "dbcsac_simsr": ("DBCSAC", "SimSR", {"bisim_distance": "simsr"}),
    "dbcsac_mico": ("DBCSAC", "MICo", {"bisim_distance": "mico"}),
    "dbcsac_shift": ("DBCSAC", "DBCSAC + random shift", {"augmentation": "shift"}),
    "sac_shift": ("EncoderSAC", "SAC + random shift (DrQ)", {"augmentation": "shift"}),
    # The bisimulation variant with the lowest held-out-video score of the first seeds, with random shift.
    "dbcsac_c05_shift": (
        "DBCSAC",
        "DBCSAC, bisim discount 0.5 + random shift",
        {"bisim_discount": 0.5, "augmentation": "shift"},
    ),
    # Robust DBC as published (zoo_configs/dbcsac_robust_published.yml), its method-defining settings only: the
    # scaffold's batch, widths and rates stay those of every other method.
    "dbcsac_robust_published": (
        "DBCSAC",
        "robust DBC (Kemertas & Aumentado-Armstrong)",
        {
            "intrinsic_reward_coef": 0.5,
            "inverse_dynamics_coef": 10.0,
            "transition_model": "deterministic",
            "policy_kwargs": {"features_extractor_kwargs": {"max_norm": 50.0}},
        },
    ),
}
METHOD_CLASSES = {method: entry[0] for method, entry in METHODS.items()}
METHOD_LABELS = {method: entry[1] for method, entry in METHODS.items()}
METHOD_KWARGS = {method: entry[2] for method, entry in METHODS.items() if entry[2]}
#: The methods a sweep runs unless told otherwise: the paper's comparison.
DEFAULT_METHODS = ("dbcsac", "sac", "reconstruction")

#: CPU-scale hyperparameters shared by every method: the authors' values except the batch (128 -> 64), the MLP
#: widths (1024 -> 256), the warm-up (1000 -> 500 steps) and the replay capacity (the whole run).
CPU_MODEL_KWARGS: dict[str, Any] = {
    "batch_size": 64,
    "learning_starts": 500,
    "policy_kwargs": {"net_arch": [256, 256], "features_extractor_kwargs": {"features_dim": 50}},
}


@dataclass(frozen=True)
class RunSpec:
    """
    One training run.

    :param method: a key of :data:`METHOD_CLASSES`.
    :param domain: dm-control domain.
    :param task: dm-control task.
    :param seed: seeds the model, the training env (``seed``) and the evaluation envs (``seed + 1000`` and up).
    :param steps: agent steps of training.
    :param folder: the run's output folder.
    :param env_kwargs: :func:`sb3_dbc.make_dmc_env` arguments of the training env (distractor included).
    :param eval_env_kwargs: merged over ``env_kwargs`` for the evaluation envs.
    :param model_kwargs: constructor arguments of the method (over :data:`CPU_MODEL_KWARGS` and :data:`METHOD_KWARGS`).
    :param eval_freq: agent steps between evaluations of the learning curve (0: none).
    :param eval_episodes: episodes per learning-curve evaluation.
    :param final_episodes: episodes of the final evaluation (deterministic policy, fresh env).
    :param analysis: name of a function of the calling script's module run on the trained model (or ``""``); it
        receives ``(model, spec)`` and returns a dict stored under ``"analysis"``.
    :param analysis_module: the module of ``analysis``.
    :param probes: ``{name: path of a .npy file}`` of rendered observations (:func:`sb3_dbc.analysis.render_probe`)
        on which :class:`~sb3_dbc.analysis.InvarianceCallback` scores the critic encoder, stored under
        ``"invariance_curve"`` (the untrained encoder first, then every ``probe_freq`` agent steps and at the end).
    :param probe_freq: agent steps between invariance checkpoints (0: only before and after training).
    :param zero_shot: ``{name: env kwargs merged over env_kwargs}``: after training, the trained model is also
        evaluated unchanged on each of these envs (``final_episodes`` episodes, seed ``seed + 4000``), stored under
        ``"zero_shot"``, e.g. a model trained with ideal gas evaluated with natural video.
    """

    method: str
    domain: str
    task: str
    seed: int
    steps: int
    folder: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_env_kwargs: dict[str, Any] = field(default_factory=dict)
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 0
    eval_episodes: int = 5
    final_episodes: int = 10
    analysis: str = ""
    analysis_module: str = ""
    probes: dict[str, str] = field(default_factory=dict)
    probe_freq: int = 0
    zero_shot: dict[str, dict[str, Any]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_choice("method", self.method, METHOD_CLASSES)
        check_int("steps", self.steps, minimum=1)
        check_int("probe_freq", self.probe_freq, minimum=0)

    @property
    def name(self) -> str:
        return Path(self.folder).name


def limit_threads() -> None:
    # One thread per worker: two workers on two cores beat two workers fighting over four threads.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2
    import torch as th

    th.set_num_threads(1)
    cv2.setNumThreads(1)


def merge_kwargs(*layers: dict[str, Any]) -> dict[str, Any]:
    """Later layers win; nested dicts (``policy_kwargs``, its ``features_extractor_kwargs``) merge key by key, so a
    method that sets ``use_tanh`` keeps the scaffold's ``net_arch``."""
    merged: dict[str, Any] = {}
    for layer in layers:
        for key, value in layer.items():
            if isinstance(value, dict) and isinstance(merged.get(key), dict):
                merged[key] = merge_kwargs(merged[key], value)
            else:
                merged[key] = copy.deepcopy(value)
    return merged


def make_model(spec: Any, env: Any) -> Any:
    """The method of ``spec`` on ``env``: :data:`CPU_MODEL_KWARGS`, then the method's :data:`METHOD_KWARGS`, then
    ``spec.model_kwargs`` (the replay capacity defaults to the whole run).

    :param spec: a :class:`RunSpec`, or any spec with ``method`` (a key of :data:`METHODS`), ``seed``, ``steps`` and
        ``model_kwargs`` (``benchmarks/driving.py``'s).
    :param env: the training env.
    """
    import sb3_dbc

    kwargs = merge_kwargs(CPU_MODEL_KWARGS, METHOD_KWARGS.get(spec.method, {}), spec.model_kwargs)
    kwargs.setdefault("buffer_size", spec.steps)
    algo_class = getattr(sb3_dbc, METHOD_CLASSES[spec.method])
    return algo_class("CnnPolicy", env, seed=spec.seed, verbose=0, **kwargs)


def train_run(spec: RunSpec) -> dict[str, Any]:
    """Train one run, evaluate it and write ``<folder>/result.json``; return the result."""
    limit_threads()
    import importlib

    import numpy as np
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor

    from sb3_dbc import make_dmc_env
    from sb3_dbc.analysis import InvarianceCallback

    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    eval_kwargs = {**spec.env_kwargs, **spec.eval_env_kwargs}
    env = make_dmc_env(spec.domain, spec.task, seed=spec.seed, **spec.env_kwargs)
    model = make_model(spec, env)
    callbacks: list[Any] = []
    if spec.eval_freq > 0:
        eval_env = Monitor(make_dmc_env(spec.domain, spec.task, seed=spec.seed + 1000, **eval_kwargs))
        callbacks.append(
            EvalCallback(
                eval_env,
                eval_freq=spec.eval_freq,
                n_eval_episodes=spec.eval_episodes,
                log_path=str(folder),
                deterministic=True,
                verbose=0,
            )
        )
    invariance = None
    if spec.probes:
        probes = {name: np.load(path) for name, path in spec.probes.items()}
        invariance = InvarianceCallback(probes, eval_freq=spec.probe_freq or spec.steps)
        callbacks.append(invariance)
    start = time.perf_counter()
    model.learn(total_timesteps=spec.steps, callback=CallbackList(callbacks))
    train_seconds = time.perf_counter() - start
    final_env = Monitor(make_dmc_env(spec.domain, spec.task, seed=spec.seed + 2000, **eval_kwargs))
    returns, _ = evaluate_policy(
        model, final_env, n_eval_episodes=spec.final_episodes, deterministic=True, return_episode_rewards=True
    )
    result: dict[str, Any] = {
        "spec": asdict(spec),
        "final_return": float(statistics.mean(returns)),
        "final_returns": [float(value) for value in returns],
        "train_seconds": train_seconds,
        "env_steps": spec.steps * int(spec.env_kwargs.get("action_repeat", 2)),
    }
    if spec.zero_shot:
        result["zero_shot"] = {}
        for name, overrides in spec.zero_shot.items():
            zero_shot_env = Monitor(
                make_dmc_env(spec.domain, spec.task, seed=spec.seed + 4000, **{**spec.env_kwargs, **overrides})
            )
            returns, _ = evaluate_policy(
                model, zero_shot_env, n_eval_episodes=spec.final_episodes, deterministic=True, return_episode_rewards=True
            )
            result["zero_shot"][name] = {
                "final_return": float(statistics.mean(returns)),
                "final_returns": [float(r) for r in returns],
            }
    if invariance is not None:
        result["invariance_curve"] = invariance.curve
    if spec.analysis:
        analyse: Callable[[Any, RunSpec], dict[str, Any]] = getattr(
            importlib.import_module(spec.analysis_module), spec.analysis
        )
        result["analysis"] = analyse(model, spec)
    result["seconds"] = time.perf_counter() - start
    model.save(folder / "model.zip")
    (folder / "result.json").write_text(json.dumps(result, indent=2))
    return result


def _settings(spec: dict[str, Any], spec_class: type = RunSpec) -> dict[str, Any]:
    # Everything but the folder: the result is found through the folder, which may be written relative or absolute.
    # (Nor the probes' folders: see below.)
    # A setting added to the spec class after a run was stored reads as its default, so older runs still resume.
    defaults = {
        item.name: item.default_factory() if item.default_factory is not MISSING else item.default  # type: ignore[misc]
        for item in fields(spec_class)
        if item.default is not MISSING or item.default_factory is not MISSING
    }
    settings = {key: value for key, value in {**defaults, **spec}.items() if key != "folder"}
    if isinstance(settings.get("probes"), dict):
        # Probes are found by file name: a clone elsewhere renders (and checks) the same files under another folder.
        settings["probes"] = {name: Path(path).name for name, path in settings["probes"].items()}
    return settings


def load_result(spec: Any) -> dict[str, Any] | None:
    """The stored ``result.json`` of ``spec``'s folder, or ``None`` when the run has not finished.

    :param spec: a :class:`RunSpec` or another frozen dataclass with a ``folder`` (a benchmark's own spec class);
        its fields are the settings compared with the stored run's ``"spec"``.
    :raises ValueError: the stored run had other settings (its folder aside).
    """
    path = Path(spec.folder) / "result.json"
    if not path.is_file():
        return None
    result = json.loads(path.read_text())
    if _settings(result["spec"], type(spec)) != _settings(json.loads(json.dumps(asdict(spec))), type(spec)):
        raise ValueError(
            f"{path} was written by a run with other settings; delete it (or use another --output) to rerun: "
            f"stored {result['spec']}, asked {asdict(spec)}"
        )
    return result


def restore_published(specs: Sequence[Any], published: str | os.PathLike, name: Callable[[Any], str]) -> int:
    """Put committed per-run summaries back into the run folders, so that a fresh clone resumes a sweep instead of
    rerunning it; :func:`load_result` still checks their settings when the sweep loads them.

    :param specs: the sweep's specs (anything with a ``folder``).
    :param published: the folder of the committed summaries, one ``<name(spec)>.json`` per run.
    :param name: a spec's file name there, without ``.json``.
    :return: how many were restored (a run folder that already has its ``result.json`` is left as it is).
    """
    restored = 0
    for spec in specs:
        stored = Path(published) / f"{name(spec)}.json"
        target = Path(spec.folder) / "result.json"
        if stored.is_file() and not target.is_file():
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy(stored, target)
            restored += 1
    return restored


def run_sweep(
    specs: Sequence[Any],
    workers: int,
    report: Callable[[dict[str, Any]], str],
    run: Callable[[Any], dict[str, Any]] = train_run,
) -> list[dict[str, Any]]:
    """
    Train every spec that has no result yet, ``workers`` at a time, printing ``report(result)`` as runs finish.

    :param specs: the runs: :class:`RunSpec` objects, or another spec class that ``run`` trains (see
        :func:`load_result`; ``benchmarks/state_distractors.py`` and ``driving.py`` have their own).
    :param workers: runs at once, each in its own spawned process.
    :param report: one line about a result, printed for stored and new results.
    :param run: what trains one spec in a worker and writes its ``result.json`` (a picklable, module-level
        function): :func:`train_run`.
    :return: the results in the order of ``specs``.
    """
    workers = check_int("workers", workers, minimum=1)
    results: dict[str, dict[str, Any]] = {}
    todo = []
    for spec in specs:
        stored = load_result(spec)
        if stored is None:
            todo.append(spec)
        else:
            results[spec.folder] = stored
            print(f"[stored] {report(stored)}", flush=True)
    start = time.perf_counter()
    if todo:
        print(f"{len(todo)} runs to train ({len(results)} stored), {workers} workers", flush=True)
        # spawn: each worker gets its own fresh MuJoCo/EGL and torch state (fork would copy the parent's).
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            futures = {pool.submit(run, spec): spec for spec in todo}
            for future in as_completed(futures):
                result = future.result()
                results[futures[future].folder] = result
                elapsed = (time.perf_counter() - start) / 60
                print(f"[{elapsed:5.1f} min] {report(result)} ({result['seconds'] / 60:.1f} min)", flush=True)
    print(f"sweep wall time: {(time.perf_counter() - start) / 60:.1f} min for {len(todo)} new runs", flush=True)
    return [results[spec.folder] for spec in specs]


def describe_machine() -> str:
    """The CPU model, its core count and the OS, for results documents ("Intel(R) Xeon(R) Processor, 2 cores, Linux
    6.1")."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def sweep_header(results: Sequence[dict[str, Any]], n_specs: int, workers: int, wall_minutes: float | None) -> str:
    """The first line of a sweep's summary: runs stored, their run time, this call's wall time and the machine.

    :param results: the stored runs' results (each with its ``"seconds"``).
    :param n_specs: how many runs the call asked for.
    :param workers: runs trained at once.
    :param wall_minutes: this call's wall time; ``None`` for a summary-only call, which trains nothing, so that a
        republished summary does not claim the sweep took no time.
    """
    run_minutes = sum(result["seconds"] for result in results) / 60
    timing = "summarised from the stored runs" if wall_minutes is None else f"this call's wall time {wall_minutes:.1f} min"
    return (
        f"{len(results)} of {n_specs} runs stored; {run_minutes:.1f} min of run time; {timing}; "
        f"machine: {describe_machine()}, {workers} runs at a time."
    )


def add_common_arguments(parser: Any, steps: int, output: str | Path, methods: Sequence[str] = DEFAULT_METHODS) -> None:
    """Add the arguments every sweep script takes (seeds, methods, steps, image size, workers, output, ``--quick``).

    :param parser: an ``argparse.ArgumentParser``.
    :param steps: default agent steps per run.
    :param output: default output folder (pass one found from the script's own path, so any working directory works).
    :param methods: default ``--methods``.
    """
    output = str(output)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--methods", nargs="+", default=list(methods), choices=list(METHOD_CLASSES))
    parser.add_argument("--steps", type=int, default=steps, help=f"agent steps per run (default {steps})")
    parser.add_argument("--image-size", type=int, default=32)
    parser.add_argument("--workers", type=int, default=2, help="runs trained at once (one torch thread each)")
    parser.add_argument("--output", default=output, help=f"run folders and summary (default {output}); reruns resume")
    parser.add_argument("--quick", action="store_true", help="smoke run: one seed, a few hundred steps")
