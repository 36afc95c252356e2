"""Does ``torch.compile`` speed up DBC's conv trunk on a CPU? Eager vs compiled, float32 and bfloat16 autocast.

The trunk is where DBCSAC's gradient step spends most of its time (4 convolutions on 9x84x84 frame stacks, batch
128). Each contender runs forward and backward on the same batch; the compiled one is ``torch.compile(trunk)``
(inductor, default mode), compiled before timing (the compile time is printed separately). Medians over rounds.

Run: ``python benchmarks/compile_speed.py`` (about 2 minutes on our 2-core CPU, compilation included).
"""

import argparse
import platform
import statistics
import time

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_dbc import PixelEncoder
from sb3_dbc.common.precision import autocast, bf16_supported


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--batch-size", type=int, default=128)
    parser.add_argument("--image-size", type=int, default=84)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=4, help="forward+backward passes per round")
    args = parser.parse_args()

    space = spaces.Box(0, 255, (9, args.image_size, args.image_size), np.uint8)
    trunk = PixelEncoder(space).trunk
    x = th.rand(args.batch_size, *space.shape)
    precisions = [False, True] if bf16_supported("cpu") else [False]

    def step(module, bf16: bool) -> None:
        with autocast("cpu", bf16):
            out = module(x)
        out.float().sum().backward()

    print(f"torch {th.__version__}, {th.get_num_threads()} threads, {platform.processor() or platform.machine()}")
    print(f"conv trunk forward + backward, batch {args.batch_size}, obs 9x{args.image_size}x{args.image_size}")
    print(f"{'contender':<28} {'median ms':>10} {'ratio to eager':>15}")
    for bf16 in precisions:
        label = "bf16 autocast" if bf16 else "float32"
        compile_start = time.perf_counter()
        compiled = th.compile(trunk)
        step(compiled, bf16)
        compile_seconds = time.perf_counter() - compile_start
        contenders = {f"eager, {label}": trunk, f"compiled, {label}": compiled}
        times: dict[str, list[float]] = {name: [] for name in contenders}
        for module in contenders.values():
            step(module, bf16)  # warm-up
        for _ in range(args.rounds):
            for name, module in contenders.items():
                start = time.perf_counter()
                for _ in range(args.steps):
                    step(module, bf16)
                times[name].append((time.perf_counter() - start) / args.steps * 1000)
        eager = statistics.median(times[f"eager, {label}"])
        for name, values in times.items():
            print(f"{name:<28} {statistics.median(values):>10.1f} {statistics.median(values) / eager:>15.2f}")
        print(f"(compilation, {label}: {compile_seconds:.1f} s)")


if __name__ == "__main__":
    main()
