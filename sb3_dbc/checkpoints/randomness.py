"""The random states of a run: saved with a checkpoint and put back on resume, and the resumed run's fresh episode."""

from __future__ import annotations

import random
import types
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

__all__ = ["episode_seed", "random_states", "restore_random_states", "start_fresh_episode"]

_RNG_SEARCH_DEPTH = 8
# Attributes holding these are not searched for random generators: they hold no state of an env instance.
_NOT_SEARCHED = (type, types.ModuleType, types.FunctionType, types.MethodType, types.BuiltinFunctionType)


def _generator_state(value: Any) -> Any:
    if isinstance(value, np.random.Generator):
        return ("generator", value.bit_generator.state)
    if isinstance(value, np.random.RandomState):
        return ("random_state", value.get_state())
    return None


def _set_generator_state(value: Any, saved: tuple[str, Any]) -> bool:
    kind, state = saved
    if kind == "generator" and isinstance(value, np.random.Generator):
        value.bit_generator.state = state
        return True
    if kind == "random_state" and isinstance(value, np.random.RandomState):
        value.set_state(state)
        return True
    return False


def _env_roots(env: VecEnv) -> dict[str, Any]:
    """The objects to search for generators: each sub-env of a DummyVecEnv (under VecEnv wrappers), and the VecEnv."""
    roots: dict[str, Any] = {"vec_env": env}
    inner: Any = env
    while isinstance(inner, VecEnvWrapper):
        inner = inner.venv
    if isinstance(inner, DummyVecEnv):
        roots.update({f"env{i}": sub_env for i, sub_env in enumerate(inner.envs)})
    return roots


def _walk_generators(root: Any) -> dict[str, Any]:
    """``{dotted path: generator}`` for the numpy generators reachable from ``root`` through object attributes
    (wrapper chains, distractor sources, dm-control tasks), ``_RNG_SEARCH_DEPTH`` levels deep.

    Every object with attributes of its own is searched, whatever package defines it (an env family needs no entry
    here); classes, modules and functions are not. Dict values are checked, lists and arrays are not searched.
    """
    found: dict[str, Any] = {}
    seen: set[int] = set()

    def visit(obj: Any, path: str, depth: int) -> None:
        if id(obj) in seen or depth > _RNG_SEARCH_DEPTH:
            return
        seen.add(id(obj))
        # Create the lazily made generators, so that a fresh env has them to restore into.
        if isinstance(obj, gym.Space):
            obj.np_random  # noqa: B018
        elif isinstance(obj, gym.Env) and not isinstance(obj, gym.Wrapper):  # a wrapper has no generator of its own
            # Gymnasium's own property: an env may override np_random (shimmy's dm-control env returns the task's
            # RandomState), and its `_np_random` would then exist only after a seeded reset: in the saved env, not
            # yet in the fresh one being resumed.
            gym.Env.np_random.fget(obj)  # type: ignore[attr-defined]
        try:
            attributes = vars(obj)
        except TypeError:
            return
        for name, value in sorted(attributes.items()):
            where = f"{path}.{name}" if path else name
            if _generator_state(value) is not None:
                found[where] = value
            elif isinstance(value, dict):
                for key, item in value.items():
                    if isinstance(key, str) and _generator_state(item) is not None:
                        found[f"{where}[{key}]"] = item
            elif hasattr(value, "__dict__") and not isinstance(value, _NOT_SEARCHED):
                visit(value, where, depth + 1)

    visit(root, "", 0)
    return found


def _env_generators(env: VecEnv | None) -> dict[str, Any]:
    if env is None:
        return {}
    found: dict[str, Any] = {}
    for root_name, root in _env_roots(env).items():
        found.update({f"{root_name}.{path}": gen for path, gen in _walk_generators(root).items()})
    return found


def _aliases(generators: dict[str, Any]) -> dict[str, str]:
    """``{path: first path}`` for each path that reaches a generator already reached by an earlier path (a wrapper
    and its distractor source hold the same generator, say)."""
    first_path: dict[int, str] = {}
    aliases = {}
    for path, generator in generators.items():
        first = first_path.setdefault(id(generator), path)
        if first != path:
            aliases[path] = first
    return aliases


def random_states(model: BaseAlgorithm) -> dict[str, Any]:
    """The random states a run draws from: torch (and CUDA), numpy's global generator, Python's ``random``, the
    model's action space, and the generators reachable in the model's env (:func:`_walk_generators`; under
    ``"env_aliases"``, which of their paths reach one generator)."""
    generators = _env_generators(model.get_env())
    states: dict[str, Any] = {
        "torch": th.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
        "env": {path: _generator_state(gen) for path, gen in generators.items()},
        "env_aliases": _aliases(generators),
    }
    if th.cuda.is_available() and th.cuda.is_initialized():
        states["cuda"] = th.cuda.get_rng_state_all()
    return states


def restore_random_states(model: BaseAlgorithm, states: dict[str, Any]) -> list[str]:
    """Set the random states saved by :func:`random_states`; return the env generators not found in this env.

    A generator the saved env reached by several paths counts as found when this env has it at one of them: a
    distractor source gets its wrapper's generator only at the first reset, so a new env has it at the wrapper's
    path alone."""
    generators = _env_generators(model.get_env())
    not_found = []
    for path, saved in states["env"].items():
        if path not in generators or not _set_generator_state(generators[path], saved):
            not_found.append(path)
    # A checkpoint written before "env_aliases" was saved has none: each of its paths is a generator of its own.
    aliases = states.get("env_aliases", {})
    found = {aliases.get(path, path) for path in states["env"] if path not in not_found}
    missing = [path for path in not_found if aliases.get(path, path) not in found]
    model.action_space.np_random.bit_generator.state = states["action_space"]
    th.set_rng_state(states["torch"])
    if "cuda" in states and th.cuda.is_available():
        th.cuda.set_rng_state_all(states["cuda"])
    np.random.set_state(states["numpy"])
    random.setstate(states["python"])
    return missing


def episode_seed(model: BaseAlgorithm) -> int:
    """The seed of the fresh episode a run resumed at this step starts with: a function of the model's seed and
    ``num_timesteps`` only, so the resumed run is deterministic."""
    entropy = [0 if model.seed is None else int(model.seed) % 2**32, int(model.num_timesteps)]
    return int(np.random.SeedSequence(entropy).generate_state(1)[0] % 2**31)


def start_fresh_episode(model: BaseAlgorithm, seed: int) -> None:
    """End the episode in progress and start a fresh one, as a resumed run does: reset the env with ``seed``
    (sub-env ``i`` gets ``seed + i``) and set SB3's ``_last_obs`` (and ``_last_original_obs`` under
    ``VecNormalize``) to its observation.

    The transition before the reset stays in the replay buffer as it was, not marked terminal. Called from a
    callback's ``_on_rollout_start`` at step ``N`` of an uninterrupted run, it makes that run the reference a run
    resumed from step ``N`` continues exactly.

    :param model: the algorithm (its env is reset)
    :param seed: the reset seed (:func:`episode_seed`)
    """
    env = model.get_env()
    if env is None:
        raise ValueError("start_fresh_episode needs a model with an env: pass env= when loading it")
    env.seed(int(seed))
    model._last_obs = env.reset()  # type: ignore[assignment]
    model._last_episode_starts = np.ones((env.num_envs,), dtype=bool)
    vec_normalize = model.get_vec_normalize_env()
    if vec_normalize is not None:
        model._last_original_obs = vec_normalize.get_original_obs()
    if model.action_noise is not None:
        model.action_noise.reset()
