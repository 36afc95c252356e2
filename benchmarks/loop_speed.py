"""The whole training loop's throughput at the PlaNet benchmark's shapes: DBCSAC, EncoderSAC and DrQ against SB3's
SAC ``CnnPolicy`` on the same env, in one run.

Every contender trains on its own copy of the same env (cartpole-swingup from 84x84 pixels, 3 stacked frames, the
benchmark's action repeat 8, the default render quality) with the benchmark's settings of
``benchmarks/planet100k.py`` (batch 128, hidden 1024 x 2, ``precision="bf16"`` for ours where the CPU has native
bfloat16); SB3's SAC runs its ``CnnPolicy`` defaults (NatureCNN, [256, 256], float32) at the same batch size. After
``--warmup`` agent steps of each (random actions until ``learning_starts``, then a few updates), the contenders take
turns: each learns ``--steps`` agent steps per round, ``--rounds`` rounds, so that load changes on a shared machine
hit them alike. The table gives the median milliseconds per agent step (one env step, its action, the replay buffer
and one gradient step), the share of it in the gradient step, the projected minutes per 100k environment steps, and
the ratio to SB3's SAC. A second table times the pieces of the loop on their own: one env step with rendering and
one 10-episode evaluation (the benchmark evaluates 10 times per run).

Run: ``python benchmarks/loop_speed.py`` (``--threads 1`` by default, as each run of a sweep gets; ``--quick`` for a
smoke run; ``--float32`` to time our methods in float32 too; ``--allocator default`` for glibc's malloc defaults, see
:mod:`sb3_dbc.common.allocator`).
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import torch as th
from stable_baselines3 import SAC

from sb3_dbc import DBCSAC, EncoderSAC, make_dmc_env
from sb3_dbc.common.precision import bf16_supported
from sb3_dbc.experiments.benchmark_cli import describe_machine
from sb3_dbc.experiments.curves import LoopProfile
from sb3_dbc.experiments.methods import DRQ_KWARGS, merge_kwargs
from sb3_dbc.experiments.timing import add_allocator_argument, use_allocator

ACTION_REPEAT = 8
#: The benchmark's scale (benchmarks/planet100k.py's PLANET_MODEL_KWARGS, with a replay buffer sized to this run).
OURS = {"batch_size": 128, "policy_kwargs": {"net_arch": [1024, 1024], "features_extractor_kwargs": {"features_dim": 50}}}


def make_contenders(args: argparse.Namespace) -> dict[str, Any]:
    def env() -> Any:
        return make_dmc_env("cartpole", "swingup", image_size=args.image_size, action_repeat=ACTION_REPEAT, seed=0)

    common = {"buffer_size": args.warmup + args.rounds * args.steps + 10, "learning_starts": args.learning_starts}
    precisions = ["bf16"] if bf16_supported("cpu") else []
    if args.float32 or not precisions:
        precisions.append("float32")
    contenders: dict[str, Any] = {
        "SB3 SAC CnnPolicy": SAC("CnnPolicy", env(), batch_size=OURS["batch_size"], seed=0, **common),
    }
    for precision in precisions:
        ours = merge_kwargs(OURS, common, {"precision": precision})
        contenders[f"DBCSAC, {precision}"] = DBCSAC("CnnPolicy", env(), seed=0, **ours)
        contenders[f"EncoderSAC, {precision}"] = EncoderSAC("CnnPolicy", env(), seed=0, **ours)
        contenders[f"DrQ (K = M = 2), {precision}"] = EncoderSAC("CnnPolicy", env(), seed=0, **merge_kwargs(ours, DRQ_KWARGS))
    return contenders


def time_loops(contenders: dict[str, Any], args: argparse.Namespace) -> dict[str, dict[str, list[float]]]:
    """Per contender and round: milliseconds per agent step, and the share of the gradient steps."""
    for model in contenders.values():
        model.learn(args.warmup)
    timings: dict[str, dict[str, list[float]]] = {name: {"ms": [], "update_share": []} for name in contenders}
    for _ in range(args.rounds):
        for name, model in contenders.items():
            profile = LoopProfile()
            start = time.perf_counter()
            model.learn(args.steps, callback=profile.callback(), reset_num_timesteps=False)
            seconds = time.perf_counter() - start
            timings[name]["ms"].append(seconds / args.steps * 1000)
            timings[name]["update_share"].append(profile.seconds["updates_and_checkpoints"] / seconds)
    return timings


def time_pieces(args: argparse.Namespace, model: Any) -> dict[str, float]:
    """One env step with rendering (ms) and one evaluation of ``--eval-episodes`` episodes (s), deterministic."""
    from stable_baselines3.common.evaluation import evaluate_policy

    env = make_dmc_env("cartpole", "swingup", image_size=args.image_size, action_repeat=ACTION_REPEAT, seed=1)
    env.reset(seed=1)
    start = time.perf_counter()
    for _ in range(args.env_steps):
        env.step(env.action_space.sample())
    env_ms = (time.perf_counter() - start) / args.env_steps * 1000
    start = time.perf_counter()
    evaluate_policy(model, env, n_eval_episodes=args.eval_episodes, deterministic=True)
    return {"env_ms": env_ms, "evaluation_s": time.perf_counter() - start}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1: one run of a sweep)")
    parser.add_argument("--warmup", type=int, default=140, help="agent steps of each contender before timing")
    parser.add_argument("--learning-starts", type=int, default=130)
    parser.add_argument("--steps", type=int, default=10, help="agent steps per contender and round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--env-steps", type=int, default=50, help="env steps timed on their own")
    parser.add_argument("--eval-episodes", type=int, default=10, help="episodes of the timed evaluation")
    parser.add_argument("--float32", action="store_true", help="also time our methods in float32")
    parser.add_argument("--quick", action="store_true", help="smoke run: 48 px, tiny warm-up, one round")
    add_allocator_argument(parser)
    args = parser.parse_args()
    use_allocator(args.allocator)
    if args.quick:
        args.image_size, args.warmup, args.learning_starts, args.steps, args.rounds = 48, 40, 30, 3, 1
        args.env_steps, args.eval_episodes = 5, 1
    th.set_num_threads(args.threads)
    start = time.perf_counter()
    contenders = make_contenders(args)
    timings = time_loops(contenders, args)
    pieces = time_pieces(args, contenders["SB3 SAC CnnPolicy"])
    baseline = statistics.median(timings["SB3 SAC CnnPolicy"]["ms"])
    agent_steps = 100_000 // ACTION_REPEAT
    print(
        f"torch {th.__version__}, {args.threads} thread(s), {args.allocator} malloc, {describe_machine()}; "
        f"cartpole-swingup {args.image_size}x"
        f"{args.image_size}, 3 frames, action repeat {ACTION_REPEAT}; batch 128; {args.rounds} rounds x {args.steps} "
        f"agent steps after {args.warmup} warm-up steps"
    )
    columns = f"{'ms/agent step':>14s} {'in updates':>11s} {'min/100k env steps':>19s} {'ratio to SB3 SAC':>17s}"
    print(f"{'contender':34s} {columns}")
    for name, timing in timings.items():
        ms = statistics.median(timing["ms"])
        share = statistics.median(timing["update_share"])
        minutes = ms * agent_steps / 60_000
        print(f"{name:34s} {ms:14.1f} {share:10.0%} {minutes:19.1f} {ms / baseline:17.2f}")
    evaluations = 100_000 // 10_000
    print(
        f"pieces: one env step with rendering {pieces['env_ms']:.1f} ms ({pieces['env_ms'] * agent_steps / 60_000:.1f} "
        f"min per run); one {args.eval_episodes}-episode evaluation {pieces['evaluation_s']:.1f} s "
        f"({pieces['evaluation_s'] * evaluations / 60:.1f} min for the {evaluations} evaluations of a run)"
    )
    print(f"wall time {time.perf_counter() - start:.0f} s")


if __name__ == "__main__":
    main()
