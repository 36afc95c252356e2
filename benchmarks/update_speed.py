"""Milliseconds per gradient step: DBCSAC (float32 and bfloat16 mixed precision) vs SB3 SAC ``CnnPolicy`` (float32,
and under the same bfloat16 autocast for fairness) on the same batch shapes, in one run.

DBCSAC runs the authors' configuration (batch 128, hidden 1024, probabilistic dynamics, 6-d actions, 9x84x84
frame stacks); SB3 SAC runs its ``CnnPolicy`` defaults (NatureCNN, [256, 256]) on the same batch size and shapes.
Both sample from an SB3 ``ReplayBuffer`` filled directly with random transitions, so only the update differs.
Rounds interleave the contenders (SAC, DBCSAC fused, DBCSAC sequential, ...) so that load changes on a shared
machine hit them alike; the ratio of medians is the figure to quote. The timing loop and table are
:mod:`sb3_dbc.experiments.timing`. The bfloat16 rows need a device with native bfloat16 (a CPU with AMX or
AVX512-BF16, a CUDA GPU with bf16); elsewhere they are left out, and the script says so.

Run: ``python benchmarks/update_speed.py`` (``--quick`` for a smaller smoke run; ``--no-bf16`` for float32 only).
"""

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure

from sb3_dbc import DBCSAC
from sb3_dbc.common.precision import bf16_supported
from sb3_dbc.experiments.timing import ShapesOnlyEnv, fill_buffer, parse_timing_arguments, print_timings, time_train_steps


class AutocastSAC(SAC):
    """SB3's SAC with its gradient steps under the bfloat16 autocast DBCSAC's ``precision="bf16"`` uses."""

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        with th.autocast(device_type=self.device.type, dtype=th.bfloat16):
            super().train(gradient_steps, batch_size)


def add_arguments(parser) -> None:
    parser.add_argument("--sac-hidden", type=int, default=None, help="also time SB3 SAC with this MLP width")
    parser.add_argument("--no-bf16", action="store_true", help="time the float32 contenders only")


def main() -> None:
    args = parse_timing_arguments(__doc__, steps=5, transitions=600, extra=add_arguments)

    env = ShapesOnlyEnv(args.channels, args.image_size, args.action_dim)
    common = dict(
        buffer_size=args.transitions, batch_size=args.batch_size, replay_buffer_class=ReplayBuffer, device=args.device
    )
    contenders = {
        "SB3 SAC CnnPolicy": SAC("CnnPolicy", env, learning_starts=0, seed=0, **common),
        "DBCSAC fused": DBCSAC(
            "CnnPolicy", env, seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), update_order="fused", **common
        ),
        "DBCSAC sequential": DBCSAC(
            "CnnPolicy", env, seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), update_order="sequential", **common
        ),
    }
    if args.no_bf16:
        pass
    elif bf16_supported(args.device):
        contenders["SB3 SAC CnnPolicy, bf16 autocast"] = AutocastSAC("CnnPolicy", env, learning_starts=0, seed=0, **common)
        contenders["DBCSAC fused, bf16"] = DBCSAC(
            "CnnPolicy", env, seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), precision="bf16", **common
        )
    else:
        print(f"{args.device} has no native bfloat16: the bf16 rows are left out")
    if args.sac_hidden:
        contenders[f"SB3 SAC CnnPolicy [{args.sac_hidden}]*2"] = SAC(
            "CnnPolicy", env, learning_starts=0, seed=0, policy_kwargs=dict(net_arch=[args.sac_hidden] * 2), **common
        )
    rng = np.random.default_rng(0)
    for model in contenders.values():
        fill_buffer(model.replay_buffer, args.transitions, rng)
        model.set_logger(configure(folder=None, format_strings=[]))
        model.train(gradient_steps=2, batch_size=args.batch_size)  # warm-up: allocator, oneDNN primitives

    per_step = time_train_steps(contenders, args)
    print_timings(per_step, "SB3 SAC CnnPolicy", args, f"DBCSAC hidden {args.hidden}")


if __name__ == "__main__":
    main()
