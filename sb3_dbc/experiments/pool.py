"""Sweeps: train every run that has no result yet, in spawned processes of this machine or as Ray tasks.

A sweep is a list of specs (:class:`~sb3_dbc.experiments.pixel_run.RunSpec`, or a benchmark's own spec class);
:func:`run_sweep` trains them in worker processes (one torch thread each, so two workers fill a 2-core machine), each
writing its ``result.json`` (and SB3's ``evaluations.npz``) into its own folder, and skips runs whose ``result.json``
already exists (:func:`~sb3_dbc.experiments.run_folders.load_result`), so an interrupted sweep resumes where it
stopped.
"""

from __future__ import annotations

import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Any

from sb3_dbc.common.checks import check_int
from sb3_dbc.experiments.pixel_run import THREADS_VARIABLE, train_run
from sb3_dbc.experiments.ray_backend import RayOptions, run_on_ray
from sb3_dbc.experiments.run_folders import (
    LeftToAnotherProcess,
    RunFolderBusy,
    load_result,
    lock_run_folder,
    unlock_run_folder,
)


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
