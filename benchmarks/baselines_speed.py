"""Milliseconds per gradient step of the comparison methods (sb3_dbc.baselines) against DBCSAC, in one run.

Every contender is DBCSAC's agent with another auxiliary objective (same encoder, MLPs, batch, ``update_order``);
all sample from an SB3 ``ReplayBuffer`` filled directly with random transitions (:mod:`sb3_dbc.experiments.timing`),
so only the auxiliary objective differs. Rounds interleave the contenders so that
load changes on a shared machine hit them alike; quote the ratio of medians to DBCSAC.

Like ``update_speed.py``, each setting (``--isa``, ``--allocator``) runs in a fresh process and the last table puts
them side by side.

Run: ``python benchmarks/baselines_speed.py --allocator tuned`` (``--quick`` for a smaller smoke run).
"""

import numpy as np
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure

from sb3_dbc import DBCSAC, CastroBisimSAC, ContrastiveSAC, DeepMDPSAC, EncoderSAC, ReconstructionSAC
from sb3_dbc.experiments.timing import ShapesOnlyEnv, fill_buffer, time_train_steps, timing_main


def measure(args) -> dict[str, list[float]]:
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

    return time_train_steps(contenders, args)


def main() -> None:
    timing_main(measure, "DBCSAC", lambda args: f"hidden {args.hidden}", __file__, __doc__, steps=3, transitions=400)


if __name__ == "__main__":
    main()
