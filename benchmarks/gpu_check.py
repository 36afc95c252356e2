"""The check to run first on a GPU machine: one command, under 8 minutes on one GPU, that writes
``docs/results/gpu/<machine>.json`` and ``docs/results/gpu/<machine>.md`` (the tables exactly as printed).

Run it from the repository root; it installs nothing beyond the virtual environment of ``make setup`` (whose torch,
on Linux, is PyPI's CUDA build)::

    make setup && .venv/bin/python benchmarks/gpu_check.py

Its steps, in this order, each timed and guarded: a step that raises, or runs past its share of the time, is
recorded with its error and the next step runs; the JSON is rewritten after every step, so a check that is killed
keeps what it measured.

1. **cuda tests**: ``pytest -m cuda tests/test_cuda.py``: DBCSAC (both update orders; image, frame-stacked and Dict
   observations), DrQ and every objective on the GPU, bf16 autocast, save on the GPU and load on the CPU and back,
   ``export_policy`` from a GPU model.
2. **parity**: one update on the GPU against the same update on the CPU, from the same parameters, batch and random
   draws (every draw of the step is made by the CPU's generator: :func:`random_draws_on_cpu`), for DBCSAC (fused)
   and DrQ (K = M = 2) at 84 px: the largest relative difference of the logged losses, and of all gradients taken
   together (the norm of the difference over the CPU's norm). Tolerances (:data:`PARITY_TOLERANCES`): float32 with
   TF32 off 1e-3; float32 as PyTorch runs it on a GPU by default (cuDNN's convolutions in TF32) 5e-2; bf16: the GPU's
   bf16 update may be twice as far from the CPU's float32 update as the CPU's own bf16 update is (at least 1e-2; the
   CPU's bf16 is emulated by PyTorch on a CPU without AMX or AVX512-BF16). A yardstick row: the CPU's update from
   weights moved by one part in a million.
3. **update throughput** at the PlaNet shapes (9x84x84 frame stacks, 6-d actions, batch 128 and 512, hidden 1024):
   SB3 SAC ``CnnPolicy``, DBCSAC fused and sequential (``update_order``), DrQ (K = M = 2) and DBCSAC's conv trunk
   alone (``benchmarks/update_speed.py``), float32 and bf16, rounds interleaved, ratios to SB3 SAC float32 of the
   same run; and each one's physical floor: its convolution FLOPs (torch's FlopCounterMode, from the conv shapes)
   over the matrix-product throughput measured on this GPU in the same precision (TF32 for float32 convolutions,
   which cuDNN runs in TF32 by default).
4. **whole loop**: agent steps per second of DBCSAC training at the PlaNet benchmark's settings (cartpole-swingup
   84x84, action repeat 8, batch 128, hidden 1024, ``precision="auto"``), one run and N at once on the one GPU, each
   in its own process with one torch thread as a sweep runs them, the CPU cores stepping and rendering the envs. The
   N with the most agent steps per second in all is how many runs to give such a machine.
5. **EGL rendering**: the OpenGL / EGL vendor MuJoCo gets with ``MUJOCO_GL=egl`` (NVIDIA's driver renders on the
   GPU; Mesa's llvmpipe on the CPU) and renders per second at 84x84.

``--quick`` runs the same code paths on the CPU at tiny sizes in under two minutes, writing to
``benchmarks/output/gpu_check/`` (``tests/test_gpu_check.py`` runs it, so that the script cannot rot while no GPU is
at hand). Where the device has no native bfloat16, the bf16 rows say ``bf16: not supported here``.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import datetime
import importlib.util
import json
import math
import os
import platform
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import ModuleType, SimpleNamespace
from typing import Any
from unittest import mock

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
import torch as th  # noqa: E402
from stable_baselines3 import SAC  # noqa: E402
from stable_baselines3.common.buffers import ReplayBuffer  # noqa: E402
from stable_baselines3.common.logger import configure  # noqa: E402

from sb3_dbc import DBCSAC, EncoderSAC, __version__  # noqa: E402
from sb3_dbc.common.checks import check_choice  # noqa: E402
from sb3_dbc.common.precision import bf16_supported, describe_device, resolve_precision  # noqa: E402
from sb3_dbc.experiments.benchmark_cli import describe_machine  # noqa: E402
from sb3_dbc.experiments.curves import LoopProfile  # noqa: E402
from sb3_dbc.experiments.methods import DRQ_KWARGS, merge_kwargs  # noqa: E402
from sb3_dbc.experiments.timing import ShapesOnlyEnv, fill_buffer, run_child, time_train_steps  # noqa: E402

BENCHMARKS = Path(__file__).resolve().parent
ROOT = BENCHMARKS.parent
STEPS = ("cuda tests", "parity", "update throughput", "whole loop", "EGL rendering")
#: Each step's share of the time, in seconds (a cap: a step that runs past it is stopped and recorded as timed out).
BUDGETS = {
    "full": {"cuda tests": 100, "parity": 45, "update throughput": 110, "whole loop": 150, "EGL rendering": 30},
    # Caps far above what the quick steps take (seconds each on an idle 2-core CPU), for a machine shared with others.
    "quick": {"cuda tests": 240, "parity": 240, "update throughput": 240, "whole loop": 240, "EGL rendering": 240},
}
#: The largest relative difference, GPU against CPU, of one update's losses and of its gradients.
PARITY_TOLERANCES = {"float32, TF32 off": 1e-3, "float32, torch defaults": 5e-2}
#: bf16: the device's bf16 update may be this many times as far from the CPU's float32 update as the CPU's own bf16
#: update is (two implementations of bfloat16 round in different places; each is about as far from float32), and at
#: least BF16_FLOOR.
BF16_FACTOR, BF16_FLOOR = 2.0, 1e-2
NOT_SUPPORTED = "bf16: not supported here"
#: The sizes of each mode: the PlaNet shapes on the GPU, tiny ones for --quick on the CPU.
SIZES = {
    "full": dict(
        image_size=84,
        channels=9,
        action_dim=6,
        hidden=1024,
        batch_sizes=(128, 512),
        parity_batch=32,
        transitions=600,
        rounds=5,
        steps=10,
        matmul_size=8192,
        loop_image_size=84,
        loop_learning_starts=100,
        loop_warmup_updates=20,
        loop_batch=128,
        loop_hidden=1024,
        loop_seconds=15.0,
        render_frames=300,
    ),
    "quick": dict(
        image_size=40,  # NatureCNN (SB3 SAC's extractor) needs at least 36 px
        channels=9,
        action_dim=6,
        hidden=32,
        batch_sizes=(8, 16),
        parity_batch=8,
        transitions=32,
        rounds=1,
        steps=1,
        matmul_size=256,
        loop_image_size=32,
        loop_learning_starts=8,
        loop_warmup_updates=2,
        loop_batch=8,
        loop_hidden=32,
        loop_seconds=2.0,
        render_frames=10,
    ),
}
ACTION_REPEAT = 8  # the PlaNet benchmark's, as benchmarks/loop_speed.py and planet100k.py run cartpole-swingup


def sibling(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module (the benchmarks are scripts, not a package)."""
    module_name = f"{name}_benchmark"
    if module_name not in sys.modules:
        spec = importlib.util.spec_from_file_location(module_name, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[module_name] = module
        spec.loader.exec_module(module)
    return sys.modules[module_name]


# ---------------------------------------------------------------------------------------------------------------------
# Guarding and recording the steps
# ---------------------------------------------------------------------------------------------------------------------


class StepTimeout(BaseException):
    """A step ran past its budget (a BaseException, so that no ``except Exception`` inside a step swallows it)."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`StepTimeout` in the main thread after ``seconds`` (SIGALRM); a child process that a step waits
    for is killed by ``subprocess.run`` on the way out."""

    def expire(signum: int, frame: Any) -> None:
        raise StepTimeout(f"ran past its budget of {seconds:g} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


class Report:
    """The check's JSON and text, rewritten after every step.

    :param json_path: where the JSON goes (the text table goes beside it, ``.md``).
    :param header: what the JSON records before the steps (the command, the machine).
    :param lines: the text's first lines.
    """

    def __init__(self, json_path: Path, header: dict[str, Any], lines: list[str]) -> None:
        self.json_path, self.md_path = json_path, json_path.with_suffix(".md")
        self.data = {**header, "steps": []}
        self.lines = list(lines)
        self.start = time.perf_counter()
        for line in lines:
            print(line, flush=True)

    def run(self, name: str, step: Callable[[], tuple[dict[str, Any], list[str]]], budget: float) -> dict[str, Any]:
        """Run one step under its time limit; record its result, or its error, and its wall time."""
        heading = f"== {name} == (at most {budget:g} s)"
        print(f"\n{heading}", flush=True)
        entry: dict[str, Any] = {"step": name, "budget_s": budget}
        start = time.perf_counter()
        try:
            with time_limit(budget):
                result, lines = step()
            entry["status"] = result.pop("status", "passed")
            entry["result"] = result
        except (Exception, StepTimeout) as error:  # recorded; the next step runs
            entry["status"] = "timed out" if isinstance(error, StepTimeout) else "error"
            entry["error"] = f"{type(error).__name__}: {error}"
            entry["traceback"] = traceback.format_exc()[-4000:]
            lines = [f"{entry['status'].upper()}: {entry['error']}"]
        entry["seconds"] = round(time.perf_counter() - start, 1)
        lines = [*lines, f"({name}: {entry['status']}, {entry['seconds']:.1f} s)"]
        for line in lines:
            print(line, flush=True)
        self.lines += ["", heading, *lines]
        self.data["steps"].append(entry)
        self.write()
        return entry

    def skip(self, name: str, why: str) -> None:
        self.data["steps"].append({"step": name, "status": "skipped", "why": why})
        lines = ["", f"== {name} ==", f"skipped: {why}"]
        print("\n".join(lines), flush=True)
        self.lines += lines
        self.write()

    def finish(self) -> None:
        self.data["total_seconds"] = round(time.perf_counter() - self.start, 1)
        summary = ["", "== summary ==", f"{'step':<20} {'status':<10} {'seconds':>8}"]
        for entry in self.data["steps"]:
            summary.append(f"{entry['step']:<20} {entry['status']:<10} {entry.get('seconds', 0.0):>8.1f}")
        summary.append(f"{'total':<20} {'':<10} {self.data['total_seconds']:>8.1f}")
        for line in summary:
            print(line, flush=True)
        self.lines += summary
        self.write()

    def write(self) -> None:
        self.json_path.parent.mkdir(parents=True, exist_ok=True)
        self.json_path.write_text(json.dumps(self.data, indent=2, default=str) + "\n")
        title = f"# GPU check: {self.data['name']}"
        intro = (
            f"`{self.data['command']}` ({self.data['mode']} mode), started {self.data['started']}; "
            f"written by `benchmarks/gpu_check.py`, the figures in `{self.json_path.name}`."
        )
        self.md_path.write_text("\n".join([title, "", intro, "", "```text", *self.lines, "```", ""]))


# ---------------------------------------------------------------------------------------------------------------------
# The machine
# ---------------------------------------------------------------------------------------------------------------------


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:60]


def describe(device: th.device) -> dict[str, Any]:
    """The GPU (or CPU), the software and this checkout, for the JSON's ``machine``."""
    info: dict[str, Any] = {
        "cpu": describe_machine(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "torch": th.__version__,
        "torch_cuda": th.version.cuda,
        "sb3_dbc": __version__,
        "device": describe_device(device),
        "bf16_native": bf16_supported(device),
        "precision_auto": resolve_precision("auto", device),
    }
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, timeout=10)
        info["git_commit"] = commit.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        info["git_commit"] = None
    if device.type == "cuda":
        index = device.index if device.index is not None else th.cuda.current_device()
        properties = th.cuda.get_device_properties(index)
        info.update(
            gpu=properties.name,
            compute_capability=f"{properties.major}.{properties.minor}",
            gpu_memory_gib=round(properties.total_memory / 2**30, 1),
            multiprocessors=properties.multi_processor_count,
            cudnn=th.backends.cudnn.version(),
            cudnn_allow_tf32=th.backends.cudnn.allow_tf32,
            matmul_allow_tf32=th.backends.cuda.matmul.allow_tf32,
        )
        try:
            query = ["nvidia-smi", "--query-gpu=driver_version", "--format=csv,noheader"]
            info["driver"] = subprocess.run(query, capture_output=True, text=True, timeout=20).stdout.strip() or None
        except (OSError, subprocess.SubprocessError):
            info["driver"] = None
    return info


def machine_name(device: th.device) -> str:
    """The results' file name: the GPU's name (``nvidia-h100-80gb-hbm3``), or ``cpu-`` and the CPU's."""
    if device.type == "cuda":
        return slug(th.cuda.get_device_name(device))
    return "cpu-" + slug(describe_machine().split(",")[0])


# ---------------------------------------------------------------------------------------------------------------------
# 1. The CUDA tests
# ---------------------------------------------------------------------------------------------------------------------


def cuda_tests(args: argparse.Namespace, budget: float) -> tuple[dict[str, Any], list[str]]:
    """``pytest -m cuda tests/test_cuda.py`` in a fresh process; the counts, and the tests that failed."""
    command = [sys.executable, "-m", "pytest", "-q", "-rfEs", "-m", "cuda", "-p", "no:cacheprovider", "tests/test_cuda.py"]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    completed = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=max(budget - 5, 1))
    output = completed.stdout + completed.stderr
    counts = {kind: int(n) for n, kind in re.findall(r"(\d+) (passed|failed|skipped|errors?|deselected)", output)}
    failed = re.findall(r"^(?:FAILED|ERROR) (\S+)", output, flags=re.MULTILINE)
    result = {
        "command": " ".join(["python", *command[1:]]),
        "returncode": completed.returncode,
        "counts": counts,
        "failed": failed,
        "status": "passed" if completed.returncode == 0 else "failed",
    }
    if not counts:  # no summary line: pytest itself failed
        result["output_tail"] = output[-3000:]
    summary = [line for line in output.splitlines() if re.search(r"\d+ (passed|failed|skipped|error)", line)]
    lines = [f"$ {result['command']}", *(summary[-1:] or output.splitlines()[-5:]), *(f"  {name}" for name in failed)]
    if counts.get("skipped") and not counts.get("passed"):
        lines.append("(every CUDA test skipped: no CUDA GPU here)")
    return result, lines


# ---------------------------------------------------------------------------------------------------------------------
# 2. Parity of one update, GPU against CPU
# ---------------------------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def tf32(enabled: bool | None) -> Iterator[None]:
    """TF32 in cuDNN's convolutions and cuBLAS's matrix products on (``True``) or off; ``None`` leaves PyTorch's
    settings (by default: convolutions in TF32, matrix products not)."""
    saved = th.backends.cudnn.allow_tf32, th.backends.cuda.matmul.allow_tf32
    if enabled is not None:
        th.backends.cudnn.allow_tf32 = th.backends.cuda.matmul.allow_tf32 = enabled
    try:
        yield
    finally:
        th.backends.cudnn.allow_tf32, th.backends.cuda.matmul.allow_tf32 = saved


@contextlib.contextmanager
def random_draws_on_cpu() -> Iterator[None]:
    """Every random draw a gradient step makes (``Tensor.normal_``, behind ``Normal.rsample``; ``randn``,
    ``randn_like``, ``randint``, ``randperm``) taken from the CPU's generator and copied to the tensor's device, so
    that an update on the GPU and one on the CPU, each seeded by ``torch.manual_seed``, draw the same numbers (the
    CUDA generator's differ from the CPU's). Draws with an explicit ``generator`` are left as they are."""
    normal_, randn, randint, randperm = th.Tensor.normal_, th.randn, th.randint, th.randperm

    def on_cpu(draw: Callable[..., th.Tensor]) -> Callable[..., th.Tensor]:
        def drawn(*args: Any, device: Any = None, generator: Any = None, **kwargs: Any) -> th.Tensor:
            if generator is not None or device is None or th.device(device).type == "cpu":
                return draw(*args, device=device, generator=generator, **kwargs)
            return draw(*args, **kwargs).to(device)

        return drawn

    def cpu_normal_(self: th.Tensor, mean: float = 0.0, std: float = 1.0, *, generator: Any = None) -> th.Tensor:
        if self.device.type == "cpu" or generator is not None:
            return normal_(self, mean, std, generator=generator)
        return self.copy_(normal_(th.empty(self.shape, dtype=self.dtype), mean, std))

    def cpu_randn_like(input: th.Tensor, *, dtype: Any = None, **kwargs: Any) -> th.Tensor:
        return randn(input.shape, dtype=dtype or input.dtype).to(input.device)

    with contextlib.ExitStack() as stack:
        stack.enter_context(mock.patch.object(th.Tensor, "normal_", cpu_normal_))
        stack.enter_context(mock.patch.object(th, "randn_like", cpu_randn_like))
        for name, draw in (("randn", randn), ("randint", randint), ("randperm", randperm)):
            stack.enter_context(mock.patch.object(th, name, on_cpu(draw)))
        yield


@contextlib.contextmanager
def cpu_bf16() -> Iterator[None]:
    """Let ``precision="bf16"`` train on this CPU even without AMX or AVX512-BF16 (PyTorch then emulates bfloat16:
    slow, but the same format), for the CPU side of the bf16 parity."""
    with mock.patch.object(th.cpu, "_is_avx512_bf16_supported", lambda: True, create=True):
        yield


class OneBatch:
    """A replay buffer that always returns the same batch."""

    def __init__(self, batch: Any) -> None:
        self.batch = batch

    def sample(self, batch_size: int, env: Any = None) -> Any:
        return self.batch


def parity_methods() -> dict[str, tuple[type, dict[str, Any]]]:
    return {"DBCSAC fused": (DBCSAC, {"update_order": "fused"}), "DrQ (K = M = 2)": (EncoderSAC, DRQ_KWARGS)}


def build_model(cls: type, method_kwargs: dict[str, Any], sizes: SimpleNamespace, device: Any, **kwargs: Any) -> Any:
    """A model of the benchmark's shapes on ``device`` (SB3's ``ReplayBuffer``, learning from the first step)."""
    env = ShapesOnlyEnv(sizes.channels, sizes.image_size, sizes.action_dim)
    layers = [
        {"policy_kwargs": {"net_arch": [sizes.hidden] * 2, "features_extractor_kwargs": {"features_dim": 50}}},
        method_kwargs,
        dict(buffer_size=2, learning_starts=0, replay_buffer_class=ReplayBuffer, device=device, seed=0, **kwargs),
    ]
    model = cls("CnnPolicy", env, **merge_kwargs(*layers))
    model.set_logger(configure(folder=None, format_strings=[]))
    return model


def one_update(model: Any, state: dict[str, Any], batch: Any, seed: int = 0) -> dict[str, Any]:
    """``model`` from ``state`` (the policy's and the temperature's), one ``train()`` step on ``batch`` with the CPU's
    random draws; its logged losses, gradients and parameters after the step (on the CPU, float32)."""
    model.policy.load_state_dict(state["policy"])
    model.log_ent_coef.data.copy_(state["log_ent_coef"])
    model.replay_buffer = OneBatch(batch.__class__(*(None if t is None else t.to(model.device) for t in batch)))
    model.policy.zero_grad(set_to_none=True)
    with random_draws_on_cpu():
        th.manual_seed(seed)
        model.train(gradient_steps=1, batch_size=batch.actions.shape[0])
    named = list(model.policy.named_parameters())
    return {
        "losses": {k: v for k, v in model.logger.name_to_value.items() if k.endswith("_loss")},
        "gradients": {n: p.grad.detach().float().cpu() for n, p in named if p.grad is not None},
        "parameters": {n: p.detach().float().cpu() for n, p in named},
    }


def relative_norm(values: dict[str, th.Tensor], reference: dict[str, th.Tensor], base: dict[str, th.Tensor]) -> float:
    """``||values - reference|| / ||reference - base||`` over every tensor together."""
    difference = sum(float((values[n] - reference[n]).pow(2).sum()) for n in reference)
    scale = sum(float((reference[n] - base[n]).pow(2).sum()) for n in reference)
    return math.sqrt(difference / scale) if scale > 0 else (0.0 if difference == 0 else math.inf)


def compare(update: dict[str, Any], reference: dict[str, Any], before: dict[str, th.Tensor]) -> dict[str, Any]:
    """How far ``update`` is from ``reference``: the largest relative loss difference (and which loss), the gradients'
    and the parameter changes' relative norms."""
    keys = sorted(set(update["losses"]) & set(reference["losses"]))
    gaps = {k: abs(update["losses"][k] - reference["losses"][k]) / max(abs(reference["losses"][k]), 1e-12) for k in keys}
    worst = max(gaps, key=gaps.get) if gaps else None
    zeros = {n: th.zeros_like(g) for n, g in reference["gradients"].items()}
    same = set(update["gradients"]) == set(reference["gradients"])
    return {
        "losses": len(keys),
        "losses_max_rel": gaps[worst] if worst else None,
        "worst_loss": worst,
        "gradients": len(reference["gradients"]),
        "gradients_rel": relative_norm(update["gradients"], reference["gradients"], zeros) if same else None,
        "parameter_change_rel": relative_norm(update["parameters"], reference["parameters"], before),
    }


def nudged(state: dict[str, Any], seed: int = 1) -> dict[str, Any]:
    """``state`` with every float weight times ``1 + 1e-6 * noise``: rounding-sized differences, the yardstick."""
    generator = th.Generator().manual_seed(seed)
    policy = {
        k: v * (1 + 1e-6 * th.randn(v.shape, generator=generator)) if v.is_floating_point() else v
        for k, v in state["policy"].items()
    }
    return {**state, "policy": policy}


def with_tolerance(row: dict[str, Any], losses: float, gradients: float) -> dict[str, Any]:
    """``row`` with its tolerances and verdict: within where both the losses' and the gradients' gaps are."""
    row.update(tolerance_losses=losses, tolerance_gradients=gradients)
    gaps = ((row["losses_max_rel"], losses), (row["gradients_rel"], gradients))
    row["within_tolerance"] = all(gap is not None and gap <= bound for gap, bound in gaps)
    return row


def parity_rows(method: str, cls: type, method_kwargs: dict, sizes: SimpleNamespace, device: th.device) -> list[dict]:
    """The parity rows of one method: the yardstick, float32 with TF32 off and on PyTorch's defaults, and bf16."""
    reference_model = build_model(cls, method_kwargs, sizes, "cpu", batch_size=sizes.parity_batch)
    state = {
        "policy": copy.deepcopy(reference_model.policy.state_dict()),
        "log_ent_coef": reference_model.log_ent_coef.detach().clone(),
    }
    before = {n: p.detach().float().clone() for n, p in reference_model.policy.named_parameters()}
    buffer = ReplayBuffer(sizes.parity_batch * 2, reference_model.observation_space, reference_model.action_space)
    fill_buffer(buffer, sizes.parity_batch * 2, np.random.default_rng(0))
    np.random.seed(0)
    batch = buffer.sample(sizes.parity_batch)

    def update(on: Any, from_state: dict[str, Any] = state, **kwargs: Any) -> dict[str, Any]:
        model = build_model(cls, method_kwargs, sizes, on, batch_size=sizes.parity_batch, **kwargs)
        return one_update(model, from_state, batch)

    cpu32 = one_update(reference_model, state, batch)
    rows = [{"mode": "CPU, weights x (1 + 1e-6 noise)", **compare(update("cpu", nudged(state)), cpu32, before)}]
    for mode, setting in (("float32, TF32 off", False), ("float32, torch defaults", None)):
        with tf32(setting):
            row = {"mode": mode, **compare(update(device), cpu32, before)}
        rows.append(with_tolerance(row, PARITY_TOLERANCES[mode], PARITY_TOLERANCES[mode]))
    if not bf16_supported(device):
        rows.append({"mode": "bf16", "note": NOT_SUPPORTED})
    else:
        with cpu_bf16():
            cpu16 = update("cpu", precision="bf16")
        device16 = update(device, precision="bf16")
        yardstick = {"mode": "bf16: CPU's against CPU float32", **compare(cpu16, cpu32, before)}
        row = {"mode": "bf16: device's against CPU float32", **compare(device16, cpu32, before)}
        bounds = [max(BF16_FACTOR * (yardstick[key] or 0.0), BF16_FLOOR) for key in ("losses_max_rel", "gradients_rel")]
        rows += [yardstick, with_tolerance(row, *bounds)]
        rows.append({"mode": "bf16: device's against CPU's bf16", **compare(device16, cpu16, before)})
    return [{"method": method, **row} for row in rows]


def parity(args: argparse.Namespace, sizes: SimpleNamespace) -> tuple[dict[str, Any], list[str]]:
    """One update on ``args.device`` against the CPU's, per method and precision (see the module's docstring)."""
    device = th.device(args.device)
    notes = [] if bf16_supported(device) else [NOT_SUPPORTED]
    if bf16_supported(device) and not bf16_supported("cpu"):
        notes.append("the CPU's bf16 update is emulated by PyTorch (no AMX or AVX512-BF16 on this CPU)")
    methods = parity_methods().items()
    rows = [row for method, (cls, kwargs) in methods for row in parity_rows(method, cls, kwargs, sizes, device)]
    failed = [f"{row['method']}, {row['mode']}" for row in rows if row.get("within_tolerance") is False]
    lines = [
        f"one update on {describe_device(device)} against the CPU's: {sizes.channels}x{sizes.image_size}x"
        f"{sizes.image_size}, batch {sizes.parity_batch}, hidden {sizes.hidden}; the same parameters, batch and random "
        "draws",
        f"{'method':<16} {'mode':<36} {'losses: max rel':>16} {'gradients: rel':>15} {'params: rel':>12} "
        f"{'tolerance':>15}  verdict",
    ]
    for row in rows:
        if "note" in row:
            lines.append(f"{row['method']:<16} {row['mode']:<36} {row['note']}")
            continue
        tolerance, verdict = "", ""
        if "within_tolerance" in row:
            bounds = {row["tolerance_losses"], row["tolerance_gradients"]}
            tolerance = " / ".join(f"{bound:.0e}" for bound in (row["tolerance_losses"], row["tolerance_gradients"]))
            tolerance = f"{bounds.pop():.0e}" if len(bounds) == 1 else tolerance
            verdict = "within" if row["within_tolerance"] else "OUTSIDE"
        lines.append(
            f"{row['method']:<16} {row['mode']:<36} {fmt(row['losses_max_rel']):>16} {fmt(row['gradients_rel']):>15} "
            f"{fmt(row['parameter_change_rel']):>12} {tolerance:>15}  {verdict}"
        )
    lines += [
        "losses: max rel = the largest |difference| / |CPU's| over the logged losses; gradients: rel = the norm of the "
        "difference of all gradients over the CPU's norm; params: rel = the same for the parameters after the step, "
        "over the CPU's parameter change (Adam's first step moves each weight by about the learning rate, whatever "
        "the gradient's size, so this one can be large without a large gradient difference)",
        f"tolerance (losses / gradients): float32 with TF32 off {PARITY_TOLERANCES['float32, TF32 off']:.0e}; float32 "
        f"on torch's defaults (a GPU's convolutions in TF32) {PARITY_TOLERANCES['float32, torch defaults']:.0e}; "
        f"bf16: the device's bf16 update may be {BF16_FACTOR:g}x as far from the CPU's float32 update as the CPU's own "
        f"bf16 update is (at least {BF16_FLOOR:.0e})",
        *notes,
    ]
    status = "failed" if failed else "passed"
    return {"rows": rows, "notes": notes, "outside_tolerance": failed, "status": status}, lines


def fmt(value: float | None) -> str:
    return "-" if value is None else f"{value:.2e}"


# ---------------------------------------------------------------------------------------------------------------------
# 3. Update throughput and the floor
# ---------------------------------------------------------------------------------------------------------------------


def matmul_tflops(device: th.device, dtype: th.dtype, size: int, repeats: int = 10) -> float:
    """TFLOP/s of ``size`` x ``size`` matrix products on ``device`` in ``dtype`` (random operands, 3 warm-ups)."""
    generator = th.Generator().manual_seed(0)
    a = th.randn(size, size, generator=generator).to(device=device, dtype=dtype)
    b = th.randn(size, size, generator=generator).to(device=device, dtype=dtype)

    def sync() -> None:
        if device.type == "cuda":
            th.cuda.synchronize(device)

    for _ in range(3):
        a @ b
    sync()
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    sync()
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e12


def matmul_rates(device: th.device, size: int) -> dict[str, float | str]:
    """The matrix-product throughput the floors divide by: float32 (TF32 off), TF32 (a GPU's float32 convolutions
    as cuDNN runs them by default) and bf16, in TFLOP/s."""
    rates: dict[str, float | str] = {}
    with tf32(False):
        rates["float32"] = matmul_tflops(device, th.float32, size)
    if device.type == "cuda":
        with tf32(True):
            rates["tf32"] = matmul_tflops(device, th.float32, size)
    rates["bf16"] = matmul_tflops(device, th.bfloat16, size) if bf16_supported(device) else NOT_SUPPORTED
    return rates


def update_contenders(sizes: SimpleNamespace, device: th.device, batch_size: int, precisions: Sequence[str]) -> dict:
    """SB3 SAC, DBCSAC fused and sequential, DrQ (K = M = 2) and DBCSAC's conv trunk alone, in each precision."""
    update_speed = sibling("update_speed")
    env = ShapesOnlyEnv(sizes.channels, sizes.image_size, sizes.action_dim)
    common = dict(
        buffer_size=2, batch_size=batch_size, replay_buffer_class=ReplayBuffer, device=device, learning_starts=0, seed=0
    )

    def ours(cls: type, *layers: dict[str, Any]) -> Any:
        return build_model(cls, merge_kwargs(*layers), sizes, device, batch_size=batch_size)

    contenders: dict[str, Any] = {}
    for precision in precisions:
        suffix = "" if precision == "float32" else ", bf16"
        sac = SAC if precision == "float32" else update_speed.AutocastSAC
        contenders[f"SB3 SAC CnnPolicy{', bf16 autocast' if suffix else ''}"] = sac("CnnPolicy", env, **common)
        own = {"precision": precision}
        contenders[f"DBCSAC fused{suffix}"] = ours(DBCSAC, own, {"update_order": "fused"})
        contenders[f"DBCSAC sequential{suffix}"] = ours(DBCSAC, own, {"update_order": "sequential"})
        contenders[f"DrQ (K = M = 2){suffix}"] = ours(EncoderSAC, DRQ_KWARGS, own)
        contenders[f"DBCSAC conv trunk alone{suffix}"] = update_speed.ConvTrunkOnly(ours(DBCSAC, own))
    return contenders


def update_throughput(args: argparse.Namespace, sizes: SimpleNamespace) -> tuple[dict[str, Any], list[str]]:
    """Milliseconds per gradient step of every contender at each batch size, their ratios and floors."""
    update_speed = sibling("update_speed")
    device = th.device(args.device)
    rates = matmul_rates(device, sizes.matmul_size)
    precisions = ["float32"] + (["bf16"] if bf16_supported(device) else [])
    float32_rate = rates["tf32"] if device.type == "cuda" and th.backends.cudnn.allow_tf32 else rates["float32"]
    lines = [
        f"{describe_device(device)}; obs {sizes.channels}x{sizes.image_size}x{sizes.image_size}, {sizes.action_dim}-d "
        f"actions, hidden {sizes.hidden} (SB3 SAC: CnnPolicy defaults); {sizes.rounds} rounds x {sizes.steps} steps",
        "matrix products, TFLOP/s: " + ", ".join(f"{k} {v:.3g}" if isinstance(v, float) else v for k, v in rates.items()),
    ]
    if len(precisions) == 1:
        lines.append(NOT_SUPPORTED)
    tables: dict[str, Any] = {}
    for batch_size in sizes.batch_sizes:
        contenders = update_contenders(sizes, device, batch_size, precisions)
        buffer = ReplayBuffer(
            sizes.transitions,
            ShapesOnlyEnv(sizes.channels, sizes.image_size, sizes.action_dim).observation_space,
            contenders["SB3 SAC CnnPolicy"].action_space,
            device=device,
        )
        fill_buffer(buffer, sizes.transitions, np.random.default_rng(0))
        flops = {}
        for name, model in contenders.items():
            model.replay_buffer = buffer
            model.set_logger(configure(folder=None, format_strings=[]))
            model.train(gradient_steps=2, batch_size=batch_size)  # warm-up: kernels, handles, the allocator
            flops[name] = update_speed.flop_counts(model, batch_size)
        timing = SimpleNamespace(rounds=sizes.rounds, steps=sizes.steps, batch_size=batch_size, device=device.type)
        per_step = time_train_steps(contenders, timing)
        baseline = statistics.median(per_step["SB3 SAC CnnPolicy"])
        rows = {}
        for name, times in per_step.items():
            conv = flops[name].get("convolution", 0.0) + flops[name].get("convolution_backward", 0.0)
            rate = rates["bf16"] if "bf16" in name else float32_rate
            floor = conv / rate if isinstance(rate, float) else None  # GFLOP / (TFLOP/s) = ms
            median = statistics.median(times)
            rows[name] = {
                "median_ms": median,
                "min_ms": min(times),
                "ratio_to_sb3_sac_float32": median / baseline,
                "conv_gflop": conv,
                "total_gflop": sum(flops[name].values()),
                "conv_floor_ms": floor,
                "floor_share": floor / median if floor is not None else None,
            }
        tables[str(batch_size)] = rows
        lines += [
            "",
            f"batch {batch_size}:",
            f"{'contender':<34} {'median ms':>10} {'min ms':>8} {'ratio':>6} {'conv GFLOP':>11} {'floor ms':>9} "
            f"{'floor/median':>13}",
        ]
        for name, row in rows.items():
            floor = "-" if row["conv_floor_ms"] is None else f"{row['conv_floor_ms']:.2f}"
            share = "-" if row["floor_share"] is None else f"{row['floor_share']:.0%}"
            lines.append(
                f"{name:<34} {row['median_ms']:>10.2f} {row['min_ms']:>8.2f} {row['ratio_to_sb3_sac_float32']:>6.2f} "
                f"{row['conv_gflop']:>11.1f} {floor:>9} {share:>13}"
            )
        del contenders, buffer
        if device.type == "cuda":
            th.cuda.empty_cache()
    lines += [
        "ratio: median against SB3 SAC CnnPolicy float32 of the same batch and run; floor ms: the conv GFLOP (forward "
        "and backward, from the conv shapes) over the measured matrix-product rate of the row's precision "
        f"({'TF32' if float32_rate is rates.get('tf32') else 'float32'} for float32 rows, bf16 for bf16 rows)",
    ]
    result = {"matmul_tflops": rates, "precisions": precisions, "batches": tables}
    if len(precisions) == 1:
        result["note"] = NOT_SUPPORTED
    return result, lines


# ---------------------------------------------------------------------------------------------------------------------
# 4. The whole loop: one run, and N at once
# ---------------------------------------------------------------------------------------------------------------------


def loop_levels(args: argparse.Namespace) -> list[int]:
    """How many runs at once to time: ``--loop-runs``, else 1, a quarter, half and all of the CPU cores."""
    if args.loop_runs:
        return args.loop_runs
    if args.quick:
        return [1, 2]
    cores = os.cpu_count() or 1
    return sorted({1, max(2, cores // 4), max(2, cores // 2), max(2, cores)})


def loop_child(config_path: str) -> None:
    """One training run of the whole-loop step (``--loop-child CONFIG``): build, warm up, say ready, wait for the
    go, train for the window, write the result. The files are the protocol (the run's own prints go to its log)."""
    from sb3_dbc import make_dmc_env
    from sb3_dbc.experiments.pixel_run import prepare_run_process

    config = json.loads(Path(config_path).read_text())
    folder, index = Path(config["folder"]), config["index"]
    prepare_run_process()  # one torch thread, EGL, the tuned allocator: as a sweep's run
    env = make_dmc_env("cartpole", "swingup", image_size=config["image_size"], action_repeat=ACTION_REPEAT, seed=index)
    kwargs = {
        "batch_size": config["batch_size"],
        "learning_starts": config["learning_starts"],
        "buffer_size": 100_000,
        "policy_kwargs": {"net_arch": [config["hidden"]] * 2, "features_extractor_kwargs": {"features_dim": 50}},
        "precision": "auto",
        "device": config["device"],
    }
    model = DBCSAC("CnnPolicy", env, seed=index, **kwargs)
    model.learn(config["learning_starts"] + config["warmup_updates"])
    (folder / f"ready{index}").write_text("ready")
    deadline = time.perf_counter() + 600
    while not (folder / "go").exists():
        if time.perf_counter() > deadline:
            raise TimeoutError("no go signal in 600 s")
        time.sleep(0.02)
    profile = LoopProfile()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < config["seconds"]:
        model.learn(10, callback=profile.callback(), reset_num_timesteps=False)
        steps += 10
    seconds = time.perf_counter() - start
    result = {
        "agent_steps": steps,
        "seconds": seconds,
        "update_share": profile.seconds["updates_and_checkpoints"] / seconds,
        "precision": resolve_precision(model.precision, model.device),
        "gpu_memory_mb": th.cuda.max_memory_allocated() / 2**20 if model.device.type == "cuda" else None,
    }
    (folder / f"result{index}.json").write_text(json.dumps(result))


def time_runs(n: int, args: argparse.Namespace, sizes: SimpleNamespace, timeout: float) -> dict[str, Any]:
    """``n`` training runs at once, each its own process, timed over the same window."""
    with tempfile.TemporaryDirectory(prefix="gpu_check_loop_") as tmp:
        folder = Path(tmp)
        processes = []
        try:
            for index in range(n):
                config = {
                    "folder": tmp,
                    "index": index,
                    "device": args.device,
                    "image_size": sizes.loop_image_size,
                    "batch_size": sizes.loop_batch,
                    "hidden": sizes.loop_hidden,
                    "learning_starts": sizes.loop_learning_starts,
                    "warmup_updates": sizes.loop_warmup_updates,
                    "seconds": sizes.loop_seconds,
                }
                (folder / f"config{index}.json").write_text(json.dumps(config))
                log = open(folder / f"log{index}.txt", "w")  # noqa: SIM115  (closed with the process)
                command = [sys.executable, __file__, "--loop-child", str(folder / f"config{index}.json")]
                env = {**os.environ, "MUJOCO_GL": "egl", "SB3_DBC_SWEEP_THREADS": "1"}
                processes.append((subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT, env=env), log))
            start = time.perf_counter()

            def wait_for(kind: str) -> None:
                while not all((folder / f"{kind}{i}{'.json' if kind == 'result' else ''}").exists() for i in range(n)):
                    for i, (process, _) in enumerate(processes):
                        if process.poll() not in (None, 0):
                            tail = (folder / f"log{i}.txt").read_text()[-2000:]
                            raise RuntimeError(f"run {i} of {n} exited with {process.returncode}:\n{tail}")
                    if time.perf_counter() - start > timeout:
                        raise TimeoutError(f"{n} runs: not every run {kind} within {timeout:.0f} s")
                    time.sleep(0.05)

            wait_for("ready")
            ready = time.perf_counter() - start
            (folder / "go").write_text("go")
            wait_for("result")
        finally:
            for process, log in processes:
                if process.poll() is None:
                    process.kill()
                process.wait()
                log.close()
        results = [json.loads((folder / f"result{i}.json").read_text()) for i in range(n)]
    rates = [r["agent_steps"] / r["seconds"] for r in results]
    memory = [r["gpu_memory_mb"] for r in results if r["gpu_memory_mb"] is not None]
    return {
        "runs": n,
        "agent_steps_per_s": sum(rates),
        "per_run_agent_steps_per_s": rates,
        "update_share": statistics.median(r["update_share"] for r in results),
        "precision": results[0]["precision"],
        "gpu_memory_mb_per_run": max(memory) if memory else None,
        "startup_s": ready,
        "wall_s": time.perf_counter() - start,
    }


def whole_loop(args: argparse.Namespace, sizes: SimpleNamespace, budget: float) -> tuple[dict[str, Any], list[str]]:
    """Agent steps per second of one run and of N at once; the N to give a machine like this one."""
    start = time.perf_counter()
    levels, measured, skipped, failed = loop_levels(args), [], [], {}
    for n in levels:
        left = budget - (time.perf_counter() - start) - 5
        # A level takes about the last one's start-up (more with more runs) plus the window.
        estimate = measured[-1]["startup_s"] * 1.5 + sizes.loop_seconds if measured else sizes.loop_seconds
        if left < estimate or failed:
            skipped.append(n)
            continue
        try:
            measured.append(time_runs(n, args, sizes, timeout=left))
        except TimeoutError:  # out of time: the levels measured so far are kept
            skipped.append(n)
        except RuntimeError as error:  # a run failed; more runs at once would fail alike
            failed[n] = str(error)
    if not measured:
        raise RuntimeError(f"no number of runs at once was timed: {failed or f'no time left in {budget:g} s'}")
    single = measured[0]["agent_steps_per_s"] / measured[0]["runs"]
    best = max(measured, key=lambda level: level["agent_steps_per_s"])
    env_steps = 100_000 // ACTION_REPEAT
    lines = [
        f"DBCSAC, cartpole-swingup {sizes.loop_image_size}x{sizes.loop_image_size}, action repeat {ACTION_REPEAT}, batch "
        f"{sizes.loop_batch}, hidden {sizes.loop_hidden}, precision='auto' ({measured[0]['precision']}) on "
        f"{args.device}; each run its own process with one torch thread; {sizes.loop_seconds:.0f} s timed after "
        f"{sizes.loop_learning_starts} random steps and {sizes.loop_warmup_updates} updates; {os.cpu_count()} CPU cores",
        f"{'runs at once':>12} {'agent steps/s':>14} {'per run':>8} {'vs N x 1 run':>13} {'in updates':>11} "
        f"{'min/100k env steps':>19} {'GPU MB/run':>11}",
    ]
    for level in measured:
        per_run = level["agent_steps_per_s"] / level["runs"]
        memory = "-" if level["gpu_memory_mb_per_run"] is None else f"{level['gpu_memory_mb_per_run']:.0f}"
        level["efficiency"] = per_run / single
        lines.append(
            f"{level['runs']:>12} {level['agent_steps_per_s']:>14.1f} {per_run:>8.1f} {level['efficiency']:>13.2f} "
            f"{level['update_share']:>10.0%} {env_steps / per_run / 60:>19.1f} {memory:>11}"
        )
    more = best is measured[-1] and len(measured) > 1 and not skipped
    lines.append(
        f"most agent steps per second: {best['runs']} run{'s' if best['runs'] > 1 else ''} at once "
        f"({best['agent_steps_per_s']:.1f}/s, "
        f"{best['agent_steps_per_s'] / single:.1f}x one run)" + ("; more runs may still gain" if more else "")
    )
    for n, error in failed.items():
        lines.append(f"FAILED with {n} runs at once: {error}")
    if skipped:
        why = "after a failure" if failed else "out of time"
        lines.append(f"not timed ({why}): {', '.join(map(str, skipped))} runs at once")
    result = {"levels": measured, "skipped_levels": skipped, "failed_levels": failed, "best_runs": best["runs"]}
    return {**result, "status": "failed" if failed else "passed"}, lines


# ---------------------------------------------------------------------------------------------------------------------
# 5. MuJoCo's EGL rendering
# ---------------------------------------------------------------------------------------------------------------------


def egl_child(frames: int) -> None:
    """``--egl-child FRAMES``: the GL and EGL strings of MuJoCo's EGL context and renders per second at 84x84 (the
    last line printed, as JSON)."""
    # sb3_dbc is imported (at the top of this file) before dm-control: Triton's LLVM, docs/guides/installation.md.
    from dm_control import suite
    from OpenGL import EGL, GL

    physics = suite.load("cartpole", "swingup").physics
    physics.render(84, 84, camera_id=0)

    def strings() -> dict[str, str]:
        read = {"gl_vendor": GL.GL_VENDOR, "gl_renderer": GL.GL_RENDERER, "gl_version": GL.GL_VERSION}
        found = {key: GL.glGetString(name).decode() for key, name in read.items()}
        found["egl_vendor"] = EGL.eglQueryString(EGL.eglGetCurrentDisplay(), EGL.EGL_VENDOR).decode()
        return found

    with physics.contexts.gl.make_current() as context:
        found = context.call(strings)
    start = time.perf_counter()
    for _ in range(frames):
        physics.render(84, 84, camera_id=0)
    found["renders_per_s_84px"] = frames / (time.perf_counter() - start)
    print(json.dumps(found))


def egl_rendering(args: argparse.Namespace, sizes: SimpleNamespace) -> tuple[dict[str, Any], list[str]]:
    """MuJoCo's EGL context in a fresh process (``MUJOCO_GL=egl``): NVIDIA or Mesa, and how fast."""
    found = run_child(__file__, ["--egl-child", str(sizes.render_frames)], {"MUJOCO_GL": "egl"})
    text = " ".join(found[key] for key in ("gl_vendor", "gl_renderer", "egl_vendor"))
    if "NVIDIA" in text:
        found["kind"] = "NVIDIA (renders on the GPU)"
    elif "llvmpipe" in text or "softpipe" in text:
        found["kind"] = "Mesa's software renderer (renders on the CPU)"
    elif "Mesa" in text:
        found["kind"] = "Mesa"
    else:
        found["kind"] = "other"
    lines = [
        f"EGL vendor: {found['egl_vendor']}; OpenGL: {found['gl_vendor']}, {found['gl_renderer']}, {found['gl_version']}",
        f"that is {found['kind']}; {found['renders_per_s_84px']:.0f} renders/s of cartpole at 84x84 "
        f"({sizes.render_frames} renders, one process)",
    ]
    return found, lines


# ---------------------------------------------------------------------------------------------------------------------
# The command
# ---------------------------------------------------------------------------------------------------------------------


def parse_arguments(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true", help="the same steps on the CPU at tiny sizes (under 2 min)")
    parser.add_argument("--device", default=None, help="the device to check (default: cuda; cpu with --quick)")
    parser.add_argument("--output", default=None, help="folder of the JSON and the table (default: docs/results/gpu)")
    parser.add_argument("--name", default=None, help="their file name (default: the GPU's name, e.g. nvidia-h100-80gb-hbm3)")
    parser.add_argument("--only", default=None, help=f"a comma-separated subset of the steps: {', '.join(STEPS)}")
    runs = "runs at once to time, e.g. 1,4,8 (default: 1 and a quarter, half and all of the CPU cores)"
    parser.add_argument("--loop-runs", default=None, help=runs)
    threads = "torch threads of this process (default: torch's choice; 1 with --quick)"
    parser.add_argument("--threads", type=int, default=None, help=threads)
    parser.add_argument("--budget-scale", type=float, default=1.0, help="multiply every step's time cap (a busy machine)")
    parser.add_argument("--loop-child", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--egl-child", type=int, default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(None if argv is None else list(argv))
    if args.loop_child or args.egl_child is not None:
        return args
    args.device = args.device or ("cpu" if args.quick else "cuda")
    try:
        device = th.device(args.device)
    except RuntimeError:
        parser.error(f"--device {args.device!r} is not a torch device (e.g. cuda, cuda:1, cpu)")
    if device.type == "cuda" and not th.cuda.is_available():
        parser.error(
            f"--device {args.device}: no CUDA GPU here (torch {th.__version__}, built with CUDA {th.version.cuda}): "
            "run this on a GPU machine (make setup installs PyPI's CUDA build of torch), or pass --quick for the "
            "CPU smoke run"
        )
    args.threads = args.threads or (1 if args.quick else None)
    if args.threads is not None:
        if args.threads < 1:
            parser.error(f"--threads {args.threads}: give at least 1")
        th.set_num_threads(args.threads)  # one, on a small shared CPU: threads waiting at barriers cost the most there
    if not args.budget_scale > 0:
        parser.error(f"--budget-scale {args.budget_scale}: give a factor above 0")
    if args.only:
        args.only = [name.strip() for name in args.only.split(",")]
        for name in args.only:
            try:
                check_choice("--only step", name, STEPS)
            except ValueError as error:
                parser.error(str(error))
    if args.loop_runs:
        try:
            args.loop_runs = [int(n) for n in args.loop_runs.split(",")]
        except ValueError:
            parser.error(f"--loop-runs {args.loop_runs!r}: give whole numbers separated by commas, e.g. 1,4,8")
        if any(n < 1 for n in args.loop_runs):
            parser.error(f"--loop-runs {args.loop_runs}: every number of runs must be at least 1")
    return args


def main(argv: Sequence[str] | None = None) -> dict[str, Any] | None:
    """Run the check; return the JSON's content (``None`` in a child process)."""
    args = parse_arguments(argv)
    if args.loop_child:
        loop_child(args.loop_child)
        return None
    if args.egl_child is not None:
        egl_child(args.egl_child)
        return None
    mode = "quick" if args.quick else "full"
    sizes = SimpleNamespace(**SIZES[mode])
    device = th.device(args.device)
    name = args.name or machine_name(device) + ("-quick" if args.quick else "")
    default_output = BENCHMARKS / "output" / "gpu_check" if args.quick else ROOT / "docs" / "results" / "gpu"
    output = Path(args.output) if args.output else default_output
    machine = describe(device)
    started = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")
    command = "python benchmarks/gpu_check.py" + "".join(f" {arg}" for arg in (sys.argv[1:] if argv is None else argv))
    header = {"name": name, "command": command, "mode": mode, "started": started, "machine": machine}
    lines = [
        f"sb3-dbc {__version__} (commit {str(machine['git_commit'])[:10]}), torch {th.__version__} (CUDA "
        f"{th.version.cuda}), Python {machine['python']}; {machine['cpu']}",
        f"device {machine['device']}; native bf16: {'yes' if machine['bf16_native'] else 'no'}; "
        f"precision='auto' picks {machine['precision_auto']}",
    ]
    if device.type == "cuda":
        lines.append(f"GPU memory {machine['gpu_memory_gib']} GiB, driver {machine['driver']}, cuDNN {machine['cudnn']}")
    report = Report(output / f"{name}.json", header, lines)
    steps = {
        "cuda tests": lambda budget: cuda_tests(args, budget),
        "parity": lambda budget: parity(args, sizes),
        "update throughput": lambda budget: update_throughput(args, sizes),
        "whole loop": lambda budget: whole_loop(args, sizes, budget),
        "EGL rendering": lambda budget: egl_rendering(args, sizes),
    }
    for step in STEPS:
        if args.only and step not in args.only:
            report.skip(step, "not in --only")
            continue
        budget = BUDGETS[mode][step] * args.budget_scale
        report.run(step, lambda step=step, budget=budget: steps[step](budget), budget)
    report.finish()
    print(f"\nwrote {report.json_path} and {report.md_path}")
    return report.data


if __name__ == "__main__":
    main()
