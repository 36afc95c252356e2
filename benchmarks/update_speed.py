"""Milliseconds per gradient step: DBCSAC (float32 and bfloat16 mixed precision) vs SB3 SAC ``CnnPolicy`` (float32,
and under the same bfloat16 autocast for fairness) on the same batch shapes, in one run.

DBCSAC runs the authors' configuration (batch 128, hidden 1024, probabilistic dynamics, 6-d actions, 9x84x84
frame stacks); SB3 SAC runs its ``CnnPolicy`` defaults (NatureCNN, [256, 256]) on the same batch size and shapes.
Both sample from an SB3 ``ReplayBuffer`` filled directly with random transitions, so only the update differs.
Rounds interleave the contenders (SAC, DBCSAC fused, DBCSAC sequential, ...) so that load changes on a shared
machine hit them alike; the ratio of medians is the figure to quote. The timing loop and table are
:mod:`sb3_dbc.experiments.timing`. The bfloat16 rows need a device with native bfloat16 (a CPU with AMX or
AVX512-BF16, a CUDA GPU with bf16); elsewhere they are left out, and the script says so.

Two more rows give the floor under DBCSAC's step: its conv trunk alone, doing the convolution work of one fused step
and nothing else (forward passes over the observations with gradient and over the next observations with the online
and the target encoder, and the two backward passes, the critic's and the objective's). FLOP counts per step:
``--flops``.

Each setting runs in a fresh process: the default ISA and, with ``--isa AVX512_CORE_BF16``, oneDNN limited to a CPU
without AMX; each with glibc's malloc tuned as the ``sb3-dbc`` command line runs it and with its defaults
(``--allocator``, :mod:`sb3_dbc.common.allocator`). The last table puts every setting's ratios side by side.

Run: ``python benchmarks/update_speed.py --threads 1 --isa AVX512_CORE_BF16`` (``--quick`` for a smaller smoke run;
``--no-bf16`` for float32 only).
"""

import numpy as np
import torch as th
from stable_baselines3 import SAC
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.logger import configure

from sb3_dbc import DBCSAC
from sb3_dbc.common.precision import bf16_supported, uses_bf16
from sb3_dbc.experiments.timing import ShapesOnlyEnv, fill_buffer, time_train_steps, timing_main


class AutocastSAC(SAC):
    """SB3's SAC with its gradient steps under the bfloat16 autocast DBCSAC's ``precision="bf16"`` uses."""

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        with th.autocast(device_type=self.device.type, dtype=th.bfloat16):
            super().train(gradient_steps, batch_size)


class ConvTrunkOnly:
    """The convolution work of one fused DBCSAC step of ``model`` and nothing else: the trunk over the observations
    with gradient, over the next observations with the online and the target encoder without, and two backward
    passes from the trunk features (the critic's TD gradient and the objective's each traverse the trunk)."""

    def __init__(self, model: DBCSAC) -> None:
        self.model = model
        self.replay_buffer = model.replay_buffer

    def set_logger(self, logger) -> None:
        pass

    def train(self, gradient_steps: int, batch_size: int = 64) -> None:
        model, policy = self.model, self.model.policy
        model._input_dtype = th.bfloat16 if uses_bf16(model.precision, model.device) else th.float32
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(batch_size)
            observations = policy.preprocess(data.observations, model._input_dtype)
            next_observations = policy.preprocess(data.next_observations, model._input_dtype)
            with th.no_grad():
                model._trunk(policy.encoder, next_observations)
                model._trunk(policy.target_encoder, next_observations)
            features = model._trunk(policy.encoder, observations)
            gradient = th.ones_like(features)
            features.backward(gradient, retain_graph=True)
            features.backward(gradient)


def add_arguments(parser) -> None:
    parser.add_argument("--sac-hidden", type=int, default=None, help="also time SB3 SAC with this MLP width")
    parser.add_argument("--no-bf16", action="store_true", help="time the float32 contenders only")
    parser.add_argument("--flops", action="store_true", help="also print each contender's FLOPs per step")


def measure(args) -> dict[str, list[float]]:
    env = ShapesOnlyEnv(args.channels, args.image_size, args.action_dim)
    common = dict(
        buffer_size=args.transitions, batch_size=args.batch_size, replay_buffer_class=ReplayBuffer, device=args.device
    )
    dbc_kwargs = dict(seed=0, policy_kwargs=dict(net_arch=[args.hidden] * 2), **common)
    contenders = {
        "SB3 SAC CnnPolicy": SAC("CnnPolicy", env, learning_starts=0, seed=0, **common),
        "DBCSAC fused": DBCSAC("CnnPolicy", env, update_order="fused", **dbc_kwargs),
        "DBCSAC sequential": DBCSAC("CnnPolicy", env, update_order="sequential", **dbc_kwargs),
        "DBCSAC conv trunk alone": ConvTrunkOnly(DBCSAC("CnnPolicy", env, **dbc_kwargs)),
    }
    if args.no_bf16:
        pass
    elif bf16_supported(args.device):
        contenders["SB3 SAC CnnPolicy, bf16 autocast"] = AutocastSAC("CnnPolicy", env, learning_starts=0, seed=0, **common)
        contenders["DBCSAC fused, bf16"] = DBCSAC("CnnPolicy", env, precision="bf16", **dbc_kwargs)
        contenders["DBCSAC conv trunk alone, bf16"] = ConvTrunkOnly(DBCSAC("CnnPolicy", env, precision="bf16", **dbc_kwargs))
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
    if args.flops:
        print_flops(contenders, args)
    return time_train_steps(contenders, args)


def flop_counts(model, batch_size: int) -> dict[str, float]:
    """GFLOP per gradient step of ``model`` by ATen operation (``"convolution"``, ``"convolution_backward"``,
    ``"mm"``, ...), as torch's FlopCounterMode computes them from the operands' shapes; over two steps, so that the
    actor's every-second-step update counts half."""
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as counter:
        model.train(gradient_steps=2, batch_size=batch_size)
    return {str(op).split(".")[1]: n / 2e9 for op, n in counter.get_flop_counts()["Global"].items()}


def print_flops(contenders: dict, args) -> None:
    """Floating-point operations per gradient step of each contender, by kind (:func:`flop_counts`)."""
    print("GFLOP per gradient step (convolutions forward / backward, matrix products, total):")
    for name, model in contenders.items():
        counts = flop_counts(model, args.batch_size)
        conv, conv_backward = counts.get("convolution", 0.0), counts.get("convolution_backward", 0.0)
        matmul = counts.get("mm", 0.0) + counts.get("addmm", 0.0) + counts.get("bmm", 0.0)
        print(f"  {name:<34} {conv:6.1f} / {conv_backward:6.1f}  {matmul:6.1f}  {sum(counts.values()):6.1f}")


def main() -> None:
    timing_main(
        measure,
        "SB3 SAC CnnPolicy",
        lambda args: f"DBCSAC hidden {args.hidden}",
        __file__,
        __doc__,
        steps=5,
        transitions=600,
        extra=add_arguments,
        first_setting_only=["--flops"],  # the same counts under every setting
    )


if __name__ == "__main__":
    main()
