"""Does DBCSAC learn? DBCSAC ``MlpPolicy`` vs SB3 SAC ``MlpPolicy`` on dm-control cartpole-swingup from states.

Same environment (``make_dmc_env("cartpole", "swingup", from_pixels=False, action_repeat=4)``: 250 agent steps per
episode), same agent-step budget, same seeds. DBCSAC runs its defaults (the authors' run-script values: batch 128,
1000 random steps, learning rates 1e-3, ...; the state encoder's defaults: the state vector fed straight to the
Linear + LayerNorm + tanh latent head) except for the MLP widths, which default here to SB3 SAC's [256, 256];
``--dbc-kwargs '{}'`` runs DBCSAC's own [1024, 1024], which costs about 4x more per update on a CPU. SB3 SAC runs
SB3's defaults. After training, each model is evaluated with the deterministic policy on a fresh environment. The
target: DBCSAC's mean return over the seeds within 15% of SAC's (or better).

``--algos dbc dbc_bf16`` compares DBCSAC in float32 with DBCSAC under ``precision="bf16"`` (needs a CPU with AMX
or AVX512-BF16): the summary then says whether their mean returns are within one standard error of each other (the
difference against ``sqrt(se_a^2 + se_b^2)``). ``"bf16"`` only changes the convolutions, which a state encoder has
none of, so from states the two train identically (``tests/test_precision.py``).

Run: ``python benchmarks/learn_state.py`` (3 seeds x 20k steps each, about 6 minutes per DBCSAC run and 5 per SAC
run on an idle 2-core machine; ``--seeds 0`` for one seed, ``--quick`` for a smoke run). Prints one line per run and
a summary.
"""

import argparse
import copy
import json
import math
import time

import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.evaluation import evaluate_policy

from sb3_dbc import DBCSAC, make_dmc_env
from sb3_dbc.common.stats import format_mean_sem, mean_and_sem

LABELS = {"dbc": "DBCSAC", "dbc_bf16": "DBCSAC bf16", "sac": "SB3 SAC"}


def make_env(seed: int, action_repeat: int):
    return make_dmc_env("cartpole", "swingup", from_pixels=False, action_repeat=action_repeat, seed=seed)


def run(algo: str, seed: int, steps: int, eval_episodes: int, action_repeat: int, dbc_kwargs: dict, verbose: int) -> dict:
    env = make_env(seed, action_repeat)
    if algo in ("dbc", "dbc_bf16"):
        precision = "bf16" if algo == "dbc_bf16" else "float32"
        kwargs = {**copy.deepcopy(dbc_kwargs), "precision": precision}  # a copy: SB3 edits policy_kwargs
        model = DBCSAC("MlpPolicy", env, seed=seed, verbose=verbose, **kwargs)
    else:
        model = SAC("MlpPolicy", env, seed=seed, verbose=verbose)
    start = time.perf_counter()
    model.learn(total_timesteps=steps, log_interval=8)
    train_seconds = time.perf_counter() - start
    mean, std = evaluate_policy(model, make_env(seed + 1000, action_repeat), n_eval_episodes=eval_episodes, deterministic=True)
    return {
        "algo": algo,
        "seed": seed,
        "steps": steps,
        "return": float(mean),
        "return_std": float(std),
        "seconds": train_seconds,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=20_000, help="agent steps (each = action_repeat env steps)")
    parser.add_argument("--action-repeat", type=int, default=4)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--algos", nargs="+", default=["dbc", "sac"], choices=list(LABELS))
    parser.add_argument(
        "--dbc-kwargs",
        type=json.loads,
        default={"policy_kwargs": {"net_arch": [256, 256]}},
        help='DBCSAC arguments as JSON, e.g. \'{"bisim_distance": "l1", "policy_kwargs": {"net_arch": [256, 256]}}\'',
    )
    parser.add_argument("--verbose", type=int, default=0, help="1: print SB3's training logs every 8 episodes")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)")
    parser.add_argument("--json", default=None, help="also write the results to this file")
    parser.add_argument("--quick", action="store_true", help="smoke run: one seed, 3000 steps, 2 eval episodes")
    args = parser.parse_args()
    if args.quick:
        args.seeds, args.steps, args.eval_episodes = args.seeds[:1], 3000, 2
    if args.threads is not None:
        th.set_num_threads(args.threads)

    results = []
    for seed in args.seeds:
        for algo in args.algos:
            result = run(algo, seed, args.steps, args.eval_episodes, args.action_repeat, args.dbc_kwargs, args.verbose)
            results.append(result)
            print(
                f"{algo:>4} seed {seed}: return {result['return']:7.1f} +- {result['return_std']:5.1f} "
                f"after {args.steps} steps ({result['seconds'] / 60:.1f} min)",
                flush=True,
            )

    stats = {
        algo: mean_and_sem([r["return"] for r in results if r["algo"] == algo])
        for algo in args.algos
        if any(r["algo"] == algo for r in results)
    }
    print(f"cartpole-swingup from states, action repeat {args.action_repeat}, {args.steps} agent steps, seeds {args.seeds}")
    print(f"  DBCSAC arguments (beyond its defaults): {args.dbc_kwargs}")
    for algo, (mean, sem) in stats.items():
        minutes = sum(r["seconds"] for r in results if r["algo"] == algo) / 60 / len(args.seeds)
        print(f"  {LABELS[algo]} mean return: {format_mean_sem(mean, sem)} (standard error), {minutes:.1f} min per run")
    if "dbc" in stats and "sac" in stats and stats["sac"][0] > 0:
        ratio = stats["dbc"][0] / stats["sac"][0]
        verdict = "within 15% of SAC or better" if ratio >= 0.85 else "more than 15% below SAC"
        print(f"  DBCSAC / SAC: {ratio:.3f} ({verdict})")
    if "dbc" in stats and "dbc_bf16" in stats:
        (mean_a, se_a), (mean_b, se_b) = stats["dbc"], stats["dbc_bf16"]
        se_diff = math.sqrt(se_a**2 + se_b**2)
        if mean_b == mean_a:
            verdict = "identical returns: within"
        elif math.isnan(se_diff):
            verdict = "one seed, no standard error: not tested against"
        else:
            verdict = "within" if abs(mean_b - mean_a) <= se_diff else "NOT within"
        print(
            f"  DBCSAC bf16 / float32: {mean_b / mean_a:.3f}; difference {mean_b - mean_a:+.1f}, standard error of the "
            f"difference {se_diff:.1f}: {verdict} one standard error"
        )
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"args": vars(args), "results": results, "mean_and_sem": stats}, f, indent=2)


if __name__ == "__main__":
    main()
