"""The skeleton the benchmark grids share (``benchmarks/invariance_study.py``, ``driving.py``, ``state_distractors.py``,
``planet100k.py``): their sweep flags, where their runs come from, their summary files (the header naming the
machine) and ``--publish``.

A script builds its specs and its own tables; this module does the rest the same way for all of them::

    parser = argparse.ArgumentParser(...)
    ...  # the script's own flags
    add_sweep_arguments(parser, output=OUTPUT, published=PUBLISHED)
    args = parser.parse_args()
    grid = BenchmarkGrid(make_specs(args), report, published_runs=PUBLISHED / "runs", name=run_name)
    results, wall_minutes = collect_results(grid, args)       # restored, stored, trained (locally or on Ray)
    files = write_summary(Path(args.output), text, {"args": vars(args), ...})
    if args.publish:
        publish(results, grid, PUBLISHED, files)

The committed per-run JSON (``<published>/runs/<name>.json``) stays the source of truth: a fresh clone puts it back
into the run folders before the sweep (:func:`sb3_dbc.experiments.run_folders.restore_published`), and each run's settings
are checked against the spec when it is loaded, so a grid run partly locally and partly on a Ray cluster merges.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from sb3_dbc.experiments.methods import DEFAULT_METHODS, METHOD_CLASSES
from sb3_dbc.experiments.pixel_run import train_run
from sb3_dbc.experiments.pool import run_sweep
from sb3_dbc.experiments.ray_backend import RayOptions
from sb3_dbc.experiments.run_folders import load_result, restore_published

#: The ``--ray`` value that means "a local Ray instance sized to this machine" (``--ray`` given without an address).
LOCAL_RAY = "local"


def add_ray_arguments(parser: argparse.ArgumentParser) -> None:
    """``--ray [ADDRESS]``, ``--cpus-per-run``, ``--gpus-per-run``, ``--max-concurrent``, ``--max-retries``.

    :param parser: the script's (or ``sb3-dbc sweep``'s) parser.
    """
    group = parser.add_argument_group("Ray (pip install 'sb3-dbc[ray]'; docs/sweeps.md)")
    group.add_argument(
        "--ray",
        nargs="?",
        const=LOCAL_RAY,
        default=None,
        metavar="ADDRESS",
        help="run the grid's cells as Ray tasks: alone, a local Ray sized to this machine; 'auto' (the cluster this "
        "machine joined with `ray start`), 'HOST:6379' or 'ray://HOST:10001' for a cluster",
    )
    group.add_argument("--cpus-per-run", type=float, default=1.0, help="with --ray: CPUs per run (its torch threads)")
    group.add_argument("--gpus-per-run", type=float, default=0.0, help="with --ray: GPUs per run (0.25: four per GPU)")
    group.add_argument("--max-concurrent", type=int, default=None, help="with --ray: runs at once (default: all that fit)")
    group.add_argument("--max-retries", type=int, default=3, help="with --ray: restarts of a run whose worker died")


def add_sweep_arguments(
    parser: argparse.ArgumentParser,
    output: str | Path,
    published: str | Path | None = None,
    workers: int = 2,
    threads: int | None = None,
) -> None:
    """
    The flags every benchmark grid takes: ``--workers`` (``--threads``), ``--output``, ``--summary-only``,
    ``--publish`` (when it publishes) and the Ray flags of :func:`add_ray_arguments`.

    :param parser: the script's parser (its own flags added before or after).
    :param output: default output folder (found from the script's path, so that any working directory works).
    :param published: the committed results folder ``--publish`` writes (``None``: no ``--publish``).
    :param workers: default runs at once on this machine.
    :param threads: default torch threads per run for a ``--threads`` flag (``None``: no flag, one thread per run).
    """
    parser.add_argument("--workers", type=int, default=workers, help=f"runs trained at once (default {workers})")
    if threads is not None:
        parser.add_argument("--threads", type=int, default=threads, help=f"torch threads per run (default {threads})")
    parser.add_argument("--output", default=str(output), help=f"run folders and summary (default {output}); reruns resume")
    parser.add_argument("--summary-only", action="store_true", help="no training: summarise the stored runs")
    if published is not None:
        parser.add_argument("--publish", action="store_true", help=f"copy the run JSON, summary and figures to {published}")
    add_ray_arguments(parser)


def ray_options(args: argparse.Namespace) -> RayOptions | None:
    """The :class:`RayOptions` of parsed Ray flags, or ``None`` without ``--ray``.

    :raises ValueError: a bad ``--cpus-per-run``, ``--gpus-per-run``, ``--max-concurrent`` or ``--max-retries``.
    """
    if getattr(args, "ray", None) is None:
        return None
    return RayOptions(
        address=None if args.ray == LOCAL_RAY else args.ray,
        cpus_per_run=args.cpus_per_run,
        gpus_per_run=args.gpus_per_run,
        max_concurrent=args.max_concurrent,
        max_retries=args.max_retries,
    )


@dataclass
class BenchmarkGrid:
    """
    A benchmark's runs and how they are trained, reported and published.

    :param specs: the runs (:class:`~sb3_dbc.experiments.pixel_run.RunSpec` or the script's own frozen spec class).
    :param report: one line about a result, printed as runs are found or finish.
    :param run: trains one spec and writes its ``result.json`` (a module-level function).
    :param published_runs: the folder of committed per-run JSON (``None``: the benchmark publishes none).
    :param name: a run's file name there without ``.json``, from its spec as a dict (``result["spec"]``).
    :param restore: put the committed runs back into the run folders before the sweep.
    """

    specs: Sequence[Any]
    report: Callable[[dict[str, Any]], str]
    run: Callable[[Any], dict[str, Any]] = train_run
    published_runs: Path | None = None
    name: Callable[[dict[str, Any]], str] = lambda spec: Path(spec["folder"]).name  # noqa: E731
    restore: bool = True


def collect_results(grid: BenchmarkGrid, args: argparse.Namespace) -> tuple[list[dict[str, Any]], float | None]:
    """
    The grid's results: the committed runs restored, then the stored ones (``--summary-only``) or every run trained
    (locally with ``--workers`` / ``--threads``, or on Ray with ``--ray``).

    :param grid: the runs.
    :param args: the parsed flags of :func:`add_sweep_arguments`.
    :return: the results (in the order of the specs; only the stored ones with ``--summary-only``) and this call's
        wall time in minutes (``None`` for ``--summary-only``, which trains nothing).
    """
    start = time.perf_counter()
    if grid.published_runs is not None and grid.restore:
        restored = restore_published(grid.specs, grid.published_runs, lambda spec: grid.name(asdict(spec)))
        print(f"{restored} runs restored from {grid.published_runs}")
    if args.summary_only:
        return [result for result in (load_result(spec) for spec in grid.specs) if result is not None], None
    results = run_sweep(
        grid.specs, args.workers, grid.report, run=grid.run, threads=getattr(args, "threads", 1), ray=ray_options(args)
    )
    return results, (time.perf_counter() - start) / 60


def write_summary(output: Path, text: str, data: dict[str, Any] | list[Any], stem: str = "summary") -> list[Path]:
    """Write ``<stem>.md`` (``text``) and ``<stem>.json`` (``data``) into ``output``; return both paths."""
    output.mkdir(parents=True, exist_ok=True)
    markdown, summary = output / f"{stem}.md", output / f"{stem}.json"
    markdown.write_text(text + "\n")
    summary.write_text(json.dumps(data, indent=2))
    return [markdown, summary]


def publish(
    results: Sequence[dict[str, Any]], grid: BenchmarkGrid, published: Path, files: Sequence[Path], indent: int | None = 1
) -> None:
    """Copy each run's result to ``<grid.published_runs>/<name>.json`` and ``files`` (summaries, figures) to
    ``published``.

    :param results: the runs to publish.
    :param grid: names the runs' files (``grid.published_runs``: their folder).
    :param published: the results folder of the benchmark.
    :param files: copied into ``published`` as they are.
    :param indent: JSON indentation of the per-run files (``None``: one line).
    """
    published.mkdir(parents=True, exist_ok=True)
    if grid.published_runs is not None:
        grid.published_runs.mkdir(parents=True, exist_ok=True)
        for result in results:
            (grid.published_runs / f"{grid.name(result['spec'])}.json").write_text(json.dumps(result, indent=indent))
    for path in files:
        shutil.copy(path, published / path.name)
    print(f"published to {published}")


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
