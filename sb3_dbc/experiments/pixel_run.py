"""One pixel training run of a sweep: its spec (:class:`RunSpec`), the process that trains it
(:func:`prepare_run_process`) and its training, evaluation and ``result.json`` (:func:`train_run`).

A run can also score its encoder's background invariance during training (``probes``: rendered observations of
fixed states under fixed backgrounds, :func:`sb3_dbc.analysis.render_probe`, saved as ``.npy`` files).
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import statistics
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from sb3_dbc.common.allocator import tune_cpu_allocator
from sb3_dbc.common.checks import check_choice, check_int
from sb3_dbc.experiments.curves import CurveEvaluation, LoopProfile, evaluate_returns
from sb3_dbc.experiments.methods import METHOD_CLASSES, make_model


@dataclass(frozen=True)
class RunSpec:
    """
    One training run.

    :param method: a key of :data:`~sb3_dbc.experiments.methods.METHODS`.
    :param domain: dm-control domain.
    :param task: dm-control task.
    :param seed: seeds the model, the training env (``seed``) and the evaluation envs (``seed + 1000`` and up).
    :param steps: agent steps of training.
    :param folder: the run's output folder.
    :param env_kwargs: :func:`sb3_dbc.make_dmc_env` arguments of the training env (distractor included).
    :param eval_env_kwargs: merged over ``env_kwargs`` for the evaluation envs.
    :param model_kwargs: constructor arguments of the method (over
        :data:`~sb3_dbc.experiments.methods.CPU_MODEL_KWARGS` and the method's own).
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
    :param checkpoint_freq: agent steps between resumable checkpoints (:mod:`sb3_dbc.checkpoints`, in
        ``<folder>/checkpoints``); 0: none. With checkpoints a killed run continues from its newest one when the
        sweep is run again, and the learning curve comes from :class:`CurveEvaluation` (a fresh env per evaluation,
        seeded ``seed + 1000 + k`` for the k-th, ``eval_episodes`` episodes; the final evaluation is its last point),
        so that it survives the kill too; without, from SB3's ``EvalCallback`` (one env seeded ``seed + 1000``).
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
    checkpoint_freq: int = 0

    def __post_init__(self) -> None:
        check_choice("method", self.method, METHOD_CLASSES)
        check_int("steps", self.steps, minimum=1)
        check_int("probe_freq", self.probe_freq, minimum=0)
        check_int("checkpoint_freq", self.checkpoint_freq, minimum=0)
        if self.checkpoint_freq and self.probes:
            raise ValueError("checkpoint_freq and probes cannot be combined: the invariance curve is not resumable")

    @property
    def name(self) -> str:
        return Path(self.folder).name


#: The environment variable through which :func:`run_sweep` gives its workers their torch thread count.
THREADS_VARIABLE = "SB3_DBC_SWEEP_THREADS"


def prepare_run_process() -> None:
    """Set up a process that trains runs: its torch threads (``SB3_DBC_SWEEP_THREADS``, default 1), MuJoCo's EGL
    backend, OpenCV on one thread, and the tuned CPU allocator (:func:`~sb3_dbc.common.allocator.tune_cpu_allocator`)."""
    # One thread per worker by default: two workers on two cores beat two workers fighting over four threads.
    threads = int(os.environ.get(THREADS_VARIABLE, "1"))
    if THREADS_VARIABLE in os.environ:
        os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ.setdefault("OMP_NUM_THREADS", str(threads))
    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2
    import torch as th

    th.set_num_threads(threads)
    cv2.setNumThreads(1)
    tune_cpu_allocator()  # each run owns its process (sb3_dbc.common.allocator)


#: Makes a Monitor-wrapped evaluation env of a run from its seed.
EnvMaker = Callable[[int], Any]


def _eval_env_maker(spec: RunSpec) -> EnvMaker:
    """``make(seed)``: an evaluation env of the run (``env_kwargs`` with ``eval_env_kwargs`` over them)."""
    from stable_baselines3.common.monitor import Monitor

    from sb3_dbc import make_dmc_env

    eval_kwargs = {**spec.env_kwargs, **spec.eval_env_kwargs}
    return lambda seed: Monitor(make_dmc_env(spec.domain, spec.task, seed=seed, **eval_kwargs))


def _model_and_curve(spec: RunSpec, env: Any, make_eval_env: EnvMaker) -> tuple[Any, CurveEvaluation | None, int | None]:
    """The model to train: a new one, or with ``checkpoint_freq`` the newest checkpoint's if an earlier call was
    killed. With ``checkpoint_freq``, also the learning curve, its stored points kept up to that checkpoint.

    :return: the model, the curve (``None`` without ``checkpoint_freq``) and the step resumed from (``None``: new).
    """
    if spec.checkpoint_freq <= 0:
        return make_model(spec, env), None, None
    from sb3_dbc.checkpoints import complete_checkpoints, load_checkpoint

    curve = CurveEvaluation(spec, make_eval_env)
    checkpoints = Path(spec.folder) / "checkpoints"
    if not complete_checkpoints(checkpoints):
        model = make_model(spec, env)
        curve.resume_at(0)
        return model, curve, None
    # The device the run would be built on (SB3's "auto": a GPU where there is one), not where it was saved.
    model, _ = load_checkpoint(checkpoints, env, device=spec.model_kwargs.get("device", "auto"))
    resumed_from = int(model.num_timesteps)
    curve.resume_at(resumed_from)
    if resumed_from >= spec.steps:  # its checkpoint at the last step: killed after training, before its result
        print(f"{spec.folder}: the run already finished at step {resumed_from}; not trained again, evaluated", flush=True)
    return model, curve, resumed_from


def _callbacks(
    spec: RunSpec, curve: CurveEvaluation | None, make_eval_env: EnvMaker, profile: LoopProfile
) -> tuple[list[Any], Any]:
    """The training's callbacks: the learning curve and the checkpoints (with ``checkpoint_freq``) or SB3's
    ``EvalCallback`` (with ``eval_freq``), the loop profile, and the invariance score (with ``probes``).

    :return: the callbacks and the :class:`~sb3_dbc.analysis.InvarianceCallback` (``None`` without probes).
    """
    from stable_baselines3.common.callbacks import EvalCallback

    callbacks: list[Any] = []
    if curve is not None:
        from sb3_dbc.checkpoints import ResumableCheckpoint

        checkpoints = ResumableCheckpoint(Path(spec.folder) / "checkpoints", spec.checkpoint_freq, keep_last=1, verbose=0)
        callbacks += [curve.callback(), checkpoints]
    elif spec.eval_freq > 0:
        callbacks.append(
            EvalCallback(
                make_eval_env(spec.seed + 1000),
                eval_freq=spec.eval_freq,
                n_eval_episodes=spec.eval_episodes,
                log_path=str(Path(spec.folder)),
                deterministic=True,
                verbose=0,
            )
        )
    callbacks.append(profile.callback())
    invariance = None
    if spec.probes:
        import numpy as np

        from sb3_dbc.analysis import InvarianceCallback

        probes = {name: np.load(path) for name, path in spec.probes.items()}
        invariance = InvarianceCallback(probes, eval_freq=spec.probe_freq or spec.steps)
        callbacks.append(invariance)
    return callbacks, invariance


def _final_returns(spec: RunSpec, model: Any, curve: CurveEvaluation | None, make_eval_env: EnvMaker) -> list[float]:
    """The final evaluation: the curve's last point, or ``final_episodes`` episodes on a fresh env (``seed + 2000``)."""
    if curve is None:
        return evaluate_returns(model, make_eval_env(spec.seed + 2000), spec.final_episodes)
    # A run killed after its last point (resumed from its last step's checkpoint) keeps it.
    final = [point for point in curve.points if point["timesteps"] == spec.steps]
    return final[0]["returns"] if final else curve.evaluate(model, spec.steps, spec.final_episodes)


def _loop_seconds(profile: LoopProfile, curve: CurveEvaluation, final_evaluation: float) -> dict[str, float]:
    """This segment's time (since the last resume) by part: acting is collecting without the curve's evaluations."""
    seconds = dict(profile.seconds)
    seconds["evaluations"] = max(0.0, curve.evaluation_seconds - final_evaluation)  # before the final one
    seconds["acting"] = seconds.pop("collecting") - seconds["evaluations"]
    return {**seconds, "final_evaluation": final_evaluation}


def _zero_shot(spec: RunSpec, model: Any) -> dict[str, dict[str, Any]]:
    """The trained model on each env of ``zero_shot`` (seed ``seed + 4000``, ``final_episodes`` episodes)."""
    from stable_baselines3.common.monitor import Monitor

    from sb3_dbc import make_dmc_env

    scores = {}
    for name, overrides in spec.zero_shot.items():
        env = Monitor(make_dmc_env(spec.domain, spec.task, seed=spec.seed + 4000, **{**spec.env_kwargs, **overrides}))
        returns = evaluate_returns(model, env, spec.final_episodes)
        scores[name] = {"final_return": float(statistics.mean(returns)), "final_returns": returns}
    return scores


def _counters(model: Any) -> dict[str, int]:
    """What a resumed run must have reached like an uninterrupted one (compared by the Ray fault-tolerance tests)."""
    buffer = getattr(model, "replay_buffer", None)
    return {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "buffer_size": int(buffer.size()) if buffer is not None else 0,
    }


def train_run(spec: RunSpec) -> dict[str, Any]:
    """Train one run, evaluate it and write ``<folder>/result.json``; return the result. A spec with
    ``checkpoint_freq`` continues from its newest checkpoint if an earlier call was killed; one killed after
    training (its newest checkpoint is at its last step) is evaluated without training again."""
    prepare_run_process()
    from stable_baselines3.common.callbacks import CallbackList

    from sb3_dbc import make_dmc_env

    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    env = make_dmc_env(spec.domain, spec.task, seed=spec.seed, **spec.env_kwargs)
    make_eval_env = _eval_env_maker(spec)
    model, curve, resumed_from = _model_and_curve(spec, env, make_eval_env)
    profile = LoopProfile()
    callbacks, invariance = _callbacks(spec, curve, make_eval_env, profile)

    start = time.perf_counter()
    remaining = spec.steps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=resumed_from is None)
    train_seconds = time.perf_counter() - start

    evaluation_start = time.perf_counter()
    returns = _final_returns(spec, model, curve, make_eval_env)
    result: dict[str, Any] = {
        "spec": asdict(spec),
        "final_return": float(statistics.mean(returns)),
        "final_returns": [float(value) for value in returns],
        "train_seconds": train_seconds,
        "env_steps": spec.steps * int(spec.env_kwargs.get("action_repeat", 2)),
    }
    if curve is not None:
        result["curve"] = curve.points
        result["resumed_from"] = resumed_from
        result["loop_seconds"] = _loop_seconds(profile, curve, time.perf_counter() - evaluation_start)
    if spec.zero_shot:
        result["zero_shot"] = _zero_shot(spec, model)
    if invariance is not None:
        result["invariance_curve"] = invariance.curve
    if spec.analysis:
        analyse: Callable[[Any, RunSpec], dict[str, Any]] = getattr(
            importlib.import_module(spec.analysis_module), spec.analysis
        )
        result["analysis"] = analyse(model, spec)
    result["counters"] = _counters(model)
    # With checkpoints: the run time of every segment that counted (the work redone after a kill counts once).
    result["seconds"] = curve.seconds() if curve is not None else time.perf_counter() - start
    model.save(folder / "model.zip")
    (folder / "result.json").write_text(json.dumps(result, indent=2))
    if spec.checkpoint_freq > 0:
        shutil.rmtree(folder / "checkpoints", ignore_errors=True)  # hundreds of MB each; the run is complete
    return result
