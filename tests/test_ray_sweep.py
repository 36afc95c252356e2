"""Sweeps on Ray (``sb3-dbc sweep``, ``run_sweep(..., ray=...)``): the local default, a two-node cluster that loses a
node, a worker SIGKILLed mid-run. ``make test-ray`` runs these inside a network namespace holding only loopback."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path

import pytest
import torch as th
import yaml

ray = pytest.importorskip("ray")

from sb3_dbc.checkpoints import complete_checkpoints  # noqa: E402
from sb3_dbc.cli import main  # noqa: E402
from sb3_dbc.cli.sweep import load_sweep, train_zoo_run  # noqa: E402
from sb3_dbc.experiments.pixel_run import RunSpec  # noqa: E402
from sb3_dbc.experiments.pool import run_sweep  # noqa: E402
from sb3_dbc.experiments.ray_backend import RayOptions, read_attempts  # noqa: E402

SMOKE = Path(__file__).resolve().parents[1] / "zoo_configs" / "sweeps" / "smoke.yml"
# This process's network namespace holds loopback alone (what `make test-ray` sets up with `unshare --net`).
ONLY_LOOPBACK = [name for _, name in socket.if_nameindex()] == ["lo"]
pytestmark = [
    pytest.mark.ray,
    pytest.mark.skipif(not ONLY_LOOPBACK, reason="starts Ray: run through `make test-ray` (a loopback-only netns)"),
]
# The test module's functions go to the workers by value (they cannot import the tests folder).
ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])


def assert_loopback_only() -> None:
    addresses = {node["NodeManagerAddress"] for node in ray.nodes() if node["Alive"]}
    assert addresses == {"127.0.0.1"}, addresses


def wait_for(condition, seconds: float = 300.0) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_the_smoke_sweep_on_a_local_ray_then_a_rerun_runs_nothing(tmp_path, capsys):
    ray.init(include_dashboard=False)  # what the command starts without --address, started here to check it first
    assert_loopback_only()
    output = tmp_path / "smoke"
    try:
        assert main(["sweep", str(SMOKE), "--output", str(output)]) == 0
        specs = load_sweep(SMOKE, output)
        for spec in specs:
            folder = Path(spec.folder)
            result = json.loads((folder / "result.json").read_text())
            assert result["counters"]["num_timesteps"] == 600 and result["final_return"] is not None
            assert (folder / "sb3_dbc-cartpole-swingup-v0" / "config.yml").is_file()  # train's layout
            assert (folder / "sb3_dbc-cartpole-swingup-v0.zip").is_file() and (folder / "evaluations.npz").is_file()
            assert len(read_attempts(folder)) == 1
        capsys.readouterr()
        assert main(["sweep", str(SMOKE), "--output", str(output)]) == 0
        assert capsys.readouterr().out.count("[stored]") == 4
        assert all(len(read_attempts(spec.folder)) == 1 for spec in specs)  # nothing ran again
    finally:
        ray.shutdown()
    png = tmp_path / "curves.png"
    env = "sb3_dbc/cartpole-swingup-v0"
    assert main(["plot", "-f", str(output / "base"), "--env", env, "--output", str(png)]) == 0 and png.is_file()
    assert "dbcsac" in capsys.readouterr().out


def sleepy_run(spec: RunSpec) -> dict:
    """Stands in for train_run: a few seconds of 'training', then result.json."""
    time.sleep(4)
    result = {"spec": json.loads(json.dumps(dataclasses.asdict(spec))), "seconds": 4.0, "final_return": 0.0}
    Path(spec.folder, "result.json").write_text(json.dumps(result))
    return result


def test_a_two_node_cluster_runs_on_both_nodes_and_loses_nothing_when_one_is_removed(tmp_path):
    from ray.cluster_utils import Cluster

    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    worker = cluster.add_node(num_cpus=1)
    ray.init(address=cluster.address)
    try:
        cluster.wait_for_nodes()
        assert_loopback_only()
        assert len([node for node in ray.nodes() if node["Alive"]]) == 2
        specs = [RunSpec("sac", "cartpole", "swingup", seed, 10, str(tmp_path / f"run{seed}")) for seed in range(6)]

        def remove_the_worker_node_once_it_runs() -> None:
            wait_for(lambda: any(a["node_id"] == worker.node_id for s in specs for a in read_attempts(s.folder)))
            cluster.remove_node(worker)

        remover = threading.Thread(target=remove_the_worker_node_once_it_runs)
        remover.start()
        results = run_sweep(specs, 1, lambda result: result["spec"]["folder"], run=sleepy_run, ray=RayOptions(cluster.address))
        remover.join()
        assert len(results) == 6 and all(Path(spec.folder, "result.json").is_file() for spec in specs)
        attempts = {spec.folder: read_attempts(spec.folder) for spec in specs}
        # Where the runs went, from each attempt's node id: both nodes took runs; the run on the removed node was
        # retried on the head node.
        assert {runs[0]["node_id"] for runs in attempts.values()} == {cluster.head_node.node_id, worker.node_id}
        retried = [runs for runs in attempts.values() if len(runs) > 1]
        assert retried and all(runs[0]["node_id"] == worker.node_id for runs in retried)
        assert all(runs[-1]["node_id"] == cluster.head_node.node_id for runs in retried)
    finally:
        ray.shutdown()
        cluster.shutdown()


def tiny_sweep(tmp_path: Path) -> Path:
    content = {
        "methods": {
            "dbcsac": {
                "hyperparams": {
                    "buffer_size": 400,
                    "batch_size": 8,
                    "learning_starts": 50,
                    "policy_kwargs": "dict(net_arch=[16, 16], features_extractor_kwargs=dict(features_dim=8))",
                }
            }
        },
        "envs": {"sb3_dbc/cartpole-swingup-v0": {"image_size": 32, "action_repeat": 8, "render_quality": "fast"}},
        "seeds": [3],
        "n_timesteps": 400,
    }
    path = tmp_path / "tiny.yml"
    path.write_text(yaml.safe_dump(content))
    return path


def test_a_worker_killed_mid_run_is_retried_and_resumes_from_its_checkpoint(tmp_path):
    from sb3_dbc.cli.commands import _register

    _register()
    path = tiny_sweep(tmp_path)
    (reference,) = load_sweep(path, tmp_path / "uninterrupted")
    threads = th.get_num_threads()
    try:
        expected = train_zoo_run(reference, checkpoint_freq=100, device="cpu")
    finally:
        th.set_num_threads(threads)
    (spec,) = load_sweep(path, tmp_path / "killed")
    checkpoints = Path(spec.folder) / "checkpoints"

    def kill_the_worker_after_its_first_checkpoint() -> None:
        wait_for(lambda: complete_checkpoints(checkpoints))
        os.kill(read_attempts(spec.folder)[0]["pid"], signal.SIGKILL)

    ray.init(num_cpus=1, include_dashboard=False)
    assert_loopback_only()
    killer = threading.Thread(target=kill_the_worker_after_its_first_checkpoint)
    killer.start()
    try:
        import functools

        run = functools.partial(train_zoo_run, checkpoint_freq=100, device="cpu")
        (result,) = run_sweep([spec], 1, lambda result: "done", run=run, ray=RayOptions())
    finally:
        killer.join()
        ray.shutdown()
    attempts = read_attempts(spec.folder)
    assert len(attempts) == 2 and attempts[0]["pid"] != attempts[1]["pid"]
    assert result["resumed_from"] is not None and result["resumed_from"] % 100 == 0 and 0 < result["resumed_from"] < 400
    assert result["counters"] == expected["counters"]  # num_timesteps, update counter, replay buffer size
    assert expected["counters"]["num_timesteps"] == 400 and expected["counters"]["n_updates"] > 0
