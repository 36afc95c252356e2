"""The benchmark machinery (sb3_dbc.experiments): the sweep's resume and the update-timing helpers, without training."""

import argparse
import json
import os
import pickle
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest
from stable_baselines3.common.buffers import ReplayBuffer

from sb3_dbc.experiments import benchmark_cli, methods, pool, run_folders, timing
from sb3_dbc.experiments.pixel_run import RunSpec
from sb3_dbc.experiments.pool import run_sweep
from sb3_dbc.experiments.run_folders import load_result


def fake_run(spec: RunSpec) -> dict:
    """Stands in for train_run in the sweep's worker: writes result.json at once (and a mark that it ran)."""
    folder = Path(spec.folder)
    folder.mkdir(parents=True, exist_ok=True)
    result = {"spec": json.loads(json.dumps(asdict(spec))), "final_return": float(spec.seed), "seconds": 0.0}
    (folder / "result.json").write_text(json.dumps(result))
    (folder / "ran").touch()
    return result


def refuse_to_run(spec: RunSpec) -> dict:
    raise AssertionError(f"{spec.folder} has a result and must not run again")


def specs_in(folder: Path, steps: int = 10) -> list[RunSpec]:
    return [RunSpec("dbcsac", "cartpole", "swingup", seed, steps, str(folder / f"dbcsac_seed{seed}")) for seed in (0, 1)]


def report(result: dict) -> str:
    return f"seed {result['spec']['seed']}: {result['final_return']}"


def test_a_finished_runs_result_makes_a_rerun_skip_it(tmp_path, capsys):
    first, second = specs_in(tmp_path)
    fake_run(first)  # a run that finished earlier
    (Path(first.folder) / "ran").unlink()
    results = run_sweep([first, second], workers=1, report=report, run=fake_run)
    assert [result["final_return"] for result in results] == [0.0, 1.0]  # in the order of the specs
    assert not (Path(first.folder) / "ran").exists() and (Path(second.folder) / "ran").exists()
    printed = capsys.readouterr().out
    assert "[stored] seed 0: 0.0" in printed and "1 runs to train (1 stored)" in printed
    # Every run has its result now: a rerun trains nothing.
    again = run_sweep([first, second], workers=2, report=report, run=refuse_to_run)
    assert again == results
    assert "0 new runs" in capsys.readouterr().out


def test_a_stored_result_with_other_settings_is_refused(tmp_path):
    spec, _ = specs_in(tmp_path)
    assert load_result(spec) is None
    fake_run(spec)
    assert load_result(spec)["final_return"] == 0.0
    longer, _ = specs_in(tmp_path, steps=20)
    with pytest.raises(ValueError, match="written by a run with other settings"):
        load_result(longer)
    # The folder may be written another way (relative or absolute): only the settings are compared.
    moved = RunSpec(**{**asdict(spec), "folder": str(Path(spec.folder).resolve())})
    assert load_result(moved)["final_return"] == 0.0


def test_run_spec_and_sweep_check_their_arguments(tmp_path):
    with pytest.raises(ValueError, match="Unknown method 'dbc'"):
        RunSpec("dbc", "cartpole", "swingup", 0, 10, str(tmp_path))
    with pytest.raises(ValueError, match="steps must be an integer >= 1, got 0"):
        RunSpec("sac", "cartpole", "swingup", 0, 0, str(tmp_path))
    with pytest.raises(ValueError, match="workers must be an integer >= 1, got 0"):
        run_sweep([], workers=0, report=report)


def test_common_sweep_arguments(tmp_path):
    parser = argparse.ArgumentParser()
    benchmark_cli.add_common_arguments(parser, steps=123, output=tmp_path / "out")
    args = parser.parse_args([])
    assert (args.steps, args.output, args.seeds) == (123, str(tmp_path / "out"), [0, 1, 2])
    assert args.methods == ["dbcsac", "sac", "reconstruction"]


class CountingModel:
    def __init__(self, log: list) -> None:
        self.log = log

    def train(self, gradient_steps: int, batch_size: int) -> None:
        self.log.append((self, gradient_steps, batch_size))


def test_time_train_steps_interleaves_the_contenders_and_prints_ratios(capsys):
    log: list = []
    contenders = {"a": CountingModel(log), "b": CountingModel(log)}
    args = argparse.Namespace(rounds=3, steps=2, batch_size=8, device="cpu", channels=9, image_size=16, action_dim=2)
    per_step = timing.time_train_steps(contenders, args)
    assert [len(times) for times in per_step.values()] == [3, 3]
    assert [model for model, _, _ in log] == [contenders["a"], contenders["b"]] * 3  # one of each per round
    assert {(steps, batch) for _, steps, batch in log} == {(2, 8)}
    timing.print_timings({"a": [2.0, 4.0, 3.0], "b": [6.0, 6.0, 6.0]}, "a", args, "note")
    lines = capsys.readouterr().out.splitlines()
    assert "batch 8, obs 9x16x16, 2-d actions, note; 3 rounds x 2 steps" in lines[0]
    assert lines[2].split()[1:] == ["3.0", "2.0", "1.00"] and lines[3].split()[1:] == ["6.0", "6.0", "2.00"]


def test_timing_arguments_and_the_replay_buffer_filled_directly():
    args = timing.parse_timing_arguments("d", steps=5, transitions=600, argv=["--quick"])
    assert (args.image_size, args.rounds, args.steps, args.transitions) == (48, 2, 2, 200)
    assert timing.parse_timing_arguments("d", steps=5, transitions=600, argv=[]).steps == 5
    env = timing.ShapesOnlyEnv(channels=6, size=8, action_dim=3)
    buffer = ReplayBuffer(10, env.observation_space, env.action_space)
    timing.fill_buffer(buffer, 4, np.random.default_rng(0))
    assert buffer.pos == 4 and buffer.observations[:4].any() and not buffer.observations[4:].any()
    assert buffer.sample(2).observations.shape == (2, 6, 8, 8)


def test_a_run_stored_before_a_setting_existed_resumes_with_its_default(tmp_path):
    spec, _ = specs_in(tmp_path)
    fake_run(spec)
    path = Path(spec.folder) / "result.json"
    stored = json.loads(path.read_text())
    del stored["spec"]["probes"], stored["spec"]["probe_freq"]  # as written before those settings existed
    path.write_text(json.dumps(stored))
    assert load_result(spec)["final_return"] == 0.0
    with pytest.raises(ValueError, match="written by a run with other settings"):
        load_result(RunSpec(**{**asdict(spec), "probe_freq": 5}))
    with pytest.raises(ValueError, match="probe_freq must be an integer >= 0, got -1"):
        RunSpec(**{**asdict(spec), "probe_freq": -1})


def test_a_run_stored_in_another_clone_resumes_with_its_probes_found_by_file_name(tmp_path):
    spec, _ = specs_in(tmp_path)
    spec = RunSpec(**{**asdict(spec), "probes": {"held-out video": "/elsewhere/probes/task_video.npy"}})
    fake_run(spec)
    here = RunSpec(**{**asdict(spec), "probes": {"held-out video": str(tmp_path / "probes" / "task_video.npy")}})
    assert load_result(here)["final_return"] == 0.0
    other_file = RunSpec(**{**asdict(spec), "probes": {"held-out video": "/elsewhere/probes/task_gas.npy"}})
    with pytest.raises(ValueError, match="written by a run with other settings"):
        load_result(other_file)
    other_name = RunSpec(**{**asdict(spec), "probes": {"ideal gas": "/elsewhere/probes/task_video.npy"}})
    with pytest.raises(ValueError, match="written by a run with other settings"):
        load_result(other_name)


def test_every_method_names_a_class_of_the_package():
    import sb3_dbc

    for name, method in methods.METHODS.items():
        assert issubclass(getattr(sb3_dbc, method.algo), sb3_dbc.ObjectiveSAC), name
        assert method.label


def test_method_settings_merge_into_the_scaffold_key_by_key():
    merged = methods.merge_kwargs(methods.CPU_MODEL_KWARGS, methods.METHOD_KWARGS["dbcsac_tanh"], {"precision": "bf16"})
    assert merged["policy_kwargs"] == {
        "net_arch": [256, 256],
        "features_extractor_kwargs": {"features_dim": 50, "use_tanh": True},
    }
    assert merged["batch_size"] == 64 and merged["precision"] == "bf16"
    assert "use_tanh" not in methods.CPU_MODEL_KWARGS["policy_kwargs"]["features_extractor_kwargs"]  # copies, not edits


def test_describe_machine_names_the_cpu_and_its_cores():
    text = benchmark_cli.describe_machine()
    assert f"{os.cpu_count()} cores" in text and text.split(",")[0].strip()


def test_sweep_header_counts_runs_and_names_the_wall_time_only_when_it_trained():
    results = [{"seconds": 90.0}, {"seconds": 30.0}]
    trained = benchmark_cli.sweep_header(results, 5, workers=2, wall_minutes=1.25)
    assert trained.startswith("2 of 5 runs stored; 2.0 min of run time; this call's wall time 1.2 min; machine: ")
    assert trained.endswith(", 2 runs at a time.")
    summarised = benchmark_cli.sweep_header(results, 5, workers=2, wall_minutes=None)
    assert "summarised from the stored runs" in summarised and "wall time" not in summarised


# A timing script whose "measure" reports which allocator and ISA its process ran under, as fake timings.
SETTINGS_SCRIPT = """
import os, sys
sys.path.insert(0, {root!r})
from sb3_dbc.experiments import timing

def measure(args):
    if args.flops:
        print("counted once")
    isa = os.environ.get("ONEDNN_MAX_CPU_ISA", "")
    tuned = 10.0 if args.allocator == "tuned" else 20.0
    return {{"base": [tuned, tuned], "other": [3 * tuned + (1.0 if isa else 0.0)] * 2}}

timing.timing_main(measure, "base", lambda args: "fake", __file__, "d", steps=1, transitions=1,
                   extra=lambda parser: parser.add_argument("--flops", action="store_true"),
                   first_setting_only=["--flops"])
"""


def test_timing_main_times_each_setting_in_its_own_process_and_prints_them_side_by_side(tmp_path, capsys):
    script = tmp_path / "fake_speed.py"
    script.write_text(SETTINGS_SCRIPT.format(root=str(Path(__file__).resolve().parents[1])))
    results = timing.timing_main(
        lambda args: pytest.fail("the parent measures nothing"),
        "base",
        lambda args: "fake",
        str(script),
        "d",
        steps=1,
        transitions=1,
        extra=lambda parser: parser.add_argument("--flops", action="store_true"),
        argv=["--isa", "AVX2", "--allocator", "default", "--flops"],
        first_setting_only=["--flops"],
    )
    assert list(results) == ["default ISA, default malloc", "AVX2, default malloc"]
    out = capsys.readouterr().out
    assert out.count("counted once") == 1  # --flops went to the first setting's process only
    assert "\ndefault ISA, default malloc:" in out and "\nAVX2, default malloc (ONEDNN_MAX_CPU_ISA=AVX2):" in out
    side_by_side = out[out.index("each setting in its own process") :].splitlines()
    assert side_by_side[2].split()[0] == "base" and side_by_side[2].count("(1.00)") == 2
    # the other contender: 3x the base, plus the 1 ms of the process where ONEDNN_MAX_CPU_ISA was set
    assert side_by_side[3].split()[1:] == ["60.0", "(3.00)", "61.0", "(3.05)"]


def test_timing_settings_cross_the_isas_with_the_allocators():
    args = argparse.Namespace(isa="AVX2", allocator="both")
    settings = timing.timing_settings(args)
    assert [(label, env, allocator) for label, env, allocator in settings] == [
        ("default ISA, tuned malloc", {}, "tuned"),
        ("default ISA, default malloc", {}, "default"),
        ("AVX2, tuned malloc", {"ONEDNN_MAX_CPU_ISA": "AVX2"}, "tuned"),
        ("AVX2, default malloc", {"ONEDNN_MAX_CPU_ISA": "AVX2"}, "default"),
    ]
    assert timing.timing_settings(argparse.Namespace(isa=None, allocator="tuned")) == [
        ("default ISA, tuned malloc", {}, "tuned")
    ]


def test_a_timing_child_takes_one_allocator():
    with pytest.raises(SystemExit):
        timing.parse_timing_arguments("d", steps=1, transitions=1, argv=["--child-json", "--allocator", "both"])


def test_a_run_folder_is_trained_by_one_process_at_a_time(tmp_path):
    folder = tmp_path / "run"
    handle = run_folders.lock_run_folder(folder)
    busy = rf"{folder} is being trained by another process \(pid {os.getpid()} on "
    with pytest.raises(run_folders.RunFolderBusy, match=busy):
        run_folders.lock_run_folder(folder)
    with pytest.raises(run_folders.RunFolderBusy) as caught:
        run_folders.lock_run_folder(folder)
    busy = caught.value
    assert (busy.folder, busy.holder) == (str(folder), f"pid {os.getpid()} on {os.uname().nodename}")
    assert str(pickle.loads(pickle.dumps(busy))) == str(busy)  # a worker's exception reaches its sweep
    run_folders.unlock_run_folder(handle)
    assert not (folder / run_folders.LOCK_FILE).exists()
    run_folders.unlock_run_folder(run_folders.lock_run_folder(folder))  # free again


def finish_seed_0_then_run(spec: RunSpec) -> dict:
    """Stands in for another process that finishes seed 0's run while this sweep trains seed 1."""
    if spec.seed == 1:
        fake_run(RunSpec(**{**asdict(spec), "seed": 0, "folder": str(Path(spec.folder).parent / "dbcsac_seed0")}))
    return fake_run(spec)


def test_a_sweep_leaves_a_run_another_process_trains_to_it_and_takes_the_next(tmp_path, capsys):
    first, second = specs_in(tmp_path)
    other_process = run_folders.lock_run_folder(first.folder)  # another sweep training seed 0
    try:
        results = run_sweep([first, second], workers=1, report=report, run=fake_run)
        printed = capsys.readouterr().out
        assert [result["final_return"] for result in results] == [1.0]  # seed 0 is not here: it is not finished
        assert not (Path(first.folder) / "ran").exists() and (Path(second.folder) / "ran").exists()
        assert f"[busy] {first.folder}: trained by pid {os.getpid()} on " in printed
        assert f"1 runs left to the processes training them: {first.folder}" in printed
        assert "for 1 new runs" in printed
        # If it finishes while this sweep trains the others, the sweep ends with its result too.
        (Path(second.folder) / "result.json").unlink()
        results = run_sweep([first, second], workers=1, report=report, run=finish_seed_0_then_run)
        assert [result["final_return"] for result in results] == [0.0, 1.0]
        assert "[stored] seed 0: 0.0 (by another process)" in capsys.readouterr().out
    finally:
        run_folders.unlock_run_folder(other_process)


def test_a_run_finished_by_another_process_is_not_trained_again(tmp_path):
    first, _ = specs_in(tmp_path)
    assert pool.run_locked(fake_run, first)["final_return"] == 0.0
    # The sweep found no result when it started; another process wrote it before this worker took the run.
    assert pool.run_locked(refuse_to_run, first)["final_return"] == 0.0
    handle = run_folders.lock_run_folder(first.folder)
    try:
        left = pool.run_locked(refuse_to_run, first)
        assert left == run_folders.LeftToAnotherProcess(first.folder, f"pid {os.getpid()} on {os.uname().nodename}")
    finally:
        run_folders.unlock_run_folder(handle)


ORPHAN_SWEEP = """
import multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor
sys.path.insert(0, {root!r})
from sb3_dbc.experiments.pool import exit_with_the_sweep

def long_run(pid_file):
    open(pid_file, "w").write(str(os.getpid()))
    time.sleep(120)

if __name__ == "__main__":
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(1, mp_context=context, initializer=exit_with_the_sweep, initargs=(os.getpid(), 0.2)) as pool:
        pool.submit(long_run, sys.argv[1]).result()
"""


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="watches the worker through /proc (Linux)")
def test_the_workers_of_a_killed_sweep_stop_instead_of_training_on(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    script, pid_file = tmp_path / "sweep.py", tmp_path / "worker.pid"
    script.write_text(ORPHAN_SWEEP.format(root=str(Path(__file__).resolve().parents[1])))
    driver = subprocess.Popen([sys.executable, str(script), str(pid_file)])
    deadline = time.monotonic() + 60
    while not (pid_file.exists() and pid_file.read_text()) and time.monotonic() < deadline:
        time.sleep(0.1)
    worker = int(pid_file.read_text())
    driver.send_signal(signal.SIGKILL)
    driver.wait()
    deadline = time.monotonic() + 15
    while Path(f"/proc/{worker}").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    alive = Path(f"/proc/{worker}").exists() and "Z" not in Path(f"/proc/{worker}/stat").read_text().split()[2]
    if alive:
        os.kill(worker, signal.SIGKILL)
    assert not alive, "the worker outlived its sweep"
