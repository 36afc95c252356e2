"""Running a sweep's runs as Ray tasks: one machine (a local Ray sized to it) or a cluster (``ray start``).

Why Ray core tasks rather than Ray Tune: a cell of our grids is an independent run whose own folder already holds
what Tune would manage for it (``result.json`` marks it finished, :class:`~sb3_dbc.checkpoints.ResumableCheckpoint`
lets it continue, the grid is resumed by skipping finished folders). Tune would add a second record of the same
runs (its experiment state, trial folders, its own resume rules) next to ours, and the ``ray[tune]`` extra (pandas,
pyarrow). Core tasks give exactly what is missing: placement by resources (CPUs, GPU fractions) over many machines
and a task retried on another worker when its worker or node dies (``max_retries``).

Each task runs in a fresh worker process (``max_calls=1``: MuJoCo/EGL, torch and GPU memory start clean, as with the
local backend's spawned processes), sets torch to ``ceil(cpus_per_run)`` threads, appends one line per attempt to
``<run folder>/ray_attempts.jsonl`` (node id, host, pid, time), trains, and sends its result and the run folder's
files (checkpoints aside) back to the driver, which writes them into its own copy of the folder: results come back
to the machine that started the sweep whether or not the nodes share a file system.
"""

from __future__ import annotations

import io
import json
import math
import os
import socket
import sys
import time
import zipfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sb3_dbc.common.checks import check_int

#: Where each attempt of a run is noted, one JSON line each.
ATTEMPTS_FILE = "ray_attempts.jsonl"
#: Folders of a run that stay where they were written (hundreds of MB; only a retry on the same file system needs them).
LOCAL_ONLY = ("checkpoints",)


@dataclass(frozen=True)
class RayOptions:
    """
    Where and how a sweep runs on Ray.

    :param address: ``None``: start a local Ray instance sized to this machine; ``"auto"``: join the cluster this
        machine belongs to (``ray start`` was run here); ``"ray://host:10001"``: a remote cluster through Ray Client;
        ``"host:6379"``: a cluster's head node.
    :param cpus_per_run: CPUs each run reserves; torch gets ``ceil(cpus_per_run)`` threads in it.
    :param gpus_per_run: GPUs each run reserves (a fraction shares one GPU, e.g. 0.25 for four runs).
    :param max_concurrent: runs in flight at once (``None``: as many as the cluster's resources allow).
    :param max_retries: how often a run whose worker or node died is started again (from its newest checkpoint when
        it writes them, from scratch otherwise). An error raised by the run itself is not retried.
    """

    address: str | None = None
    cpus_per_run: float = 1.0
    gpus_per_run: float = 0.0
    max_concurrent: int | None = None
    max_retries: int = 3

    def __post_init__(self) -> None:
        if not (isinstance(self.cpus_per_run, (int, float)) and self.cpus_per_run > 0):
            raise ValueError(f"cpus_per_run must be a number > 0, got {self.cpus_per_run!r}")
        if not (isinstance(self.gpus_per_run, (int, float)) and self.gpus_per_run >= 0):
            raise ValueError(f"gpus_per_run must be a number >= 0, got {self.gpus_per_run!r}")
        if self.max_concurrent is not None:
            check_int("max_concurrent", self.max_concurrent, minimum=1)
        check_int("max_retries", self.max_retries, minimum=0)

    @property
    def threads(self) -> int:
        """Torch threads inside each run."""
        return max(1, math.ceil(self.cpus_per_run))


#: Ray's switches for plain output, set (unless already set) when stdout or stderr is not a terminal: no colour codes
#: around the ``(pid=...)`` prefix of worker lines, and no log deduplication, whose ``[repeated Nx across cluster]``
#: notes are always coloured (a log file then holds every line).
PLAIN_OUTPUT_VARIABLES = {"RAY_COLOR_PREFIX": "0", "RAY_DEDUP_LOGS": "0"}


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def import_ray() -> Any:
    """:return: the ``ray`` module, its worker logs plain text when written to a file or a pipe
    (:data:`PLAIN_OUTPUT_VARIABLES`; a value the user set is kept). :raises ImportError: one line naming the ``ray``
    extra."""
    from sb3_dbc.common.extras import require_module

    if not (_is_terminal(sys.stdout) and _is_terminal(sys.stderr)):
        # Before Ray is imported: it reads RAY_DEDUP_LOGS once, at import (RAY_COLOR_PREFIX at every printed line).
        for name, value in PLAIN_OUTPUT_VARIABLES.items():
            os.environ.setdefault(name, value)
    return require_module("ray", "running a sweep on Ray", "ray")


def pack_folder(folder: Path) -> bytes:
    """The files of ``folder`` (not those under :data:`LOCAL_ONLY`), as zip bytes."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_STORED) as archive:
        for path in sorted(folder.rglob("*")):
            relative = path.relative_to(folder)
            if path.is_file() and relative.parts[0] not in LOCAL_ONLY:
                archive.write(path, relative.as_posix())
    return buffer.getvalue()


def unpack_folder(data: bytes, folder: Path) -> None:
    """Write the files of :func:`pack_folder`'s bytes into ``folder``; a file already there with the same bytes (a
    shared file system) is left alone, and ``result.json`` comes last, so a half-written copy never looks finished."""
    with zipfile.ZipFile(io.BytesIO(data)) as archive:
        names = sorted(archive.namelist(), key=lambda name: name == "result.json")
        for name in names:
            content = archive.read(name)
            target = folder / name
            if target.is_file() and target.stat().st_size == len(content) and target.read_bytes() == content:
                continue
            target.parent.mkdir(parents=True, exist_ok=True)
            temporary = target.with_name(f".{target.name}.incoming")
            temporary.write_bytes(content)
            temporary.replace(target)


def note_attempt(folder: Path) -> dict[str, Any]:
    """Append this attempt (node id, host, pid, time) to ``<folder>/ray_attempts.jsonl``; return it."""
    import ray

    context = ray.get_runtime_context()
    attempt = {
        "node_id": context.get_node_id(),
        "node_ip": ray.util.get_node_ip_address(),
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "time": time.time(),
    }
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ATTEMPTS_FILE, "a") as file:
        file.write(json.dumps(attempt) + "\n")
    return attempt


def read_attempts(folder: str | os.PathLike) -> list[dict[str, Any]]:
    """The attempts :func:`note_attempt` wrote for a run folder (oldest first; empty if it never ran on Ray)."""
    path = Path(folder) / ATTEMPTS_FILE
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _execute(
    run: Callable[[Any], dict[str, Any]],
    stored: Callable[[Any], dict[str, Any] | None],
    spec: Any,
    threads: int,
    variable: str,
) -> dict[str, Any]:
    """One attempt of one run, inside a Ray worker: the torch threads, the attempt's note, the run, its files."""
    os.environ[variable] = str(threads)  # read by prepare_run_process() in the run
    os.environ["OMP_NUM_THREADS"] = str(threads)
    os.environ.setdefault("MUJOCO_GL", "egl")
    folder = Path(spec.folder)
    attempt = note_attempt(folder)
    # A retried task whose earlier attempt finished (the worker died while sending the result back) is not rerun.
    result = stored(spec)
    if result is None:
        result = run(spec)
    return {"result": result, "files": pack_folder(folder), "attempt": attempt}


def start_ray(options: RayOptions) -> tuple[Any, bool]:
    """Connect to ``options.address`` or start a local instance, unless this process is connected already.

    :return: the ``ray`` module and whether this call started the connection (and so should end it).
    """
    ray = import_ray()
    if ray.is_initialized():
        return ray, False
    # The workers inherit the driver's MUJOCO_GL (headless rendering); logs stay on the driver's terminal.
    runtime_env = {"env_vars": {"MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}}
    if options.address is None:
        ray.init(include_dashboard=False, runtime_env=runtime_env, log_to_driver=True)
    else:
        ray.init(address=options.address, runtime_env=runtime_env, log_to_driver=True)
    return ray, True


def run_on_ray(
    todo: Sequence[Any],
    run: Callable[[Any], dict[str, Any]],
    options: RayOptions,
    on_result: Callable[[Any, dict[str, Any]], None],
    threads_variable: str,
    stored: Callable[[Any], dict[str, Any] | None],
) -> list[tuple[Any, BaseException]]:
    """
    Run every spec of ``todo`` as a Ray task, calling ``on_result(spec, result)`` in the driver as each finishes.

    :param todo: the specs to train (each with a ``folder``).
    :param run: trains one spec and writes ``<folder>/result.json`` (importable or picklable by value).
    :param options: address and resources.
    :param on_result: called once per finished run, after its files are in the driver's folder.
    :param threads_variable: the environment variable through which the run reads its torch thread count.
    :param stored: ``stored(spec)``: the run's stored result or ``None`` (:func:`sb3_dbc.experiments.run_folders.load_result`),
        checked again in the worker before it trains, so that a finished run is never trained twice.
    :return: the runs that failed and why (an error of the run itself, or a worker that died more often than
        ``options.max_retries``); the others finished.
    """
    ray, started = start_ray(options)
    remote = ray.remote(
        num_cpus=options.cpus_per_run,
        num_gpus=options.gpus_per_run,
        max_retries=options.max_retries,
        retry_exceptions=False,
        max_calls=1,
    )(_execute)
    failures: list[tuple[Any, BaseException]] = []
    waiting = list(todo)
    in_flight: dict[Any, Any] = {}
    limit = options.max_concurrent or len(waiting)
    try:
        while waiting or in_flight:
            while waiting and len(in_flight) < limit:
                spec = waiting.pop(0)
                in_flight[remote.remote(run, stored, spec, options.threads, threads_variable)] = spec
            done, _ = ray.wait(list(in_flight), num_returns=1)
            spec = in_flight.pop(done[0])
            try:
                output = ray.get(done[0])
            except Exception as error:  # the run's own error (RayTaskError) or a worker lost too often
                failures.append((spec, error))
                continue
            unpack_folder(output["files"], Path(spec.folder))
            on_result(spec, output["result"])
    finally:
        if started:
            ray.shutdown()
    return failures
