"""benchmarks/update_speed.py's floor row: the conv trunk alone does one fused step's convolution work."""

import numpy as np
import torch as th
from benchmark_modules import load_benchmark
from stable_baselines3.common.buffers import ReplayBuffer
from torch.utils.flop_counter import FlopCounterMode

from sb3_dbc import DBCSAC
from sb3_dbc.experiments.timing import ShapesOnlyEnv, fill_buffer


def test_the_conv_trunk_alone_does_the_convolutions_of_one_fused_step_and_nothing_else():
    update_speed = load_benchmark("update_speed")
    env = ShapesOnlyEnv(channels=9, size=32, action_dim=2)
    kwargs = dict(buffer_size=20, batch_size=4, replay_buffer_class=ReplayBuffer, learning_starts=0, seed=0)
    model = DBCSAC("CnnPolicy", env, policy_kwargs=dict(net_arch=[16, 16]), **kwargs)
    fill_buffer(model.replay_buffer, 20, np.random.default_rng(0))
    model.set_logger(update_speed.configure(folder=None, format_strings=[]))
    trunk_only = update_speed.ConvTrunkOnly(model)

    def conv_flops(contender) -> dict[str, int]:
        with FlopCounterMode(display=False) as counter:
            contender.train(gradient_steps=1, batch_size=4)
        return {str(op): n for op, n in counter.get_flop_counts()["Global"].items() if "convolution" in str(op)}

    step_flops = conv_flops(model)
    model.policy.zero_grad(set_to_none=True)
    target_before = [p.clone() for p in model.policy.target_encoder.parameters()]
    assert conv_flops(trunk_only) == step_flops  # the same conv work as a fused gradient step
    conv = model.policy.encoder.trunk.convs[0]
    assert conv.weight.grad is not None and conv.weight.grad.abs().sum() > 0
    assert all(th.equal(a, b) for a, b in zip(target_before, model.policy.target_encoder.parameters(), strict=True))
