"""Driving with visual redundancy: DBCSAC vs SAC (same encoder) on the highway stand-in for the paper's CARLA task.

Environment: :func:`sb3_dbc.make_highway_env` (top-down 64x128 view, 3 frames, 0.2 s agent steps, 30 s episodes of
150 steps, 20 other vehicles in random colours, the off-road background replaced by a distractor: "video" by
default, i.e. the offline photo pans, or your Kinetics files with ``--video-dir``). The reward is the paper's:
progress along the road (m) - 1e-4 x collision impulse (proxy, N s) - |steer| per simulator tick.

Agents, same agent-step budget and seeds:

* ``dbc``: :class:`sb3_dbc.DBCSAC` ``CnnPolicy`` with its defaults (the authors' run-script values);
* ``sac``: SB3 ``SAC("CnnPolicy")`` with the same encoder (:class:`sb3_dbc.DBCEncoder`, 50-d latent), the same
  ``net_arch`` ([1024, 1024]) and the same SAC settings as DBCSAC (learning rate 1e-3, batch 128, tau 0.01,
  gamma 0.99, initial temperature 0.1, 1000 random steps); SB3 gives the actor its own encoder copy;
* ``zero`` (reference, no training): always ``[throttle, steer] = [0, 0]``, i.e. keep the lane at the start speed;
* ``random`` (reference, no training): uniform random actions.

Both learners store one frame per transition (:class:`sb3_dbc.FrameStackReplayBuffer`, capacity = the budget).
After training, each agent drives ``--eval-episodes`` episodes (deterministic policy; episode k starts from
``reset(seed=seed + 1000 + k)``, ``--eval-envs`` envs side by side for batched policy calls) and the paper's
metrics are computed per seed, then shown as mean +- standard error over the seeds:

* success (100 m): % of episodes that covered at least 100 m along the road;
* distance (m): distance along the road per episode;
* crashes: % of episodes ended by a crash (another vehicle or leaving the road, which counts as a barrier);
* crash intensity: summed impulse proxy per episode (N s; 0 for episodes without a crash);
* average steer / average brake: mean over all steps of ``|steer|`` and ``max(0, -throttle)``, in %.

This is a CPU-sized budget (default 5000 agent steps per run, the paper trained for 100k); the table is not
comparable to the paper's CARLA numbers, only DBCSAC vs SAC vs the references in the same run.

Usage::

    python benchmarks/driving.py                      # 3 seeds x 5000 steps, 100 evaluation episodes
    python benchmarks/driving.py --quick              # smoke run: 2 seeds x 300 steps, 4 episodes (~10 min)
    python benchmarks/driving.py --distractor ideal_gas --steps 10000 --json driving.json
    python benchmarks/driving.py --env-speed          # ms per step of the env vs a plain highway-env loop
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import SAC

from sb3_dbc import DBCSAC, DBCEncoder, FrameStackReplayBuffer, make_highway_env
from sb3_dbc.common.stats import format_mean_sem, mean_and_sem

ALGOS = ("dbc", "sac", "zero", "random")
NAMES = {"dbc": "DBCSAC", "sac": "SAC (DBC encoder)", "zero": "zero action", "random": "random"}
#: (key, column title, format) of the printed table; keys of :func:`evaluate`'s result.
COLUMNS = (
    ("success", "success 100m %", ".0f"),
    ("distance", "distance m", ".1f"),
    ("crashes", "crashes %", ".0f"),
    ("crash_intensity", "crash intensity", ".0f"),
    ("steer", "avg steer %", ".1f"),
    ("brake", "avg brake %", ".1f"),
)
SUCCESS_DISTANCE = 100.0  # metres, as the paper


def make_env(args: argparse.Namespace, seed: int):
    return make_highway_env(
        image_size=tuple(args.image_size),
        seed=seed,
        distractor=args.distractor,
        video_dir=args.video_dir,
    )


def train(algo: str, args: argparse.Namespace, seed: int) -> tuple[Any, float]:
    """Train one learner; return the model and the training wall time in seconds."""
    env = make_env(args, seed)
    common: dict[str, Any] = {
        "buffer_size": args.steps,
        "learning_starts": args.learning_starts,
        "batch_size": args.batch_size,
        "replay_buffer_class": FrameStackReplayBuffer,
        "seed": seed,
        "verbose": 0,
    }
    if algo == "dbc":
        model = DBCSAC("CnnPolicy", env, **common)
    else:
        model = SAC(
            "CnnPolicy",
            env,
            learning_rate=1e-3,
            tau=0.01,
            gamma=0.99,
            ent_coef="auto_0.1",
            policy_kwargs={
                "features_extractor_class": DBCEncoder,
                "features_extractor_kwargs": {"features_dim": 50},
                "net_arch": [1024, 1024],
            },
            **common,
        )
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    seconds = time.perf_counter() - start
    env.close()
    return model, seconds


def evaluate(policy: Any, args: argparse.Namespace, seed: int) -> dict[str, float]:
    """Drive ``args.eval_episodes`` episodes; return the paper's metrics for this seed and the ms per step.

    ``args.eval_envs`` envs run side by side so that the policy acts on a batch of observations (one forward
    pass for all of them); episode ``k`` always starts from ``reset(seed=seed + 1000 + k)``, whichever env runs it.
    """
    base = seed + 1000
    envs = [make_env(args, base) for _ in range(min(args.eval_envs, args.eval_episodes))]
    rng = np.random.default_rng(seed)
    distances, intensities, crashes, steers, brakes = [], [], [], [], []
    pending = list(range(args.eval_episodes))[::-1]  # pop() hands out episodes 0, 1, 2, ...
    observations = {i: env.reset(seed=base + pending.pop())[0] for i, env in enumerate(envs)}
    steps, start = 0, time.perf_counter()
    while observations:
        ids = list(observations)
        if policy == "zero":
            actions = np.zeros((len(ids), 2), dtype=np.float32)
        elif policy == "random":
            actions = rng.uniform(-1.0, 1.0, size=(len(ids), 2)).astype(np.float32)
        else:
            actions, _ = policy.predict(np.stack([observations[i] for i in ids]), deterministic=True)
        for i, action in zip(ids, actions, strict=True):
            obs, _, terminated, truncated, info = envs[i].step(action)
            steers.append(info["steer"])
            brakes.append(info["brake"])
            steps += 1
            observations[i] = obs
            if terminated or truncated:
                distances.append(info["distance"])
                intensities.append(info["crash_intensity"])
                crashes.append(float(info["crashed"]))
                if pending:
                    observations[i] = envs[i].reset(seed=base + pending.pop())[0]
                else:
                    del observations[i]
    for env in envs:
        env.close()
    return {
        "success": 100.0 * float(np.mean(np.asarray(distances) >= SUCCESS_DISTANCE)),
        "distance": float(np.mean(distances)),
        "crashes": 100.0 * float(np.mean(crashes)),
        "crash_intensity": float(np.mean(intensities)),
        "steer": 100.0 * float(np.mean(steers)),
        "brake": 100.0 * float(np.mean(brakes)),
        "eval_ms_per_step": 1e3 * (time.perf_counter() - start) / max(steps, 1),
    }


def print_table(results: list[dict[str, Any]], algos: list[str]) -> None:
    name_width = max(len(NAMES[a]) for a in algos)
    cells = {}
    for algo in algos:
        rows = [r for r in results if r["algo"] == algo]
        if not rows:
            continue
        cells[algo] = []
        for key, _, spec in COLUMNS:
            mean, sem = mean_and_sem([r[key] for r in rows])
            cells[algo].append(format_mean_sem(mean, sem, spec, separator=" +- "))
    widths = [max(len(title), *(len(c[i]) for c in cells.values())) for i, (_, title, _) in enumerate(COLUMNS)]
    print("  ".join([" " * name_width] + [title.rjust(w) for (_, title, _), w in zip(COLUMNS, widths, strict=True)]))
    for algo, row in cells.items():
        print("  ".join([NAMES[algo].ljust(name_width)] + [c.rjust(w) for c, w in zip(row, widths, strict=True)]))


def env_speed(args: argparse.Namespace, rounds: int = 8, steps: int = 50) -> None:
    """Print ms per agent step of our env for each distractor against a hand-written highway-env loop.

    The peer ("highway-env EnvViewer") is what one would write with highway-env alone: ``HighwayEnvFast`` with
    ``ContinuousAction``, the same 0.2 s agent step (policy 5 Hz, simulator 10 Hz), its default Kinematics
    observation, and ``env.render()`` through its own viewer at the same image size, once per step. Blocks of
    ``steps`` random steps run in a new random order every round; medians over rounds are printed, with the
    median ratio to the peer's block of the same round.
    """
    from highway_env.envs.highway_env import HighwayEnvFast

    height, width = args.image_size
    peer = HighwayEnvFast(
        config={
            "action": {"type": "ContinuousAction"},
            "policy_frequency": 5,
            "simulation_frequency": 10,
            "screen_width": width,
            "screen_height": height,
            "scaling": width / 60.0,
        },
        render_mode="rgb_array",
    )
    peer.reset(seed=0)
    envs: dict[str, Any] = {"highway-env EnvViewer": peer}
    for distractor in ("none", "ideal_gas", "video"):
        envs[f"sb3_dbc {distractor}"] = make_highway_env(image_size=(height, width), seed=0, distractor=distractor)
        envs[f"sb3_dbc {distractor}"].reset()
    rng = np.random.default_rng(0)
    times: dict[str, list[float]] = {name: [] for name in envs}
    for _ in range(rounds):
        for name in rng.permutation(list(envs)):
            env = envs[name]
            start = time.perf_counter()
            for _ in range(steps):
                _, _, terminated, truncated, _ = env.step(rng.uniform(-0.2, 0.2, size=2).astype(np.float32))
                if env is peer:
                    env.render()
                if terminated or truncated:
                    env.reset()
            times[name].append((time.perf_counter() - start) / steps)
    peer_times = times["highway-env EnvViewer"]
    print(f"ms per agent step (0.2 s of traffic), {height}x{width}, median of {rounds} rounds of {steps} steps:")
    for name, values in times.items():
        ratio = statistics.median(v / p for v, p in zip(values, peer_times, strict=True))
        print(f"  {name:>22}: {1e3 * statistics.median(values):6.2f} ms  (x{ratio:.2f} the peer)")
    for env in envs.values():
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=5000, help="agent steps per training run")
    parser.add_argument("--learning-starts", type=int, default=1000, help="random steps before the first update")
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--eval-episodes", type=int, default=100)
    parser.add_argument("--eval-envs", type=int, default=10, help="envs driven side by side (batched policy calls)")
    parser.add_argument("--algos", nargs="+", default=["dbc", "sac", "zero"], choices=ALGOS)
    parser.add_argument("--distractor", default="video", choices=["none", "ideal_gas", "video"])
    parser.add_argument("--video-dir", default=None, help='with --distractor video: your videos (e.g. Kinetics "driving_car")')
    parser.add_argument("--image-size", type=int, nargs=2, default=[64, 128], metavar=("H", "W"))
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)")
    parser.add_argument("--json", default=None, help="also write the results to this file")
    parser.add_argument("--env-speed", action="store_true", help="only time the env against plain highway-env, then exit")
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: 2 seeds, 300 steps (200 random), batch 32, 4 episodes"
    )
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps, args.learning_starts, args.batch_size, args.eval_episodes = args.seeds[:2], 300, 200, 32, 4
    if not 0 < args.learning_starts < args.steps:
        parser.error(f"--learning-starts must be in (0, --steps={args.steps}), got {args.learning_starts}.")
    if args.threads is not None:
        th.set_num_threads(args.threads)
    if args.env_speed:
        env_speed(args)
        return

    start = time.perf_counter()
    results = []
    for seed in args.seeds:
        for algo in args.algos:
            if algo in ("dbc", "sac"):
                policy, seconds = train(algo, args, seed)
            else:
                policy, seconds = algo, 0.0
            result = {"algo": algo, "seed": seed, "train_seconds": seconds, **evaluate(policy, args, seed)}
            results.append(result)
            print(
                f"{NAMES[algo]:>18} seed {seed}: distance {result['distance']:6.1f} m, success {result['success']:3.0f}%, "
                f"crashes {result['crashes']:3.0f}%; train {seconds / 60:.1f} min "
                f"({1e3 * seconds / args.steps:.0f} ms/step), eval {result['eval_ms_per_step']:.1f} ms/step",
                flush=True,
            )
    print(
        f"\nhighway ({args.distractor} background, {args.image_size[0]}x{args.image_size[1]}), {args.steps} agent steps, "
        f"seeds {args.seeds}, {args.eval_episodes} evaluation episodes per seed; mean +- s.e. over seeds"
    )
    print_table(results, args.algos)
    print(f"total wall time {(time.perf_counter() - start) / 60:.1f} min")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "results": results}, f, indent=2)


if __name__ == "__main__":
    main()
