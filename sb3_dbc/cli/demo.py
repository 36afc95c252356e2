"""``sb3-dbc demo``: a short CPU-sized DBCSAC run through the same ``train`` and ``plot`` machinery as full runs.

It trains with :func:`sb3_dbc.cli.commands.train_command` on ``zoo_configs/demo.yml`` (or another one-entry config), then
writes into the output folder: rl_zoo3's logs and model, a learning-curve PNG and final-return CSV
(:func:`sb3_dbc.plotting.summarize_runs`), a PNG strip of observation frames played by the best evaluated policy,
and ``summary.txt``. ``make demo`` runs ``python -m sb3_dbc demo --output demo_output``.
"""

from __future__ import annotations

import argparse
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sb3_dbc.cli.commands import CONFIG_DIR, PROG, CLIError, load_yaml, train_command


def _demo_frames(model: Any, env_id: str, env_kwargs: dict[str, Any], n_frames: int, seed: int) -> tuple[list, list]:
    """Roll the trained policy out for one episode and keep ``n_frames`` evenly spaced observations."""
    import gymnasium as gym
    import numpy as np

    env = gym.make(env_id, **env_kwargs)
    observations, steps = [], []
    obs, _ = env.reset(seed=seed)
    done, step = False, 0
    while not done:
        observations.append(obs)
        steps.append(step)
        action, _ = model.predict(obs, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action)
        done = terminated or truncated
        step += 1
    env.close()
    keep = np.unique(np.linspace(0, len(observations) - 1, n_frames).round().astype(int))
    return [observations[i] for i in keep], [steps[i] for i in keep]


#: Channels per frame of make_dmc_env's pixel observations.
RGB = 3
#: File that marks a demo's log folder, so a rerun may delete it (and nothing else).
DEMO_MARKER = ".sb3_dbc_demo"


def demo_command(argv: Sequence[str]) -> int:
    """``sb3-dbc demo``: train DBCSAC briefly on CPU through ``train``, then plot and draw observation frames."""
    parser = argparse.ArgumentParser(
        prog=f"{PROG} demo",
        description="A short CPU-sized DBCSAC run on a dm-control task with a distractor background, through the same "
        "`train` and `plot` commands as full runs: writes the model, a learning-curve PNG, a final-return CSV and a PNG "
        "strip of observation frames.",
    )
    parser.add_argument("-o", "--output", default="demo_output", help="output folder (default: demo_output)")
    parser.add_argument(
        "-conf", "--conf-file", default=str(CONFIG_DIR / "demo.yml"), help="YAML config (default: zoo_configs/demo.yml)"
    )
    parser.add_argument("--env", default=None, help="env id with an entry in the config (default: the config's only entry)")
    parser.add_argument("-n", "--n-timesteps", type=int, default=None, help="agent steps (default: the config's n_timesteps)")
    parser.add_argument("--eval-freq", type=int, default=500, help="evaluate every n agent steps (default: 500)")
    parser.add_argument("--eval-episodes", type=int, default=2, help="episodes per evaluation (default: 2)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default: 0)")
    parser.add_argument("--n-frames", type=int, default=8, help="frames in the observation strip (default: 8)")
    parser.add_argument(
        "--num-threads",
        type=int,
        default=1,
        help="PyTorch threads (default: 1; on a small or shared CPU more threads contend with the renderer and slow down)",
    )
    args = parser.parse_args(list(argv))

    output = Path(args.output)
    if not Path(args.conf_file).is_file():
        raise CLIError(f"config file {args.conf_file} does not exist")
    if args.n_timesteps is not None and args.n_timesteps < 1:
        raise CLIError(
            f"-n / --n-timesteps must be an integer >= 1 (agent steps; leave it out for the config's n_timesteps), "
            f"got {args.n_timesteps}"
        )
    if args.n_frames < 1:
        raise CLIError(f"--n-frames must be >= 1, got {args.n_frames}")
    if args.eval_freq < 1 or args.eval_episodes < 1:
        raise CLIError(
            "--eval-freq and --eval-episodes must be >= 1 (the learning curve is made of evaluations), "
            f"got {args.eval_freq} and {args.eval_episodes}"
        )
    if args.env is None:
        entries = load_yaml(Path(args.conf_file))
        if not isinstance(entries, dict) or len(entries) != 1:
            raise CLIError(f"config file {args.conf_file} has several entries: choose one with --env")
        args.env = next(iter(entries))
    logs = output / "logs"
    marker = logs / DEMO_MARKER
    if logs.exists():
        # A fresh run each time: rl_zoo3 would otherwise add run _2, _3, ... and the plot would average them.
        # Only a folder an earlier demo made is removed.
        if not marker.is_file():
            raise CLIError(f"{logs} exists and was not made by `{PROG} demo`: choose another --output")
        shutil.rmtree(logs)
    logs.mkdir(parents=True)
    marker.write_text("made by sb3-dbc demo; removed and rebuilt by the next demo run\n")
    import torch

    saved_threads = torch.get_num_threads()
    torch.set_num_threads(args.num_threads)
    try:
        return _run_demo(args, output, logs)
    finally:
        torch.set_num_threads(saved_threads)


def _run_demo(args: argparse.Namespace, output: Path, logs: Path) -> int:
    """Train through ``train_command``, then write the curve, the CSV, the frame strip and ``summary.txt``."""
    import gymnasium as gym
    import numpy as np

    from sb3_dbc import plotting, zoo_logs

    start = time.time()
    train_argv = [
        "--algo", "dbcsac", "--env", args.env, "-conf", args.conf_file, "-f", str(logs),
        "--eval-freq", str(args.eval_freq), "--eval-episodes", str(args.eval_episodes), "--seed", str(args.seed),
        "--log-interval", "4", "--num-threads", str(args.num_threads),
        "--device", "cpu",  # a CPU-sized run, and the summary says so (rl_zoo3's default would pick a GPU)
    ]  # fmt: skip
    if args.n_timesteps is not None:  # left out, `train` runs the config's n_timesteps
        train_argv += ["-n", str(args.n_timesteps)]
    print(f"[demo] {PROG} train {' '.join(train_argv)}", flush=True)
    train_command(train_argv)
    train_seconds = time.time() - start

    runs = zoo_logs.find_runs(logs, "dbcsac", args.env)
    if len(runs) != 1:
        raise RuntimeError(f"expected one demo run under {logs}, found {len(runs)}")
    run = runs[0]
    name = zoo_logs.env_folder_name(args.env)
    config = zoo_logs.read_run_file(run.path / name / "config.yml")
    env_kwargs = dict(config.get("env_kwargs") or {})
    eval_env_kwargs = dict(config.get("eval_env_kwargs") or env_kwargs)
    model_path = run.path / f"{name}.zip"
    from sb3_dbc import DBCSAC

    agent_steps = DBCSAC.load(model_path, buffer_size=1, device="cpu").num_timesteps
    # The strip shows the best evaluated policy (rl_zoo3's best_model.zip, what `enjoy --load-best` plays): this
    # early in training the last policy is often a worse one. Its step: the first evaluation with the top mean.
    best_path = run.path / "best_model.zip"
    curve = zoo_logs.load_eval_curve(run.path)
    best_step = int(curve.agent_steps[int(np.argmax(curve.returns))])
    model = DBCSAC.load(best_path, buffer_size=1, device="cpu")

    png, csv_path, rows = plotting.summarize_runs(
        logs,
        ["dbcsac"],
        [args.env],
        output / "learning_curve.png",
        output / "final_returns.csv",
        title=f"sb3-dbc demo: DBCSAC, {agent_steps * run.action_repeat} environment steps on CPU",
    )
    frame_rows = []
    labels: list[str] = []
    settings = [("training env", env_kwargs)]
    if eval_env_kwargs != env_kwargs:
        settings.append(("evaluation env", eval_env_kwargs))
    for label, kwargs in settings:
        frames, steps = _demo_frames(model, args.env, kwargs, args.n_frames, args.seed)
        distractor = {**gym.spec(args.env).kwargs, **kwargs}.get("distractor", "none")
        frame_rows.append((f"{label}\ndistractor: {distractor}", frames))
        labels = [f"agent step {step}" for step in steps]
    strip = plotting.save_observation_rows(
        frame_rows,
        output / "observation_frames.png",
        frame_labels=labels,
        title=f"{args.env}: newest frame of each {frame_rows[0][1][0].shape[0] // RGB}-frame observation; policy: best "
        f"evaluation ({best_step * run.action_repeat} environment steps)",
    )
    final = next(row for row in rows if row["row"] == "mean")
    summary = [
        f"sb3-dbc demo ({time.time() - start:.0f} s; training {train_seconds:.0f} s, CPU, torch threads: {_torch_threads()})",
        f"algorithm: DBCSAC, config {args.conf_file} entry {args.env}",
        f"env kwargs (training): {env_kwargs}",
        f"env kwargs (evaluation): {eval_env_kwargs}",
        f"budget: {agent_steps} agent steps = {agent_steps * run.action_repeat} environment steps "
        f"(action repeat {run.action_repeat}); evaluation every {args.eval_freq} agent steps, {args.eval_episodes} episodes",
        f"final evaluation return: {final['final_return']:.1f} (a CPU-sized run; full runs: zoo_configs/dbcsac.yml, "
        "1M environment steps per task and distractor setting)",
        f"model: {model_path} (best evaluation: {best_path}, at {best_step} agent steps)",
        f"learning curve: {png}",
        f"final returns: {csv_path}",
        f"observation frames: {strip}",
    ]
    text = "\n".join(summary)
    (output / "summary.txt").write_text(text + "\n")
    print("\n[demo] " + text.replace("\n", "\n[demo] "))
    return 0


def _torch_threads() -> int:
    import torch

    return torch.get_num_threads()
