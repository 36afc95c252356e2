"""benchmarks/gpu_check.py, the check for a GPU machine: its ``--quick`` mode runs every step on the CPU (so that the
script cannot rot while no GPU is at hand), a failing or slow step is recorded and the rest still run, the GPU's
random draws come from the CPU's generator, the bf16 code paths (on an emulated bf16 CPU), and its argument errors."""

import json
import re
import subprocess
import sys
import time
import types
from pathlib import Path

import pytest
import torch as th
from benchmark_modules import load_benchmark
from dbc_fakes import single_thread  # noqa: F401  (a fixture)

from sb3_dbc.common.precision import bf16_supported

ROOT = Path(__file__).resolve().parents[1]
gpu_check = load_benchmark("gpu_check")
FLOAT32_CONTENDERS = ["SB3 SAC CnnPolicy", "DBCSAC fused", "DBCSAC sequential", "DrQ (K = M = 2)", "DBCSAC conv trunk alone"]


@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    """``python benchmarks/gpu_check.py --quick`` as a user runs it: its output, JSON and text table."""
    output = tmp_path_factory.mktemp("gpu_check")
    # --budget-scale 4: the quick steps take seconds, but a machine shared with other work can slow them a lot.
    command = [sys.executable, "benchmarks/gpu_check.py", "--quick", "--output", str(output), "--name", "quick"]
    command += ["--budget-scale", "4"]
    completed = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=3600)
    assert completed.returncode == 0, completed.stderr[-3000:]
    return completed, json.loads((output / "quick.json").read_text()), (output / "quick.md").read_text()


def steps_of(data):
    return {entry["step"]: entry for entry in data["steps"]}


def test_quick_mode_runs_every_step_in_order_and_writes_the_json_and_table(quick_run):
    completed, data, md = quick_run
    assert [entry["step"] for entry in data["steps"]] == list(gpu_check.STEPS)
    assert {entry["step"]: entry["status"] for entry in data["steps"]} == dict.fromkeys(gpu_check.STEPS, "passed")
    assert all(entry["seconds"] > 0 for entry in data["steps"])
    assert data["mode"] == "quick" and re.fullmatch(
        r"python benchmarks/gpu_check.py --quick --output \S+ --name quick --budget-scale 4", data["command"]
    )
    assert data["machine"]["device"].startswith("cpu (") and data["machine"]["precision_auto"] in ("float32", "bf16")
    # The text table is what the command printed, line for line.
    assert md.startswith("# GPU check: quick\n") and "```text\n" in md
    table = md.split("```text\n", 1)[1].split("\n```", 1)[0].splitlines()
    printed = completed.stdout.splitlines()
    assert len(table) > 40 and all(line in printed for line in table)
    headings = [f"== {step} == (at most {gpu_check.BUDGETS['quick'][step] * 4:g} s)" for step in gpu_check.STEPS]
    assert [line for line in table if line.startswith("== ")] == [*headings, "== summary =="]


@pytest.mark.skipif(th.cuda.is_available(), reason="on a machine with CUDA the CUDA tests run")
def test_quick_mode_runs_the_cuda_tests_which_skip_without_cuda(quick_run):
    _, data, md = quick_run
    result = steps_of(data)["cuda tests"]["result"]
    assert result["command"].endswith("-m cuda -p no:cacheprovider tests/test_cuda.py")
    assert result["returncode"] == 0 and result["failed"] == []
    assert result["counts"]["skipped"] >= 15 and "passed" not in result["counts"]
    assert "(every CUDA test skipped: no CUDA GPU here)" in md


def test_quick_mode_parity_on_the_cpu(quick_run):
    _, data, md = quick_run
    rows = steps_of(data)["parity"]["result"]["rows"]
    assert {row["method"] for row in rows} == {"DBCSAC fused", "DrQ (K = M = 2)"}
    checked = [row for row in rows if "within_tolerance" in row]
    assert {row["mode"] for row in checked} >= {"float32, TF32 off", "float32, torch defaults"}
    for row in checked:  # the CPU against itself: the same update exactly
        assert row["within_tolerance"] and row["losses"] >= 3 and row["gradients"] > 10
        if row["mode"].startswith("float32"):
            assert row["losses_max_rel"] == row["gradients_rel"] == row["parameter_change_rel"] == 0.0
    yardsticks = [row for row in rows if row["mode"] == "CPU, weights x (1 + 1e-6 noise)"]
    assert len(yardsticks) == 2 and all(0 < row["gradients_rel"] < 1e-3 for row in yardsticks)
    if not bf16_supported("cpu"):
        assert [row["note"] for row in rows if row["mode"] == "bf16"] == [gpu_check.NOT_SUPPORTED] * 2
        assert f"\n{gpu_check.NOT_SUPPORTED}\n" in md


def test_quick_mode_update_throughput_and_floor(quick_run):
    _, data, md = quick_run
    result = steps_of(data)["update throughput"]["result"]
    assert list(result["batches"]) == ["8", "16"]
    assert isinstance(result["matmul_tflops"]["float32"], float) and result["matmul_tflops"]["float32"] > 0
    for rows in result["batches"].values():
        assert FLOAT32_CONTENDERS == [name for name in rows if "bf16" not in name]
        assert rows["SB3 SAC CnnPolicy"]["ratio_to_sb3_sac_float32"] == 1.0
        conv = {name: row["conv_gflop"] for name, row in rows.items()}
        # The sequential order makes one more conv pass than the fused one; the trunk alone does the fused step's.
        assert 0 < conv["SB3 SAC CnnPolicy"] < conv["DBCSAC fused"] < conv["DBCSAC sequential"]
        assert conv["DBCSAC conv trunk alone"] == pytest.approx(conv["DBCSAC fused"])
        for row in rows.values():
            assert row["median_ms"] > 0 and row["conv_floor_ms"] > 0
            assert row["floor_share"] == pytest.approx(row["conv_floor_ms"] / row["median_ms"])
    if bf16_supported("cpu"):
        assert "DBCSAC fused, bf16" in result["batches"]["8"]
    else:
        assert result["note"] == gpu_check.NOT_SUPPORTED and result["matmul_tflops"]["bf16"] == gpu_check.NOT_SUPPORTED
        assert "matrix products, TFLOP/s: float32 " in md and ", bf16: not supported here\n" in md


def test_quick_mode_whole_loop_and_egl_rendering(quick_run):
    _, data, md = quick_run
    loop = steps_of(data)["whole loop"]["result"]
    assert [level["runs"] for level in loop["levels"]] == [1, 2]
    assert loop["skipped_levels"] == [] and loop["failed_levels"] == {}
    for level in loop["levels"]:
        assert len(level["per_run_agent_steps_per_s"]) == level["runs"]
        assert level["agent_steps_per_s"] == pytest.approx(sum(level["per_run_agent_steps_per_s"]))
        assert 0 < level["update_share"] < 1 and level["gpu_memory_mb_per_run"] is None
    assert loop["best_runs"] in (1, 2) and re.search(r"most agent steps per second: (1 run|2 runs) at once", md)
    egl = steps_of(data)["EGL rendering"]["result"]
    assert egl["egl_vendor"] and egl["gl_renderer"] and egl["renders_per_s_84px"] > 0
    assert egl["kind"] in ("NVIDIA (renders on the GPU)", "Mesa's software renderer (renders on the CPU)", "Mesa", "other")


def test_a_failing_or_slow_step_is_recorded_and_the_rest_still_run(tmp_path):
    report = gpu_check.Report(tmp_path / "m.json", {"name": "m", "command": "c", "mode": "quick", "started": "now"}, [])

    def fails():
        raise ValueError("bad value 3")

    def too_slow():
        time.sleep(30)

    def passes():
        assert [entry["status"] for entry in json.loads((tmp_path / "m.json").read_text())["steps"]] == ["error", "timed out"]
        return {"answer": 42}, ["the answer: 42"]

    start = time.perf_counter()
    report.run("first", fails, budget=10)
    report.run("second", too_slow, budget=0.5)
    report.run("third", passes, budget=10)
    report.skip("fourth", "not in --only")
    report.finish()
    assert time.perf_counter() - start < 10
    data = json.loads((tmp_path / "m.json").read_text())
    first, second, third, fourth = data["steps"]
    assert first["status"] == "error" and first["error"] == "ValueError: bad value 3" and "fails" in first["traceback"]
    assert second["status"] == "timed out" and second["error"] == "StepTimeout: ran past its budget of 0.5 s"
    assert 0.4 < second["seconds"] < 5
    assert third["status"] == "passed" and third["result"] == {"answer": 42}
    assert fourth == {"step": "fourth", "status": "skipped", "why": "not in --only"}
    md = (tmp_path / "m.md").read_text()
    assert "ERROR: ValueError: bad value 3\n" in md and "TIMED OUT: StepTimeout" in md and "the answer: 42" in md
    assert "skipped: not in --only" in md and re.search(r"\nfirst +error +\d", md)


def test_random_draws_on_another_device_come_from_the_cpu_generator():
    """Draws for a tensor on another device (here ``meta``, a device without data) take the CPU generator's numbers,
    so a GPU update and a CPU one seeded alike draw alike; CPU draws are unchanged, and the patch ends with the
    context."""
    originals = th.randn, th.randn_like, th.randint, th.randperm, th.Tensor.normal_
    draws = {
        "randn": lambda device: th.randn(2, 3, device=device),
        "randn_like": lambda device: th.randn_like(th.empty(2, 3, device=device)),
        "normal_": lambda device: th.empty(2, 3, device=device).normal_(),
        "randint": lambda device: th.randint(0, 9, (4,), device=device),
        "randperm": lambda device: th.randperm(5, device=device),
    }
    for name, draw in draws.items():
        th.manual_seed(0)
        draw("cpu")
        expected = draw("cpu")  # the CPU generator's second draw
        with gpu_check.random_draws_on_cpu():
            th.manual_seed(0)
            elsewhere = draw("meta")
            assert elsewhere.device.type == "meta" and elsewhere.shape == expected.shape, name
            assert th.equal(draw("cpu"), expected), name  # the meta draw took the CPU generator's first numbers
    assert (th.randn, th.randn_like, th.randint, th.randperm, th.Tensor.normal_) == originals
    generator = th.Generator().manual_seed(3)
    with gpu_check.random_draws_on_cpu():  # an explicit generator is left alone
        assert th.equal(
            th.randint(0, 9, (4,), generator=generator), th.randint(0, 9, (4,), generator=th.Generator().manual_seed(3))
        )


@pytest.mark.usefixtures("single_thread")
def test_the_bf16_code_paths_on_a_cpu_with_emulated_bf16():
    """What runs on a GPU with bf16: the bf16 parity rows and the bf16 contenders, here on the CPU with bfloat16
    emulated by PyTorch (slow, so at the smallest sizes)."""
    sizes = types.SimpleNamespace(
        **{**gpu_check.SIZES["quick"], "image_size": 36, "hidden": 8, "parity_batch": 2, "batch_sizes": (2,)},
    )
    sizes.transitions, sizes.matmul_size = 4, 32
    args = types.SimpleNamespace(device="cpu")
    with gpu_check.cpu_bf16():
        result, lines = gpu_check.parity(args, sizes)
        throughput, _ = gpu_check.update_throughput(args, sizes)
    modes = [row["mode"] for row in result["rows"] if row["method"] == "DBCSAC fused"]
    assert modes[-3:] == [
        "bf16: CPU's against CPU float32",
        "bf16: device's against CPU float32",
        "bf16: device's against CPU's bf16",
    ]
    rows = {row["mode"]: row for row in result["rows"] if row["method"] == "DrQ (K = M = 2)"}
    checked = rows["bf16: device's against CPU float32"]
    assert checked["within_tolerance"] and result["status"] == "passed" and gpu_check.NOT_SUPPORTED not in lines
    yardstick = rows["bf16: CPU's against CPU float32"]
    assert checked["tolerance_gradients"] == max(2 * yardstick["gradients_rel"], 1e-2)
    assert 0 < yardstick["gradients_rel"]  # bf16 does change the update
    assert rows["bf16: device's against CPU's bf16"]["gradients_rel"] == 0.0  # the same device here
    assert isinstance(throughput["matmul_tflops"]["bf16"], float) and throughput["precisions"] == ["float32", "bf16"]
    names = list(throughput["batches"]["2"])
    assert names == FLOAT32_CONTENDERS + [
        "SB3 SAC CnnPolicy, bf16 autocast",
        "DBCSAC fused, bf16",
        "DBCSAC sequential, bf16",
        "DrQ (K = M = 2), bf16",
        "DBCSAC conv trunk alone, bf16",
    ]
    row = throughput["batches"]["2"]["DBCSAC fused, bf16"]
    assert row["conv_floor_ms"] == pytest.approx(row["conv_gflop"] / throughput["matmul_tflops"]["bf16"])


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--quick", "--only", "parity,partiy"], "Unknown --only step 'partiy'"),
        (["--quick", "--loop-runs", "1,x"], "--loop-runs '1,x': give whole numbers separated by commas"),
        (["--quick", "--loop-runs", "0,2"], "every number of runs must be at least 1"),
        (["--quick", "--budget-scale", "0"], "--budget-scale 0.0: give a factor above 0"),
        (["--quick", "--device", "gpu"], "--device 'gpu' is not a torch device"),
    ],
)
def test_bad_arguments_are_refused_in_one_line(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_info:
        gpu_check.parse_arguments(argv)
    assert exit_info.value.code == 2 and message in capsys.readouterr().err


@pytest.mark.skipif(th.cuda.is_available(), reason="this machine has CUDA")
def test_without_cuda_the_full_check_says_to_use_a_gpu_machine_or_quick(capsys):
    with pytest.raises(SystemExit):
        gpu_check.parse_arguments([])
    err = capsys.readouterr().err
    assert "--device cuda: no CUDA GPU here" in err and "pass --quick for the CPU smoke run" in err
