"""Milliseconds per gradient step of the comparison methods (sb3_dbc.baselines) against DBCSAC, in one run.

Every contender is DBCSAC's agent with another auxiliary objective (same encoder, MLPs, batch, ``update_order``);
all sample from an SB3 ``ReplayBuffer`` filled directly with random transitions (helpers from
``benchmarks/update_speed.py``), so only the auxiliary objective differs. Rounds interleave the contenders so that
load changes on a shared machine hit them alike; quote the ratio of medians to DBCSAC.

Run: ``python benchmarks/baselines_speed.py`` (``--quick`` for a smaller smoke run).
"""

import argparse

import numpy as np
import torch as th
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure
from update_speed import ShapesOnlyEnv, fill_buffer, print_timings, time_train_steps

from sb3_dbc import DBCSAC, CastroBisimSAC, ContrastiveSAC, DeepMDPSAC, EncoderSAC, ReconstructionSAC


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--channels", type=int, default=9, help="3 RGB frames stacked")
    parser.add_argument("--action-dim", type=int, default=6)
    parser.add_argument("--hidden", type=int, default=1024, help="actor/critic MLP width")
    parser.add_argument("--steps", type=int, default=3, help="timed gradient steps per contender and round")
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--transitions", type=int, default=400, help="random transitions in the replay buffer")
    parser.add_argument("--threads", type=int, default=None, help="torch.set_num_threads (default: torch's choice)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--quick", action="store_true", help="smoke run: 48x48 images, 2 rounds of 2 steps")
    args = parser.parse_args()
    if args.quick:
        args.image_size, args.rounds, args.steps, args.transitions = 48, 2, 2, 200
    if args.threads is not None:
        th.set_num_threads(args.threads)

    env = ShapesOnlyEnv(args.channels, args.image_size, args.action_dim)
    common = dict(
        buffer_size=args.transitions,
        batch_size=args.batch_size,
        replay_buffer_class=ReplayBuffer,
        device=args.device,
        seed=0,
        policy_kwargs=dict(net_arch=[args.hidden] * 2),
    )
    contenders = {
        "DBCSAC": DBCSAC("CnnPolicy", env, **common),
        "EncoderSAC (no aux loss)": EncoderSAC("CnnPolicy", env, **common),
        "ReconstructionSAC": ReconstructionSAC("CnnPolicy", env, **common),
        "ContrastiveSAC": ContrastiveSAC("CnnPolicy", env, **common),
        "DeepMDPSAC": DeepMDPSAC("CnnPolicy", env, **common),
        "CastroBisimSAC (all pairs)": CastroBisimSAC("CnnPolicy", env, **common),
        "CastroBisimSAC (permutation)": CastroBisimSAC("CnnPolicy", env, psi_pairs="permutation", **common),
        "DBCSAC mico": DBCSAC("CnnPolicy", env, bisim_distance="mico", **common),
    }
    for model in contenders.values():
        fill_buffer(model.replay_buffer, args.transitions, np.random.default_rng(0))  # the same batches for all
        model.set_logger(configure(folder=None, format_strings=[]))
        model.train(gradient_steps=2, batch_size=args.batch_size)  # warm-up: allocator, oneDNN primitives

    per_step = time_train_steps(contenders, args)
    print_timings(per_step, "DBCSAC", args, f"hidden {args.hidden}")


if __name__ == "__main__":
    main()
