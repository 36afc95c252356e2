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
import functools
import json
import os
import shutil
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import yaml

from sb3_dbc.cli.commands import PROG, CLIError, train_command
from sb3_dbc.cli.sweep_file import ZooRunSpec, accepted_env_kwargs, load_sweep
from sb3_dbc.experiments.benchmark_cli import add_ray_arguments, ray_options
from sb3_dbc.experiments.pixel_run import THREADS_VARIABLE, prepare_run_process
from sb3_dbc.experiments.pool import run_sweep
from sb3_dbc.experiments.ray_backend import ATTEMPTS_FILE, import_ray

#: The sweep file's names stay importable from the command's module.
__all__ = ["ZooRunSpec", "accepted_env_kwargs", "load_sweep", "report", "sweep_command", "train_zoo_run"]

#: The sweep's own config entry, written into each run folder (``train -conf`` reads it; ``--resume`` again).
CONFIG_FILE = "sweep_config.yml"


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
