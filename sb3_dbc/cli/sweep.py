"""``sb3-dbc sweep SWEEP.yml``: seeds x methods x env ids x a hyperparameter grid, each cell one ``sb3-dbc train`` run,
as Ray tasks (a local Ray sized to the machine by default, or a cluster with ``--address``).

A sweep file (``zoo_configs/sweeps/smoke.yml`` is an example)::

    methods:                    # required: a run folder per method (use the algo's name unless two share an algo)
      dbcsac:
        algo: dbcsac            # default: the method's name
        config: ../dbcsac.yml   # optional: a zoo config (relative to this file), its entry for each env id
        hyperparams: {batch_size: 16}   # optional: over the config entry (the whole entry without a config)
    envs:                       # required: env id -> env_kwargs (over the config entry's, key by key)
      sb3_dbc/cartpole-swingup-v0: {image_size: 32, action_repeat: 8}
    seeds: [0, 1]               # required
    n_timesteps: 400            # optional: agent steps per run (default: the entry's)
    grid:                       # optional: hyperparameter -> values; every combination is a grid point
      learning_rate: [0.001, 0.0003]
    eval_freq: 200              # optional: agent steps between evaluations (default 0: none)
    eval_episodes: 2            # optional (default 5)

Each run is ``sb3-dbc train`` (rl_zoo3 with :class:`~sb3_dbc.zoo.DBCExperimentManager`) in the layout of ``train``:
``<output>/<grid point>/<method>/<env folder>_<seed + 1>``, so ``sb3-dbc plot -f <output>/<grid point>`` draws the
methods over seeds and ``sb3-dbc enjoy -f <output>/<grid point> --algo <algo> --exp-id <seed + 1>`` replays one.
A run that finished writes ``result.json`` into its folder and is never run again; with ``--checkpoint-freq`` a run
whose worker died continues from its newest checkpoint (``sb3-dbc train --resume``), else it starts again. A run
whose worker died after training, before its ``result.json`` (its final model reached ``n_timesteps``, with the same
config entry), is not trained again: its ``result.json`` is written from what it saved.
"""

from __future__ import annotations

import argparse
import copy
import functools
import inspect
import itertools
import json
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sb3_dbc.cli.commands import (
    PROG,
    CLIError,
    _register,
    check_algo,
    check_config_entry,
    check_env_id,
    load_yaml,
    train_command,
)
from sb3_dbc.common.checks import close_match_hint
from sb3_dbc.experiments.benchmark_cli import add_ray_arguments, ray_options
from sb3_dbc.experiments.pixel_run import THREADS_VARIABLE, prepare_run_process
from sb3_dbc.experiments.pool import run_sweep
from sb3_dbc.experiments.ray_backend import ATTEMPTS_FILE, import_ray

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
#: The sweep's own config entry, written into each run folder (``train -conf`` reads it; ``--resume`` again).
CONFIG_FILE = "sweep_config.yml"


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


# ----------------------------------------------------------------------------------------------------------------
# One run (in a Ray worker)
# ----------------------------------------------------------------------------------------------------------------

#: What the last run of this process reached (set by the manager's ``learn``; read by :func:`train_zoo_run`).
_LAST_RUN: dict[str, Any] = {}


def _sweep_manager(folder: Path) -> type:
    """:class:`~sb3_dbc.zoo.DBCExperimentManager` writing into ``folder`` (not ``<env>_<next id>``) and noting
    the trained model's counters."""
    from sb3_dbc.zoo import DBCExperimentManager

    class SweepRunManager(DBCExperimentManager):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            if self.resume_run is None:
                self.save_path = str(folder)
                self.params_path = f"{self.save_path}/{self.env_name}"

        def learn(self, model: Any) -> None:
            super().learn(model)
            buffer = getattr(model, "replay_buffer", None)
            _LAST_RUN.update(
                num_timesteps=int(model.num_timesteps),
                n_updates=int(getattr(model, "_n_updates", 0)),
                buffer_size=int(buffer.size()) if buffer is not None else 0,
            )

    return SweepRunManager


def _clear_folder(folder: Path) -> None:
    """Empty a run folder for a fresh start (a killed attempt's files), keeping the record of attempts."""
    if not folder.is_dir():
        return
    for path in folder.iterdir():
        if path.name != ATTEMPTS_FILE:
            shutil.rmtree(path) if path.is_dir() and not path.is_symlink() else path.unlink()


def _trained_before(spec: ZooRunSpec, folder: Path) -> dict[str, int] | None:
    """The counters of the final model in ``folder`` if an earlier attempt trained this cell, with the same config
    entry, to its ``n_timesteps`` (its worker died after training, before writing ``result.json``), else ``None``.

    :param spec: the cell.
    :param folder: its run folder.
    :return: ``num_timesteps`` and ``n_updates`` (from the model zip, nothing unpickled), and ``buffer_size`` when
        the run wrote a checkpoint at its last step.
    """
    from sb3_dbc.checkpoints import complete_checkpoints, saved_counters
    from sb3_dbc.checkpoints.layout import read_manifest
    from sb3_dbc.zoo_logs import env_folder_name

    config = folder / CONFIG_FILE
    expected = yaml.safe_load(yaml.safe_dump({spec.env_id: spec.hyperparams}, sort_keys=False))
    if not config.is_file() or yaml.safe_load(config.read_text()) != expected:
        return None
    saved = saved_counters(folder / f"{env_folder_name(spec.env_id)}.zip")  # rl_zoo3's final model
    if saved is None or saved["num_timesteps"] < spec.hyperparams["n_timesteps"]:
        return None  # not there, or saved by a run stopped early (rl_zoo3 saves on Ctrl-C too)
    counters = {"num_timesteps": saved["num_timesteps"], "n_updates": saved["n_updates"]}
    for step, path in complete_checkpoints(folder / "checkpoints"):
        if step == saved["num_timesteps"]:
            counters["buffer_size"] = read_manifest(path)["replay_transitions"] // saved["n_envs"]
    return counters


def train_zoo_run(spec: ZooRunSpec, checkpoint_freq: int = 0, device: str = "auto") -> dict[str, Any]:
    """
    Train one cell with ``sb3-dbc train``'s code path and write ``<folder>/result.json``; return the result.

    :param spec: the cell.
    :param checkpoint_freq: ``train --checkpoint-freq`` (0: none). With checkpoints, a folder holding a complete
        one (an attempt that was killed) continues from it (``train --resume``); otherwise the folder starts afresh.
        Either way a folder whose run already finished (its final model reached ``n_timesteps``) is not trained
        again: only its ``result.json`` is written.
    :param device: ``train --device``.
    """
    from sb3_dbc.checkpoints import complete_checkpoints

    prepare_run_process()
    threads = int(os.environ.get(THREADS_VARIABLE, "1"))
    folder = Path(spec.folder)
    start = time.perf_counter()
    resumed_from = None
    trained_before = _trained_before(spec, folder)
    if trained_before is not None:
        print(
            f"{folder}: the run already finished at step {trained_before['num_timesteps']} (its n_timesteps: "
            f"{spec.hyperparams['n_timesteps']}); not trained again, only its result.json is written",
            flush=True,
        )
        counters = trained_before
    else:
        complete = complete_checkpoints(folder / "checkpoints") if checkpoint_freq > 0 else []
        if complete:
            resumed_from = complete[-1][0]
            argv = ["--resume", str(folder), "--device", device, "--num-threads", str(threads)]
        else:
            _clear_folder(folder)
            folder.mkdir(parents=True, exist_ok=True)
            (folder / CONFIG_FILE).write_text(yaml.safe_dump({spec.env_id: spec.hyperparams}, sort_keys=False))
            argv = [
                "--algo", spec.algo, "--env", spec.env_id, "-conf", str(folder / CONFIG_FILE), "--seed", str(spec.seed),
                "-f", str(folder.parents[1]), "--eval-freq", str(spec.eval_freq), "--eval-episodes",
                str(spec.eval_episodes), "--device", device, "--num-threads", str(threads), "--verbose", "0",
            ]  # fmt: skip
            if checkpoint_freq > 0:
                argv += ["--checkpoint-freq", str(checkpoint_freq), "--keep-checkpoints", "1"]
        _LAST_RUN.clear()
        train_command(argv, manager_base=_sweep_manager(folder))
        counters = dict(_LAST_RUN)
    result: dict[str, Any] = {
        "spec": asdict(spec),
        "seconds": time.perf_counter() - start,
        "resumed_from": resumed_from,
        "counters": counters,
        "final_return": None,
    }
    if trained_before is not None:
        result["trained_before"] = True  # its seconds are this call's, not the training's
    evaluations = folder / "evaluations.npz"
    if evaluations.is_file():
        import numpy as np

        with np.load(evaluations) as saved:
            if len(saved["results"]):
                result["final_return"] = float(np.mean(saved["results"][-1]))
    (folder / "result.json").write_text(json.dumps(result, indent=2))
    return result


def report(result: dict[str, Any]) -> str:
    """One line about a finished cell."""
    spec = result["spec"]
    final = "no evaluation" if result.get("final_return") is None else f"return {result['final_return']:.1f}"
    resumed = f", resumed at step {result['resumed_from']}" if result.get("resumed_from") else ""
    if result.get("trained_before"):
        resumed = ", trained by an earlier attempt (not trained again)"
    return f"{spec['grid_point']} {spec['method']} {spec['env_id']} seed {spec['seed']}: {final}{resumed}"


# ----------------------------------------------------------------------------------------------------------------
# Command
# ----------------------------------------------------------------------------------------------------------------


def sweep_command(argv: Sequence[str]) -> int:
    """``sb3-dbc sweep SWEEP.yml``: check the sweep file, then run its cells on Ray; a rerun resumes the grid."""
    parser = argparse.ArgumentParser(
        prog=f"{PROG} sweep",
        description="Run a grid of sb3-dbc train runs (seeds x methods x env ids x hyperparameters) as Ray tasks, "
        "on this machine or a cluster. Finished runs are skipped, so rerunning the command resumes the grid.",
        epilog="The sweep file's format: python -c 'import sb3_dbc.cli.sweep as s; print(s.__doc__)'; docs/sweeps.md.",
    )
    parser.add_argument("sweep_file", metavar="SWEEP.yml", help="the sweep file (e.g. zoo_configs/sweeps/smoke.yml)")
    parser.add_argument("--output", default=None, help="run folders (default: sweeps/<the sweep file's name>)")
    parser.add_argument("--checkpoint-freq", type=int, default=0, help="agent steps between resumable checkpoints (0: none)")
    parser.add_argument("--device", default=None, help="train --device (default: cuda with --gpus-per-run > 0, else cpu)")
    add_ray_arguments(parser)
    # --address is the command's name for the benchmarks' --ray ADDRESS: Ray is this command's only backend.
    parser.add_argument("--address", default=None, help="a Ray cluster: 'auto', 'HOST:6379' or 'ray://HOST:10001' "
                        "(default: a local Ray instance sized to this machine)")  # fmt: skip
    args = parser.parse_args(list(argv))
    if args.ray is not None:
        raise CLIError("--ray is the benchmark scripts' flag; sb3-dbc sweep always runs on Ray (use --address)")
    if args.checkpoint_freq < 0:
        raise CLIError(f"--checkpoint-freq must be an integer >= 0 (0: no checkpoints), got {args.checkpoint_freq}")
    output = Path(args.output or Path("sweeps") / Path(args.sweep_file).stem)
    specs = load_sweep(args.sweep_file, output)
    args.ray = args.address or "local"
    try:
        options = ray_options(args)
    except ValueError as error:
        raise CLIError(str(error)) from error
    try:
        import_ray()
    except ImportError as error:
        raise CLIError(str(error).splitlines()[0]) from error
    device = args.device or ("cuda" if options.gpus_per_run > 0 else "cpu")
    run = functools.partial(train_zoo_run, checkpoint_freq=args.checkpoint_freq, device=device)
    points = sorted({spec.grid_point for spec in specs})
    print(f"{len(specs)} runs in {output} ({len(points)} grid points x methods x env ids x seeds)", flush=True)
    try:
        run_sweep(specs, 1, report, run=run, ray=options)
    except RuntimeError as error:
        raise CLIError(str(error)) from error
    except ValueError as error:  # a stored run with other settings
        raise CLIError(str(error).splitlines()[0]) from error
    print(f"plot: {PROG} plot -f {output / points[0]} --env {' '.join(sorted({spec.env_id for spec in specs}))}")
    return 0
