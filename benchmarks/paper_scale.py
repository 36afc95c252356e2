"""The paper's natural-video experiments at the paper's scale (GPU): one command for every run and the plot.

Trains each method of the DBC paper's natural-video figure that this package implements (DBCSAC and the SAC,
reconstruction, contrastive and DeepMDP baselines; SLAC is not implemented) on cheetah-run, walker-walk and
finger-spin with natural-video backgrounds, 84x84 pixels, 3 frames, action repeat 2, for 500k agent steps (1M
environment steps), with the hyperparameters of ``zoo_configs/<algo>.yml`` (the authors' run-script values),
through ``sb3-dbc train`` (rl_zoo3's layout under ``--log-folder``), then draws the learning curves and the
final-return table with ``sb3-dbc plot``.

For the paper's backgrounds pass Kinetics-400 "driving_car" videos with ``--video-dir``; without it the offline
default (pans over photographs) is used, which is not the paper's setting.

Runs that finished before (a final model in their run folder) are skipped, so the command resumes. ``--jobs``
trains several runs at once (one process each; rendering is on the CPU, so a 16-core GPU machine runs 3-4 at a
time well). ``--dry-run`` only prints the commands.

Cost: one DBCSAC gradient step at batch 128 takes about 0.37 s on our 2-core CPU machines (benchmarks/update_speed.py),
so 500k steps are about 2 days per run there: this is meant for a GPU machine.

Examples::

    python benchmarks/paper_scale.py --video-dir /data/kinetics400/train/driving_car --jobs 3
    python benchmarks/paper_scale.py --dry-run
    python benchmarks/paper_scale.py --algos dbcsac --tasks cartpole-swingup --seeds 0 -n 300 --eval-freq 150 \
        --eval-episodes 1 --device cpu -f /tmp/paper_scale_smoke        # a CPU smoke run of the machinery
"""

from __future__ import annotations

import argparse
import shlex
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from sb3_dbc.zoo_logs import env_folder_name, find_runs

PAPER_ALGOS = ("dbcsac", "encodersac", "reconstructionsac", "contrastivesac", "deepmdpsac")
PAPER_TASKS = ("cheetah-run", "walker-walk", "finger-spin")
#: The repository: configs and the default log folder are found from this file, whatever the working directory.
REPOSITORY = Path(__file__).resolve().parent.parent
CONFIG_FOLDER = REPOSITORY / "zoo_configs"
LOG_FOLDER = REPOSITORY / "logs" / "paper_scale"


def env_id(task: str) -> str:
    return f"sb3_dbc/{task}-video-v0"


def finished(log_folder: Path, algo: str, task: str, seed: int) -> bool:
    """Whether a run of ``algo`` on ``task`` with ``seed`` saved its final model (rl_zoo3 saves it last)."""
    try:
        runs = find_runs(log_folder, algo, env_id(task))
    except (FileNotFoundError, ValueError):
        return False
    name = env_folder_name(env_id(task))
    return any(run.seed == seed and (run.path / f"{name}.zip").is_file() for run in runs)


def train_command(args: argparse.Namespace, algo: str, task: str, seed: int) -> list[str]:
    command = [sys.executable, "-m", "sb3_dbc", "train", "--algo", algo, "--env", env_id(task)]
    command += ["-conf", str(CONFIG_FOLDER / f"{algo}.yml"), "--seed", str(seed), "-f", str(args.log_folder)]
    command += ["-n", str(args.n_timesteps), "--eval-freq", str(args.eval_freq), "--eval-episodes", str(args.eval_episodes)]
    command += ["--device", args.device]
    if args.video_dir is not None:
        command += ["--env-kwargs", f"video_dir:{args.video_dir!r}"]
    return command + list(args.extra)


def run(command: list[str], log_path: Path) -> int:
    log_path.parent.mkdir(parents=True, exist_ok=True)
    with open(log_path, "w") as log:
        return subprocess.call(command, stdout=log, stderr=subprocess.STDOUT)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=list(PAPER_ALGOS))
    parser.add_argument("--tasks", nargs="+", default=list(PAPER_TASKS), help="<domain>-<task> with a -video-v0 id")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("-n", "--n-timesteps", type=int, default=500_000, help="agent steps per run (default 500k)")
    parser.add_argument("--eval-freq", type=int, default=5000, help="agent steps between evaluations (the authors': 5000)")
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--video-dir", default=None, help="folder of background videos (Kinetics-400 driving_car)")
    parser.add_argument("--device", default="cuda")
    parser.add_argument(
        "-f", "--log-folder", type=Path, default=LOG_FOLDER, help="rl_zoo3 log folder (default: <repository>/logs/paper_scale)"
    )
    parser.add_argument("--jobs", type=int, default=1, help="runs trained at once")
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    parser.add_argument("extra", nargs="*", help="after --: more `sb3-dbc train` arguments, e.g. -- -params batch_size:512")
    args = parser.parse_args()
    for algo in args.algos:
        config = CONFIG_FOLDER / f"{algo}.yml"
        if not config.is_file():
            accepted = sorted(path.stem for path in CONFIG_FOLDER.glob("*.yml"))
            parser.error(f"no config {config} for algo {algo!r}; configs: {', '.join(accepted)}")
    if args.jobs < 1:
        parser.error(f"--jobs must be >= 1, got {args.jobs}")

    todo = [
        (algo, task, seed)
        for task in args.tasks
        for algo in args.algos
        for seed in args.seeds
        if not finished(args.log_folder, algo, task, seed)
    ]
    total = len(args.tasks) * len(args.algos) * len(args.seeds)
    print(f"{len(todo)} of {total} runs to train; logs under {args.log_folder}", flush=True)
    commands = {job: train_command(args, *job) for job in todo}
    if args.dry_run:
        for command in commands.values():
            print(shlex.join(command))
        return

    start = time.perf_counter()

    def train(job: tuple[str, str, int]) -> tuple[tuple[str, str, int], int]:
        algo, task, seed = job
        code = run(commands[job], args.log_folder / "console" / f"{algo}_{task}_seed{seed}.log")
        print(f"[{(time.perf_counter() - start) / 3600:.2f} h] {algo} {task} seed {seed}: exit code {code}", flush=True)
        return job, code

    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        failed = [job for job, code in pool.map(train, todo) if code != 0]
    for algo, task, seed in failed:
        print(f"FAILED: {algo} {task} seed {seed}; see {args.log_folder / 'console' / f'{algo}_{task}_seed{seed}.log'}")

    plot = [sys.executable, "-m", "sb3_dbc", "plot", "-f", str(args.log_folder), "--algos", *args.algos, "--env"]
    plot += [env_id(task) for task in args.tasks]
    plot += ["-o", str(args.log_folder / "natural_video.png"), "--title", "natural video, 84x84, action repeat 2"]
    print(shlex.join(plot), flush=True)
    code = subprocess.call(plot)
    sys.exit(1 if failed or code else 0)


if __name__ == "__main__":
    main()
