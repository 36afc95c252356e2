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

from sb3_dbc.common.allocator import tune_cpu_allocator
from sb3_dbc.common.checks import check_choice, check_int
from sb3_dbc.experiments.ray_backend import RayOptions, run_on_ray

#: DrQ's settings (Kostrikov, Yarats & Fergus 2020) over the scaffold's defaults: the values of zoo_configs/drq.yml.
DRQ_KWARGS: dict[str, Any] = {
    "augmentation": "shift",
    "augmentation_kwargs": {"pad": 4, "target_copies": 2, "q_copies": 2},
    "encoder_tau": 0.01,
    "ent_coef_lr": 1e-3,
    "ent_coef_betas": (0.9, 0.999),
    # DrQ's conv kernels are orthogonal as whole (out, in * 9) matrices, not SAC-AE's delta-orthogonal ones.
    "policy_kwargs": {"features_extractor_kwargs": {"use_tanh": True}, "conv_init": "orthogonal"},
    # DrQ's order: the actor reads the observations encoded after the critic step (the fused order's one conv pass
    # gives it the features from before the step).
    "update_order": "sequential",
    # DrQ's temperature loss, alpha * (-log_prob - target entropy), where SB3's multiplies log(alpha).
    "ent_coef_loss_on": "ent_coef",
}

#: The DBC authors' code path over DBCSAC's defaults: their update order (every loss at the parameters their code
#: uses: three conv passes per batch), their temperature loss on alpha and their burst of updates at the first learning
#: step (with learning_starts 1000).
DBC_AUTHORS_KWARGS: dict[str, Any] = {
    "update_order": "sequential",
    "ent_coef_loss_on": "ent_coef",
    "initial_update_burst": 999,
}

#: Each method: (class name in :mod:`sb3_dbc`, label, constructor arguments beyond the class's defaults). The
#: ``dbcsac_*`` variants beyond the robust guards and bf16 are the ablations of ``benchmarks/invariance_study.py``.
METHODS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "dbcsac": ("DBCSAC", "DBCSAC", {}),
    # The DBC authors' code path (DBC_AUTHORS_KWARGS).
    "dbcsac_authors": (
        "DBCSAC",
        "DBCSAC, the authors' update order, temperature loss and first-step burst",
        DBC_AUTHORS_KWARGS,
    ),
    # The same with the tanh on the latent that the paper's text describes and the authors' code leaves out: it bounds
    # the latent the critic reads beside the action (the bisimulation loss scales an unbounded latent to reward units).
    "dbcsac_authors_tanh": (
        "DBCSAC",
        "DBCSAC, the authors' code path, with the paper's tanh latent",
        {**DBC_AUTHORS_KWARGS, "policy_kwargs": {"features_extractor_kwargs": {"use_tanh": True}}},
    ),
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
    # DrQ as published (zoo_configs/drq.yml): K = M = 2 augmented copies, the encoder in the critic's soft update,
    # a tanh latent, temperature lr 1e-3 with Adam's default betas.
    "drq": ("EncoderSAC", "DrQ (K = M = 2)", DRQ_KWARGS),
    # How DrQ ran here before its own conv kernels and temperature loss: the SAC-AE / DBC authors' delta-orthogonal
    # kernels and SB3's temperature loss on log(alpha).
    "drq_delta_init": (
        "EncoderSAC",
        "DrQ (K = M = 2), delta-orthogonal convs, SB3's temperature loss",
        {
            **DRQ_KWARGS,
            "policy_kwargs": {"features_extractor_kwargs": {"use_tanh": True}},
            "ent_coef_loss_on": "log_ent_coef",
        },
    ),
    # DrQ as in its paper's runs, a GPU cell (four times the conv work of drq per step): batch 512, which DrQ's
    # repository names the setting "to reproduce the paper", and DrQ's exact log-determinant of the tanh squashing;
    # with --precision float32 it is DrQ's float32 too. (drq keeps batch 128 and SB3's log-determinant, so that its
    # seeds stay one configuration.)
    "drq_paper": (
        "EncoderSAC",
        "DrQ (K = M = 2), batch 512, exact tanh log-det",
        {
            **DRQ_KWARGS,
            "batch_size": 512,
            "policy_kwargs": {**DRQ_KWARGS["policy_kwargs"], "squash_log_det": "exact"},
        },
    ),
    # DrQ + bisimulation (zoo_configs/drq_bisim.yml): DrQ's whole recipe (DRQ_KWARGS) under DBCSAC's objective, in
    # three variants that each bring the bisimulation target within reach of DrQ's tanh latent (its L1 distances are
    # at most 2 * 50): DBC's target asks max |r_i - r_j| / (1 - c), 800 at cartpole's action repeat 8 and c = 0.99
    # (benchmarks/bisim_scale.py: about 70 times the latent's starting scale). benchmarks/bisim_vs_drq.py chooses
    # one on the training clips only.
    # A shorter horizon: bisim discount 0.5 bounds the fixed point by 2 * max |r_i - r_j| (16 here); the project's
    # best bisimulation setting in the invariance study and on the PlaNet grid (dbcsac_c05_shift).
    "drq_bisim_c05": ("DBCSAC", "DrQ + bisimulation, bisim discount 0.5", {**DRQ_KWARGS, "bisim_discount": 0.5}),
    # Normalised rewards: the reward gaps over a running reward scale, weighted by 1 - c as in Ferns et al.'s metric,
    # so the fixed point is the normalised reward range at any action repeat and discount (c stays gamma).
    "drq_bisim_norm": (
        "DBCSAC",
        "DrQ + bisimulation, normalised reward gaps",
        {**DRQ_KWARGS, "bisim_reward_norm": "running"},
    ),
    # SimSR's cosine form: a distance bounded by 2 that no latent scale inflates, compared on the target encoder's
    # sampled next latents; its reward gaps normalised as drq_bisim_norm's so that the target fits the bound.
    "drq_bisim_simsr": (
        "DBCSAC",
        "DrQ + bisimulation, SimSR's cosine distance, normalised reward gaps",
        {**DRQ_KWARGS, "bisim_distance": "simsr", "bisim_reward_norm": "running"},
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
#: The scale of the published pixel agents (DrQ, SAC-AE, DBC) over :data:`CPU_MODEL_KWARGS`: the settings of
#: ``benchmarks/planet100k.py``.
PLANET_MODEL_KWARGS: dict[str, Any] = {
    "batch_size": 128,
    "learning_starts": 1000,
    "buffer_size": 100_000,
    "policy_kwargs": {"net_arch": [1024, 1024], "features_extractor_kwargs": {"features_dim": 50}},
}
#: What a benchmark's ``--quick`` smoke run changes in :data:`PLANET_MODEL_KWARGS`.
QUICK_MODEL_KWARGS: dict[str, Any] = {"batch_size": 16, "learning_starts": 50, "policy_kwargs": {"net_arch": [32, 32]}}


def planet_model_kwargs(method: str, precision: str, quick: bool = False) -> dict[str, Any]:
    """A run's ``model_kwargs`` at the PlaNet benchmark's scale: :data:`PLANET_MODEL_KWARGS` less what the method sets
    itself (``drq_paper``'s batch 512; nested dicts such as ``policy_kwargs`` merge key by key in :func:`make_model`),
    with ``precision``, and :data:`QUICK_MODEL_KWARGS` over it for a smoke run.

    :param method: a key of :data:`METHODS`
    :param precision: the ``precision`` argument of the method
    :param quick: a smoke run's tiny sizes
    """
    own = METHOD_KWARGS.get(method, {})
    kwargs = {key: value for key, value in PLANET_MODEL_KWARGS.items() if isinstance(value, dict) or key not in own}
    kwargs["precision"] = precision
    if quick:
        kwargs.update(QUICK_MODEL_KWARGS)
    return kwargs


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


def _evaluate(model: Any, env: Any, episodes: int) -> list[float]:
    from stable_baselines3.common.evaluation import evaluate_policy

    returns, _ = evaluate_policy(model, env, n_eval_episodes=episodes, deterministic=True, return_episode_rewards=True)
    return [float(value) for value in returns]


class CurveEvaluation:
    """A resumable learning curve: every ``eval_freq`` agent steps (before ``steps``), ``episodes`` deterministic
    episodes on a fresh env seeded ``seed + 1000 + k`` for the k-th evaluation, each point appended to
    ``<folder>/curve.json`` at once. A resumed run keeps the stored points up to its checkpoint's step and goes on.

    Each point also holds ``"train"``: the mean, over the agent steps since the previous point, of every
    ``train/...`` value the model logged (SB3's logger: ``ent_coef``, ``entropy``, ``critic_loss``, ``actor_loss``,
    the objective's losses), so a curve shows how the temperature and the losses moved without a rerun. Reading
    them changes nothing the run computes.

    Built by :func:`train_run` for specs with ``checkpoint_freq``; :meth:`callback` gives the SB3 callback.

    :param spec: the run (``eval_freq``, ``eval_episodes``, ``seed``, ``steps``, the env settings, ``folder``).
    :param make_env: ``make_env(seed)``: a Monitor-wrapped evaluation env.
    """

    def __init__(self, spec: RunSpec, make_env: Callable[[int], Any]) -> None:
        self.spec, self.make_env = spec, make_env
        self.path = Path(spec.folder) / "curve.json"
        self.points: list[dict[str, Any]] = []
        self.seconds_before = 0.0  # run time of the work a resumed run keeps (its earlier segments)
        self.evaluation_seconds = 0.0  # this segment's time in evaluations
        self._clock = time.perf_counter()
        self._train_sums: dict[str, float] = {}
        self._train_counts: dict[str, int] = {}

    def resume_at(self, step: int) -> None:
        """Keep the stored points up to ``step`` (the checkpoint a run resumes from) and their run time."""
        stored = json.loads(self.path.read_text()) if self.path.is_file() else []
        self.points = [point for point in stored if point["timesteps"] <= step]
        self.seconds_before = self.points[-1]["seconds"] if self.points else 0.0
        self._clock = time.perf_counter()
        self._write()

    def seconds(self) -> float:
        """Run time so far: the kept earlier segments and this one."""
        return self.seconds_before + time.perf_counter() - self._clock

    def add(self, timesteps: int, returns: list[float]) -> None:
        repeat = int(self.spec.env_kwargs.get("action_repeat", 2))
        point = {
            "timesteps": timesteps,
            "env_steps": timesteps * repeat,
            "mean_return": float(statistics.mean(returns)),
            "returns": returns,
            "seconds": self.seconds(),
        }
        if self._train_counts:
            point["train"] = {key: self._train_sums[key] / count for key, count in sorted(self._train_counts.items())}
        self._train_sums, self._train_counts = {}, {}
        self.points.append(point)
        self._write()

    #: Logged ``train/`` keys that are counters or schedules, not diagnostics.
    NOT_DIAGNOSTICS = ("n_updates", "learning_rate")

    def record_training(self, logged: dict[str, Any]) -> None:
        """Add the ``train/...`` values of SB3's logger (``logger.name_to_value``) to the running means of the
        next point.

        :param logged: the logger's latest values by key
        """
        for key, value in logged.items():
            name = key.removeprefix("train/")
            if name == key or name in self.NOT_DIAGNOSTICS or not isinstance(value, int | float):
                continue
            self._train_sums[name] = self._train_sums.get(name, 0.0) + float(value)
            self._train_counts[name] = self._train_counts.get(name, 0) + 1

    def evaluate(self, model: Any, timesteps: int, episodes: int | None = None) -> list[float]:
        index = len([point for point in self.points if point["timesteps"] < timesteps])
        start = time.perf_counter()
        env = self.make_env(self.spec.seed + 1000 + index)
        try:
            returns = _evaluate(model, env, self.spec.eval_episodes if episodes is None else episodes)
        finally:
            env.close()
        self.evaluation_seconds += time.perf_counter() - start
        self.add(timesteps, returns)
        return returns

    def _write(self) -> None:
        temporary = self.path.with_suffix(".json.tmp")
        temporary.write_text(json.dumps(self.points, indent=1))
        temporary.replace(self.path)  # atomic: a kill never leaves half a curve

    def callback(self) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        curve = self

        class _Evaluate(BaseCallback):
            def _on_step(self) -> bool:
                # The values of the last train() call (SB3 calls it between env steps).
                curve.record_training(self.model.logger.name_to_value)
                step = int(self.model.num_timesteps)
                freq = curve.spec.eval_freq
                done = {point["timesteps"] for point in curve.points}
                if freq > 0 and step % freq == 0 and step < curve.spec.steps and step not in done:
                    curve.evaluate(self.model, step)
                return True

        return _Evaluate()


class LoopProfile:
    """Where a run's time goes, in seconds: collecting (env steps with rendering, the policy's action, the replay
    buffer; the learning-curve evaluations happen inside it) and the gradient steps (``train()`` calls, with the
    checkpoint writes between rollouts)."""

    def __init__(self) -> None:
        self.seconds = {"collecting": 0.0, "updates_and_checkpoints": 0.0}
        self._mark = time.perf_counter()
        self._evaluating = 0.0

    def callback(self) -> Any:
        from stable_baselines3.common.callbacks import BaseCallback

        profile = self

        class _Profile(BaseCallback):
            def _on_training_start(self) -> None:
                profile._mark = time.perf_counter()

            def _on_rollout_start(self) -> None:
                now = time.perf_counter()
                profile.seconds["updates_and_checkpoints"] += now - profile._mark
                profile._mark = now

            def _on_rollout_end(self) -> None:
                now = time.perf_counter()
                profile.seconds["collecting"] += now - profile._mark
                profile._mark = now

            def _on_step(self) -> bool:
                return True

        return _Profile()


def train_run(spec: RunSpec) -> dict[str, Any]:
    """Train one run, evaluate it and write ``<folder>/result.json``; return the result. A spec with
    ``checkpoint_freq`` continues from its newest checkpoint if an earlier call was killed; one killed after
    training (its newest checkpoint is at its last step) is evaluated without training again."""
    prepare_run_process()
    import importlib

    import numpy as np
    from stable_baselines3.common.callbacks import CallbackList, EvalCallback
    from stable_baselines3.common.monitor import Monitor

    from sb3_dbc import make_dmc_env
    from sb3_dbc.analysis import InvarianceCallback
    from sb3_dbc.checkpoints import ResumableCheckpoint, complete_checkpoints, load_checkpoint

    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    eval_kwargs = {**spec.env_kwargs, **spec.eval_env_kwargs}
    env = make_dmc_env(spec.domain, spec.task, seed=spec.seed, **spec.env_kwargs)
    callbacks: list[Any] = []
    curve: CurveEvaluation | None = None
    profile = LoopProfile()
    resumed_from = None
    if spec.checkpoint_freq > 0:
        curve = CurveEvaluation(spec, lambda seed: Monitor(make_dmc_env(spec.domain, spec.task, seed=seed, **eval_kwargs)))
        checkpoints = folder / "checkpoints"
        if complete_checkpoints(checkpoints):
            # The device the run would be built on (SB3's "auto": a GPU where there is one), not where it was saved.
            model, _ = load_checkpoint(checkpoints, env, device=spec.model_kwargs.get("device", "auto"))
            resumed_from = int(model.num_timesteps)
            curve.resume_at(resumed_from)
            if resumed_from >= spec.steps:  # its checkpoint at the last step: killed after training, before its result
                print(f"{folder}: the run already finished at step {resumed_from}; not trained again, evaluated", flush=True)
        else:
            model = make_model(spec, env)
            curve.resume_at(0)
        callbacks += [curve.callback(), ResumableCheckpoint(checkpoints, spec.checkpoint_freq, keep_last=1, verbose=0)]
    else:
        model = make_model(spec, env)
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
    callbacks.append(profile.callback())
    invariance = None
    if spec.probes:
        probes = {name: np.load(path) for name, path in spec.probes.items()}
        invariance = InvarianceCallback(probes, eval_freq=spec.probe_freq or spec.steps)
        callbacks.append(invariance)
    start = time.perf_counter()
    remaining = spec.steps - int(model.num_timesteps)
    if remaining > 0:
        model.learn(total_timesteps=remaining, callback=CallbackList(callbacks), reset_num_timesteps=resumed_from is None)
    train_seconds = time.perf_counter() - start
    evaluation_start = time.perf_counter()
    if curve is not None:
        # The curve's last point; a run killed after it (resumed from its last step's checkpoint) keeps it.
        final = [point for point in curve.points if point["timesteps"] == spec.steps]
        returns = final[0]["returns"] if final else curve.evaluate(model, spec.steps, spec.final_episodes)
    else:
        final_env = Monitor(make_dmc_env(spec.domain, spec.task, seed=spec.seed + 2000, **eval_kwargs))
        returns = _evaluate(model, final_env, spec.final_episodes)
    result: dict[str, Any] = {
        "spec": asdict(spec),
        "final_return": float(statistics.mean(returns)),
        "final_returns": [float(value) for value in returns],
        "train_seconds": train_seconds,
        "env_steps": spec.steps * int(spec.env_kwargs.get("action_repeat", 2)),
    }
    if curve is not None:
        evaluation_seconds = time.perf_counter() - evaluation_start
        result["curve"] = curve.points
        result["resumed_from"] = resumed_from
        # This segment's (since the last resume): acting = collecting without the curve's evaluations.
        seconds = dict(profile.seconds)
        seconds["evaluations"] = max(0.0, curve.evaluation_seconds - evaluation_seconds)  # before the final one
        seconds["acting"] = seconds.pop("collecting") - seconds["evaluations"]
        result["loop_seconds"] = {**seconds, "final_evaluation": evaluation_seconds}
    if spec.zero_shot:
        result["zero_shot"] = {}
        for name, overrides in spec.zero_shot.items():
            zero_shot_env = Monitor(
                make_dmc_env(spec.domain, spec.task, seed=spec.seed + 4000, **{**spec.env_kwargs, **overrides})
            )
            returns = _evaluate(model, zero_shot_env, spec.final_episodes)
            result["zero_shot"][name] = {"final_return": float(statistics.mean(returns)), "final_returns": returns}
    if invariance is not None:
        result["invariance_curve"] = invariance.curve
    if spec.analysis:
        analyse: Callable[[Any, RunSpec], dict[str, Any]] = getattr(
            importlib.import_module(spec.analysis_module), spec.analysis
        )
        result["analysis"] = analyse(model, spec)
    # What a resumed run must have reached like an uninterrupted one (compared by the Ray fault-tolerance tests).
    result["counters"] = {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(getattr(model, "_n_updates", 0)),
        "buffer_size": int(model.replay_buffer.size()) if getattr(model, "replay_buffer", None) is not None else 0,
    }
    # With checkpoints: the run time of every segment that counted (the work redone after a kill counts once).
    result["seconds"] = curve.seconds() if curve is not None else time.perf_counter() - start
    model.save(folder / "model.zip")
    (folder / "result.json").write_text(json.dumps(result, indent=2))
    if spec.checkpoint_freq > 0:
        shutil.rmtree(folder / "checkpoints", ignore_errors=True)  # hundreds of MB each; the run is complete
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


#: The file in a run's folder that the process training it holds locked.
LOCK_FILE = ".training.lock"


class RunFolderBusy(RuntimeError):
    """Another process holds a run folder's lock (:func:`lock_run_folder`): it is training that run.

    :param folder: the run's folder.
    :param holder: who holds the lock, as its lock file says (``"pid 123 on host"``).
    """

    def __init__(self, folder: str | Path, holder: str) -> None:
        super().__init__(
            f"{folder} is being trained by another process ({holder}): stop it or let it finish before training this "
            "run again (two trainers would write over each other's checkpoints and learning curve)"
        )
        self.folder, self.holder = str(folder), holder

    def __reduce__(self) -> tuple[type, tuple[str, str]]:  # picklable across processes despite its own arguments
        return type(self), (self.folder, self.holder)


@dataclass(frozen=True)
class LeftToAnotherProcess:
    """What a local sweep's worker returns for a run that another process is training (:func:`run_locked`).

    :param folder: the run's folder.
    :param holder: who holds its lock (``"pid 123 on host"``).
    """

    folder: str
    holder: str


def lock_run_folder(folder: str | Path) -> Any:
    """Lock ``folder`` for this process's training (an exclusive ``flock`` on ``<folder>/.training.lock``, which the
    kernel releases when the process ends, however it ends). Without ``fcntl`` (Windows) nothing is locked.

    :return: the open lock file: keep it open while training, then :func:`unlock_run_folder`.
    :raises RunFolderBusy: if another process holds the lock (the message names the folder and that process).
    """
    try:
        import fcntl
    except ImportError:  # Windows
        return None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    handle = open(folder / LOCK_FILE, "a+")  # noqa: SIM115 (held open for the whole run)
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        handle.seek(0)
        holder = handle.read().strip() or "a process"
        handle.close()
        raise RunFolderBusy(folder, holder) from None
    handle.seek(0)
    handle.truncate()
    handle.write(f"pid {os.getpid()} on {platform.node()}")
    handle.flush()
    return handle


def unlock_run_folder(handle: Any) -> None:
    """Release a lock of :func:`lock_run_folder` and remove its file."""
    if handle is None:
        return
    Path(handle.name).unlink(missing_ok=True)
    handle.close()


def run_locked(run: Callable[[Any], dict[str, Any]], spec: Any) -> dict[str, Any] | LeftToAnotherProcess:
    """``run(spec)`` holding the lock of the spec's folder (:func:`lock_run_folder`), as the local sweep's workers
    call it. A run that another process is training (a second sweep over the same grid, or a worker left over from a
    killed sweep) is left to it: the result is :class:`LeftToAnotherProcess` instead of a second trainer writing into
    the run's folder. A run that another process finished since the sweep started is not trained again: its stored
    result is returned."""
    try:
        handle = lock_run_folder(spec.folder)
    except RunFolderBusy as busy:
        return LeftToAnotherProcess(busy.folder, busy.holder)
    try:
        stored = load_result(spec)
        return stored if stored is not None else run(spec)
    finally:
        unlock_run_folder(handle)


def exit_with_the_sweep(sweep_pid: int, interval: float = 2.0) -> None:
    """The local sweep's worker initializer: end this worker once the sweep process that started it is gone (killed,
    or its terminal closed). A spawned worker outlives a killed parent and would go on training; a new sweep would
    then train the same run beside it. The run's newest checkpoint stays, and the next sweep resumes from it."""
    import threading

    def watch() -> None:
        while os.getppid() == sweep_pid:
            time.sleep(interval)
        print(f"sweep process {sweep_pid} is gone: this worker stops (the run resumes from its checkpoint)", flush=True)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-the-sweep", daemon=True).start()


def run_sweep(
    specs: Sequence[Any],
    workers: int,
    report: Callable[[dict[str, Any]], str],
    run: Callable[[Any], dict[str, Any]] = train_run,
    threads: int = 1,
    ray: RayOptions | None = None,
) -> list[dict[str, Any]]:
    """
    Train every spec that has no result yet, ``workers`` at a time, printing ``report(result)`` as runs finish.

    Locally (the default) each run gets a spawned process of this machine; with ``ray`` each run is a Ray task
    (:mod:`sb3_dbc.experiments.ray_backend`: a local Ray instance or a cluster, resources per run, a run whose worker
    died retried, from its newest checkpoint when it writes them). Either way the run's ``result.json`` is the record:
    a grid run partly one way and partly the other merges.

    :param specs: the runs: :class:`RunSpec` objects, or another spec class that ``run`` trains (see
        :func:`load_result`; ``benchmarks/state_distractors.py`` and ``driving.py`` have their own).
    :param workers: runs at once, each in its own spawned process.
    :param report: one line about a result, printed for stored and new results.
    :param run: what trains one spec in a worker and writes its ``result.json`` (a picklable, module-level
        function): :func:`train_run`.
    :param threads: torch threads in each worker (1: two workers fill a 2-core machine); ignored with ``ray``,
        whose ``cpus_per_run`` sets them.
    :param ray: run on Ray with these options instead of local processes (``workers`` is then ignored: use
        ``ray.max_concurrent``).
    :return: the results in the order of ``specs``. Locally, a run that another process is training (a second sweep
        over the same grid: several sweeps share a grid, each training the runs no other holds) is left to it and
        missing here unless it finished before this sweep ended; the sweep prints which runs it left.
    :raises RuntimeError: with ``ray``, after every other run finished: the runs that failed.
    """
    workers = check_int("workers", workers, minimum=1)
    os.environ[THREADS_VARIABLE] = str(check_int("threads", threads, minimum=1))  # the spawned workers inherit it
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
    if todo and ray is not None:
        where = ray.address or "a local Ray instance"
        print(f"{len(todo)} runs to train ({len(results)} stored) on {where}, {ray.cpus_per_run} CPUs per run", flush=True)

        def finished(spec: Any, result: dict[str, Any]) -> None:
            results[spec.folder] = result
            elapsed = (time.perf_counter() - start) / 60
            print(f"[{elapsed:5.1f} min] {report(result)} ({result['seconds'] / 60:.1f} min)", flush=True)

        failures = run_on_ray(todo, run, ray, finished, THREADS_VARIABLE, load_result)
        if failures:
            lines = "; ".join(f"{spec.folder}: {str(error).strip().splitlines()[-1]}" for spec, error in failures)
            raise RuntimeError(f"{len(failures)} of {len(todo)} runs failed (rerun the sweep to retry them): {lines}")
    elif todo:
        print(f"{len(todo)} runs to train ({len(results)} stored), {workers} workers", flush=True)
        # spawn: each worker gets its own fresh MuJoCo/EGL and torch state (fork would copy the parent's).
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(
            max_workers=workers, mp_context=context, initializer=exit_with_the_sweep, initargs=(os.getpid(),)
        ) as pool:
            futures = {pool.submit(run_locked, run, spec): spec for spec in todo}
            left: list[Any] = []
            for future in as_completed(futures):
                result = future.result()
                elapsed = (time.perf_counter() - start) / 60
                if isinstance(result, LeftToAnotherProcess):
                    left.append(futures[future])
                    print(f"[{elapsed:5.1f} min] [busy] {result.folder}: trained by {result.holder}, left to it", flush=True)
                    continue
                results[futures[future].folder] = result
                print(f"[{elapsed:5.1f} min] {report(result)} ({result['seconds'] / 60:.1f} min)", flush=True)
        for spec in left:  # finished by their process in the meantime?
            stored = load_result(spec)
            if stored is not None:
                results[spec.folder] = stored
                print(f"[stored] {report(stored)} (by another process)", flush=True)
        unfinished = [spec.folder for spec in left if spec.folder not in results]
        if unfinished:
            print(f"{len(unfinished)} runs left to the processes training them: {', '.join(unfinished)}", flush=True)
        todo = [spec for spec in todo if spec not in left]
    print(f"sweep wall time: {(time.perf_counter() - start) / 60:.1f} min for {len(todo)} new runs", flush=True)
    return [results[spec.folder] for spec in specs if spec.folder in results]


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
