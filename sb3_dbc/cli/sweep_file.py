"""The sweep file of ``sb3-dbc sweep`` (its format: :mod:`sb3_dbc.cli.sweep`): read and checked whole before any run
starts, into one :class:`ZooRunSpec` per cell."""

from __future__ import annotations

import copy
import inspect
import itertools
import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from sb3_dbc.cli.commands import CLIError, _register, check_algo, check_config_entry, check_env_id, load_yaml
from sb3_dbc.common.checks import close_match_hint

#: The keys of a sweep file, and of one of its methods.
SWEEP_KEYS = ("methods", "envs", "seeds", "n_timesteps", "grid", "eval_freq", "eval_episodes")
METHOD_KEYS = ("algo", "config", "hyperparams")
#: Entry keys rl_zoo3's experiment manager reads itself (the others go to the algorithm's constructor).
ZOO_KEYS = frozenset(
    {"n_envs", "n_timesteps", "normalize", "normalize_kwargs", "env_wrapper", "vec_env_wrapper", "callback"}
    | {"frame_stack", "monitor_kwargs", "env_kwargs", "eval_env_kwargs", "noise_type", "noise_std", "policy"}
)
#: The grid point's name when the sweep file has no grid.
NO_GRID = "base"


@dataclass(frozen=True)
class ZooRunSpec:
    """
    One cell of a sweep: one ``sb3-dbc train`` run.

    :param method: the sweep file's method name (the run's folder under its grid point).
    :param algo: the rl_zoo3 algorithm name.
    :param env_id: the Gymnasium id.
    :param seed: ``train --seed``.
    :param folder: the run folder (``<output>/<grid point>/<method>/<env folder>_<seed + 1>``).
    :param hyperparams: the run's whole config entry (config file, method, grid point, ``env_kwargs``, budget).
    :param eval_freq: ``train --eval-freq`` (agent steps; 0: no evaluation).
    :param eval_episodes: ``train --eval-episodes``.
    :param grid_point: the grid point's name.
    """

    method: str
    algo: str
    env_id: str
    seed: int
    folder: str
    hyperparams: dict[str, Any] = field(default_factory=dict)
    eval_freq: int = 0
    eval_episodes: int = 5
    grid_point: str = NO_GRID


def _fail(path: Path, message: str) -> CLIError:
    return CLIError(f"sweep file {path}: {message}")


def _check_keys(path: Path, where: str, value: Any, accepted: Sequence[str]) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise _fail(path, f"{where} must be a mapping, got {type(value).__name__}: {value!r}")
    for key in value:
        if key not in accepted:
            raise _fail(
                path, f"unknown key {where + '.' if where != 'top level' else ''}{key!r}; accepted: {', '.join(accepted)}"
            )
    return value


def accepted_hyperparameters(algo_class: type) -> set[str] | None:
    """The keyword arguments ``algo_class(...)`` takes, following ``**kwargs`` up its bases (``None``: any)."""
    names: set[str] = set()
    for klass in algo_class.__mro__:
        if "__init__" not in klass.__dict__:
            continue
        parameters = inspect.signature(klass.__dict__["__init__"]).parameters.values()
        names |= {p.name for p in parameters if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD) and p.name != "self"}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            return names
    return None


def accepted_env_kwargs(env_id: str) -> list[str] | None:
    """The keyword arguments ``gym.make(env_id, ...)`` takes: its entry point's, the fields of
    :class:`~sb3_dbc.envs.distractor_registry.DistractorSpec` for the package's builders (which hand their
    ``**distractor_options`` to :func:`~sb3_dbc.envs.distractor_registry.distractor_spec`), and ``gym.make``'s own.

    :param env_id: a registered Gymnasium id.
    :return: the names, sorted; ``None`` if any name may be accepted (an entry point of another package taking
        ``**kwargs``, or one that cannot be inspected).
    """
    import gymnasium as gym

    from sb3_dbc.envs.distractor_registry import DISTRACTOR_ARGUMENTS
    from sb3_dbc.zoo.setup_checks import entry_point_parameters

    resolved = entry_point_parameters(gym.spec(env_id).entry_point)
    if resolved is None:
        return None
    entry_point, parameters = resolved
    keyword = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    names = {p.name for p in parameters if p.kind in keyword}
    if any(p.kind == p.VAR_KEYWORD for p in parameters):
        if not getattr(entry_point, "__module__", "").startswith("sb3_dbc."):
            return None
        names |= set(DISTRACTOR_ARGUMENTS)
    names |= {p.name for p in inspect.signature(gym.make).parameters.values() if p.kind in keyword and p.name != "id"}
    return sorted(names)


def _check_env_kwargs(path: Path, env_id: str, layers: list[tuple[str, Any]], run: Path, n_seeds: int) -> None:
    """Refuse an env keyword argument that the env of ``env_id`` does not take, naming where it is set and the run.

    :param path: the sweep file.
    :param env_id: the runs' env id.
    :param layers: ``(where, env kwargs)`` from the highest priority to the lowest (the sweep file's ``envs``, the
        grid, the method's hyperparams, its config entry).
    :param run: the folder of the first run with these env kwargs.
    :param n_seeds: how many runs (seeds) share them.
    """
    for where, kwargs in layers:
        if kwargs is not None and not isinstance(kwargs, dict):
            raise _fail(path, f"{where} must be a mapping of env keyword arguments, got {kwargs!r}")
    accepted = accepted_env_kwargs(env_id)
    if accepted is None:
        return
    for where, kwargs in layers:
        for key in kwargs or {}:
            if key not in accepted:
                others = f" and its {n_seeds - 1} other seed(s)" if n_seeds > 1 else ""
                raise _fail(
                    path,
                    f"{where}.{key} (run {run}{others}): unknown env keyword argument {key!r} for {env_id}"
                    f"{close_match_hint(key, accepted)}; accepted: {', '.join(accepted)}",
                )


def _grid_points(path: Path, grid: Any) -> list[tuple[str, dict[str, Any]]]:
    if grid is None:
        return [(NO_GRID, {})]
    _check_keys(path, "grid", grid, list(grid) if isinstance(grid, dict) else [])
    if not grid:
        raise _fail(path, "grid is empty; give each hyperparameter a list of values, or leave grid out")
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise _fail(path, f"grid.{key} must be a non-empty list of values, got {values!r}")
    points = []
    for combination in itertools.product(*grid.values()):
        overrides = dict(zip(grid, combination, strict=True))
        name = ",".join(f"{key}={json.dumps(value, separators=(',', ':'))}" for key, value in overrides.items())
        points.append((name.replace("/", "_").replace(" ", ""), overrides))
    return points


def _config_entry(path: Path, method: str, config: str | None, env_id: str) -> dict[str, Any]:
    if config is None:
        return {}
    conf = (path.parent / config).resolve()
    if not conf.is_file():
        raise _fail(path, f"methods.{method}.config: {config} does not exist (resolved to {conf})")
    check_config_entry(str(conf), env_id)
    content = load_yaml(conf)
    return copy.deepcopy(content.get(env_id, content.get("default")))


def _nonnegative_int(path: Path, key: str, value: Any, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise _fail(path, f"{key} must be an integer >= {minimum}, got {value!r}")
    return value


def _read_sweep_file(path: Path) -> dict[str, Any]:
    """The sweep file's top level, its keys, methods, envs and seeds checked."""
    if not path.is_file():
        raise CLIError(f"sweep file {path} does not exist")
    content = _check_keys(path, "top level", load_yaml(path) or {}, SWEEP_KEYS)
    for key in ("methods", "envs", "seeds"):
        if not content.get(key):
            raise _fail(path, f"{key} is missing or empty; a sweep needs methods, envs and seeds")
        if key != "seeds" and not isinstance(content[key], dict):
            raise _fail(path, f"{key} must be a mapping, got {content[key]!r}")
    seeds = content["seeds"]
    if not isinstance(seeds, list) or len(set(map(str, seeds))) != len(seeds):
        raise _fail(path, f"seeds must be a list of distinct integers >= 0, got {seeds!r}")
    for seed in seeds:
        _nonnegative_int(path, "seeds", seed, 0)
    for env_id, env_kwargs in content["envs"].items():
        try:
            check_env_id(env_id)
        except CLIError as error:
            raise _fail(path, f"envs: {error}") from None
        if env_kwargs is not None and not isinstance(env_kwargs, dict):
            raise _fail(path, f"envs.{env_id} must be a mapping of env_kwargs (or empty), got {env_kwargs!r}")
    return content


def _check_hyperparameters(path: Path, method: str, algo_class: type, entry: dict, hyperparams: dict, grid: dict) -> None:
    """Refuse a hyperparameter name that ``algo_class`` does not take (nor rl_zoo3 itself), naming where it is."""
    accepted = accepted_hyperparameters(algo_class)
    if accepted is None:
        return
    for layer, where in ((grid, "grid"), (hyperparams, f"methods.{method}.hyperparams"), (entry, f"methods.{method}.config")):
        for key in layer:
            if key not in accepted and key not in ZOO_KEYS:
                raise _fail(path, f"{where}.{key}: {algo_class.__name__} takes no hyperparameter {key!r}")


def _method_specs(
    path: Path, method: str, settings: Any, content: dict[str, Any], points: list[tuple[str, dict[str, Any]]], output: Path
) -> list[ZooRunSpec]:
    """The runs of one method of the sweep file: its env ids x grid points x seeds."""
    from rl_zoo3.utils import ALGOS

    settings = _check_keys(path, f"methods.{method}", settings or {}, METHOD_KEYS)
    algo = settings.get("algo", method)
    try:
        check_algo(algo)
    except CLIError as error:
        raise _fail(path, f"methods.{method}.algo: {error}") from None
    hyperparams = settings.get("hyperparams") or {}
    if not isinstance(hyperparams, dict):
        raise _fail(path, f"methods.{method}.hyperparams must be a mapping, got {hyperparams!r}")
    eval_freq = _nonnegative_int(path, "eval_freq", content.get("eval_freq", 0), 0)
    eval_episodes = _nonnegative_int(path, "eval_episodes", content.get("eval_episodes", 5), 1)
    n_timesteps = content.get("n_timesteps")
    if n_timesteps is not None:
        _nonnegative_int(path, "n_timesteps", n_timesteps, 1)
    specs = []
    for env_id, env_kwargs in content["envs"].items():
        entry = _config_entry(path, method, settings.get("config"), env_id)
        for point, overrides in points:
            _check_hyperparameters(path, method, ALGOS[algo], entry, hyperparams, overrides)
            first_run = output / point / method / f"{env_id.replace('/', '-')}_{content['seeds'][0] + 1}"
            config = f"methods.{method}.config ({settings.get('config')}, entry {env_id!r})"
            for key in ("env_kwargs", "eval_env_kwargs"):  # the evaluation env takes the same keywords
                layers = [(f"grid.{key}", overrides.get(key)), (f"methods.{method}.hyperparams.{key}", hyperparams.get(key))]
                if key == "env_kwargs":
                    layers.insert(0, (f"envs.{env_id}", env_kwargs))
                _check_env_kwargs(
                    path, env_id, [*layers, (f"{config}.{key}", entry.get(key))], first_run, len(content["seeds"])
                )
            merged = {"policy": "CnnPolicy", **entry, **hyperparams, **overrides}
            merged_env_kwargs = {**(merged.get("env_kwargs") or {}), **(env_kwargs or {})}
            if merged_env_kwargs:
                merged["env_kwargs"] = merged_env_kwargs
            if n_timesteps is not None:
                merged["n_timesteps"] = n_timesteps
            if "n_timesteps" not in merged:
                raise _fail(path, f"methods.{method}: no n_timesteps for {env_id} (set n_timesteps in the sweep file)")
            for seed in content["seeds"]:
                folder = output / point / method / f"{env_id.replace('/', '-')}_{seed + 1}"
                specs.append(ZooRunSpec(method, algo, env_id, seed, str(folder), merged, eval_freq, eval_episodes, point))
    return specs


def load_sweep(path: str | os.PathLike, output: str | os.PathLike) -> list[ZooRunSpec]:
    """
    Read and check a sweep file; its runs, method by method, then env id, grid point and seed.

    Everything is checked before any run starts: the keys, the algorithms (rl_zoo3's ``ALGOS`` with the package's
    methods), the env ids, the config files and their entries, the grid, every hyperparameter name against the
    algorithm's constructor and every env keyword argument (``env_kwargs``, ``eval_env_kwargs``) against the env's
    (:func:`accepted_env_kwargs`): a name the method or env does not take is refused here, not an hour into the
    sweep (values are checked when each run makes its env).

    :param path: the sweep file.
    :param output: the sweep's output folder.
    :raises CLIError: one line naming the file and the bad key or value.
    """
    _register()  # the package's methods in rl_zoo3's ALGOS
    path = Path(path)
    content = _read_sweep_file(path)
    points = _grid_points(path, content.get("grid"))
    specs = []
    for method, settings in content["methods"].items():
        specs += _method_specs(path, method, settings, content, points, Path(output))
    return specs
