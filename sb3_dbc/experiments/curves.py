"""What a run measures while it trains: its resumable learning curve (:class:`CurveEvaluation`) and where its time
goes (:class:`LoopProfile`), both as SB3 callbacks."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any


def evaluate_returns(model: Any, env: Any, episodes: int) -> list[float]:
    """The returns of ``episodes`` deterministic episodes of ``model`` on ``env``."""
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

    Built by :func:`~sb3_dbc.experiments.pixel_run.train_run` for specs with ``checkpoint_freq``; :meth:`callback`
    gives the SB3 callback.

    :param spec: the run, a :class:`~sb3_dbc.experiments.pixel_run.RunSpec` (``eval_freq``, ``eval_episodes``,
        ``seed``, ``steps``, the env settings, ``folder``).
    :param make_env: ``make_env(seed)``: a Monitor-wrapped evaluation env.
    """

    def __init__(self, spec: Any, make_env: Callable[[int], Any]) -> None:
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
            returns = evaluate_returns(model, env, self.spec.eval_episodes if episodes is None else episodes)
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
