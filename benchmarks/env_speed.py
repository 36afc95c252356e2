"""Milliseconds per agent step: sb3_dbc envs with each distractor versus a hand-written loop of the same simulator.

Two env families (``--family``): ``dmc`` (the default, :func:`sb3_dbc.make_dmc_env` against plain dm-control) and
``highway`` (:func:`sb3_dbc.make_highway_env` against plain highway-env, see "Highway" below).

The dm-control peer ("plain dm-control") is what a hand-written pixel loop does: ``action_repeat`` calls of
``dm_control`` ``env.step`` and one ``physics.render(H, W, camera_id=0)`` per agent step. Our
envs do the same physics steps and one RGB render per agent step, plus, with a distractor, one
segmentation render and the compositing, and the frame stack. A second, stricter peer keeps one
dm-control ``Camera`` for all renders (as our envs do); the gap between it and "none default"
is our wrapper overhead, and between "none" and a distractor the cost of the distractor.

All configurations are measured in one process, in interleaved short blocks (``--steps`` agent
steps each, in a new random order every round), so that load from other processes hits them
alike. For each configuration the median over rounds of ms/step is printed, and its ratio to the
peer is the median over rounds of (block time / peer block time of the same round); these ratios
are the figures to compare (absolute times vary with the machine and its load).

Targets: with ``render_quality="fast"`` every distractor env is faster than plain dm-control
(ratio < 1.0); with "default", a distractor costs at most 15% over plain (ratio <= 1.15).

The colour and camera axes (scale 0.3, dynamic: the walks run every step) and the difficulty presets
(:data:`~sb3_dbc.envs.difficulty.DIFFICULTY_PRESETS`: "easy", "medium", "hard" set every axis) get rows
of their own; their target is to cost close to nothing beyond the render. The "vs none" column is their
median ratio to "none" of the same render quality; it also holds what the render of other views costs (a moved
camera draws other geometry at another cost) and, under load, a few percent of noise. So the cost beyond the
render is measured twice, each with the target <= 1.05 (5%): the "camera_1e-6" row runs the camera code every
step at scale 1e-6 (the stock view, so the "none" render), and the colour and camera code is timed alone (its
``step`` and ``info`` per agent step, no render) against the "none" step. The "camera" row (scale 0.3) has no
verdict: the gap between it and "camera_1e-6" is the render of the moved views.

Highway (``--family highway``, needs highway-env): the peer ("highway-env EnvViewer") is what one would write with
highway-env alone: ``HighwayEnvFast`` with ``ContinuousAction``, the same 0.2 s agent step (policy 5 Hz, simulator
10 Hz), its default Kinematics observation, and ``env.render()`` through its own viewer at the same image size, once
per step. Ours is ``make_highway_env`` with each distractor kind, at ``--image-size H W`` (default 48 96, the
driving benchmark's). The same interleaved blocks of random actions (``[-0.2, 0.2]``, so that few episodes end early)
and medians; no target.

Usage::

    python benchmarks/env_speed.py                  # cheetah-run, 84x84, 12 rounds of 50 steps
    python benchmarks/env_speed.py --domain walker --task walk --steps 100 --rounds 20
    python benchmarks/env_speed.py --quick          # a smoke run: 3 rounds of 10 steps, "fast" only
    python benchmarks/env_speed.py --family highway # the highway env vs plain highway-env, 48x96
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable, Sequence
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402
from dm_control import suite  # noqa: E402
from dm_control.mujoco.engine import Camera  # noqa: E402

from sb3_dbc import make_dmc_env  # noqa: E402
from sb3_dbc.envs.distractor_registry import DISTRACTOR_KINDS, DISTRACTORS  # noqa: E402
from sb3_dbc.envs.scene_axes import SceneDistraction  # noqa: E402

FAMILIES = ("dmc", "highway")
HIGHWAY_PEER = "highway-env EnvViewer"
QUALITIES = ("default", "fast")
#: The colour / camera axes and the presets, as make_dmc_env keyword arguments.
AXES = {
    "color": {"color_scale": 0.3, "color_dynamic": True},
    "camera": {"camera_scale": 0.3, "camera_dynamic": True},
    # A control: the camera code runs every step, but at a scale this small the view is the stock one, so the
    # render is the "none" one (scale 0 would switch the axis off).
    "camera_1e-6": {"camera_scale": 1e-6, "camera_dynamic": True},
    "easy": {"difficulty": "easy"},
    "medium": {"difficulty": "medium"},
    "hard": {"difficulty": "hard"},
}


def plain_dm_control(domain: str, task: str, size: int, action_repeat: int, seed: int) -> Callable[[int], float]:
    """A timer for the peer: dm-control steps plus one default render per agent step."""
    env = suite.load(domain, task, task_kwargs={"random": seed})
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    env.reset()

    def run(steps: int) -> float:
        start = time.perf_counter()
        for _ in range(steps):
            action = rng.uniform(spec.minimum, spec.maximum)
            for _ in range(action_repeat):
                timestep = env.step(action)
                if timestep.last():
                    env.reset()
                    break
            env.physics.render(size, size, camera_id=0)
        return time.perf_counter() - start

    return run


def plain_persistent_camera(domain: str, task: str, size: int, action_repeat: int, seed: int) -> Callable[[int], float]:
    """A stricter peer: like :func:`plain_dm_control` but with one ``Camera`` kept for all renders.

    ``physics.render`` builds and frees a camera and a MuJoCo scene at every call; our envs keep
    one, which is part of why they can match the peer while doing a segmentation render too.
    """
    env = suite.load(domain, task, task_kwargs={"random": seed})
    camera = Camera(env.physics, height=size, width=size, camera_id=0)
    spec = env.action_spec()
    rng = np.random.default_rng(seed)
    env.reset()

    def run(steps: int) -> float:
        start = time.perf_counter()
        for _ in range(steps):
            action = rng.uniform(spec.minimum, spec.maximum)
            for _ in range(action_repeat):
                timestep = env.step(action)
                if timestep.last():
                    env.reset()
                    break
            camera.render()
        return time.perf_counter() - start

    return run


def ours(domain: str, task: str, size: int, action_repeat: int, seed: int, **kwargs) -> Callable[[int], float]:
    """A timer for ``make_dmc_env(...).step`` with the given options."""
    env = make_dmc_env(domain, task, image_size=size, action_repeat=action_repeat, seed=seed, **kwargs)
    env.action_space.seed(seed)
    env.reset()

    def run(steps: int) -> float:
        start = time.perf_counter()
        for _ in range(steps):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            if terminated or truncated:
                env.reset()
        return time.perf_counter() - start

    run.env = env  # type: ignore[attr-defined]  # for axis_code_ms
    return run


def axis_code_ms(env, calls: int = 2000) -> float:
    """Milliseconds per agent step spent in the colour / camera code itself (every axis's ``step`` and the ``info``
    it adds), without the render: a moved camera or new colours also change what the renderer draws, which the
    whole-step rows include and this does not."""
    wrapper = env
    while not isinstance(wrapper, SceneDistraction):
        wrapper = wrapper.env
    start = time.perf_counter()
    for _ in range(calls):
        for _, axis in wrapper.axes:
            axis.step()
        wrapper._info({})
    return 1000.0 * (time.perf_counter() - start) / calls


def _target(name: str, peer_name: str, ratio: float, vs_none: list[float]) -> str:
    """The target column of a row (ratios are to the peer; ``vs_none`` to "none" of the same quality)."""
    if vs_none:
        against_none = statistics.median(vs_none)
        axis = name.split()[0]
        if axis == "camera":  # other views render at another cost: what the control row isolates
            return f"vs none {against_none:.2f} (moved views: the render differs)"
        verdict = ("ok" if against_none <= 1.05 else "MISSED") if axis in ("color", "camera_1e-6") else ""
        return f"vs none {against_none:.2f} {verdict}".rstrip()
    if name == peer_name:
        return "peer"
    if name.startswith("plain"):
        return "(stricter peer, for reference)"
    if name.endswith("fast"):
        return "< 1.00 " + ("ok" if ratio < 1.0 else "MISSED")
    if not name.startswith("none"):
        return "<= 1.15 " + ("ok" if ratio <= 1.15 else "MISSED")
    return ""


def highway_speed(image_size: tuple[int, int], rounds: int, steps: int, seed: int = 0) -> dict[str, list[float]]:
    """Seconds per agent step of the plain highway-env loop (:data:`HIGHWAY_PEER`) and of ``make_highway_env`` with
    each distractor kind (``"sb3_dbc <kind>"``), one value per round: blocks of ``steps`` random steps, in a new
    random order every round."""
    from highway_env.envs.highway_env import HighwayEnvFast

    from sb3_dbc import make_highway_env

    height, width = image_size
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
    peer.reset(seed=seed)
    envs: dict[str, Any] = {HIGHWAY_PEER: peer}
    for distractor in DISTRACTORS:
        envs[f"sb3_dbc {distractor}"] = make_highway_env(image_size=(height, width), seed=seed, distractor=distractor)
        envs[f"sb3_dbc {distractor}"].reset()
    rng = np.random.default_rng(seed)
    times: dict[str, list[float]] = {name: [] for name in envs}
    try:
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
    finally:
        for env in envs.values():
            env.close()
    return times


def print_highway_speed(times: dict[str, list[float]], image_size: Sequence[int], steps: int) -> None:
    """The medians over rounds of :func:`highway_speed`'s times, with the median ratio to the peer's same round."""
    peer_times = times[HIGHWAY_PEER]
    height, width = image_size
    print(f"ms per agent step (0.2 s of traffic), {height}x{width}, median of {len(peer_times)} rounds of {steps} steps:")
    for name, values in times.items():
        ratio = statistics.median(v / p for v, p in zip(values, peer_times, strict=True))
        print(f"  {name:>22}: {1e3 * statistics.median(values):6.2f} ms  (x{ratio:.2f} the peer)")


def parse_arguments(argv: Sequence[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--family", default="dmc", choices=FAMILIES, help="dmc (default) or highway")
    parser.add_argument("--domain", default="cheetah")
    parser.add_argument("--task", default="run")
    parser.add_argument(
        "--image-size", type=int, nargs="+", default=None, help="dmc: one side (default 84); highway: H W (default 48 96)"
    )
    parser.add_argument("--action-repeat", type=int, default=2)
    parser.add_argument("--steps", type=int, default=50, help="agent steps per configuration and round")
    parser.add_argument("--rounds", type=int, default=12)
    parser.add_argument("--video-dir", default=None, help="dmc: video files for 'video' (default: offline photo pans)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="3 rounds of 10 steps, 'fast' quality only (a smoke run)")
    args = parser.parse_args(argv)
    if args.family == "dmc":
        args.image_size = 84 if args.image_size is None else args.image_size
        if isinstance(args.image_size, list):
            if len(args.image_size) != 1:
                parser.error(f"--image-size takes one side with --family dmc, got {args.image_size}")
            args.image_size = args.image_size[0]
    else:
        args.image_size = (48, 96) if args.image_size is None else tuple(args.image_size)
        if len(args.image_size) != 2:
            parser.error(f"--image-size takes H W with --family highway, got {list(args.image_size)}")
    if args.quick:
        args.steps, args.rounds = 10, 3
    return args


def main(argv: Sequence[str] | None = None) -> None:
    args = parse_arguments(argv)
    if args.family == "highway":
        print_highway_speed(highway_speed(args.image_size, args.rounds, args.steps, args.seed), args.image_size, args.steps)
        return
    qualities = ("fast",) if args.quick else QUALITIES

    common = (args.domain, args.task, args.image_size, args.action_repeat, args.seed)
    timers: dict[str, Callable[[int], float]] = {
        "plain dm-control (default render)": plain_dm_control(*common),
        "plain, persistent Camera (default)": plain_persistent_camera(*common),
    }
    videos = {"video_dir": args.video_dir} if args.video_dir else {}
    for quality in qualities:
        for distractor in DISTRACTORS:
            extra = videos if DISTRACTOR_KINDS[distractor].takes_video_files else {}
            timers[f"{distractor:11s} {quality}"] = ours(*common, distractor=distractor, render_quality=quality, **extra)
        for axis, kwargs in AXES.items():
            extra = videos if "difficulty" in kwargs else {}
            timers[f"{axis:11s} {quality}"] = ours(*common, render_quality=quality, **kwargs, **extra)

    for run in timers.values():  # warm-up: GL contexts, caches, first decode
        run(10)
    peer_name = "plain dm-control (default render)"
    times: dict[str, list[float]] = {name: [] for name in timers}
    ratios: dict[str, list[float]] = {name: [] for name in timers}
    vs_none: dict[str, list[float]] = {name: [] for name in timers}
    order_rng = np.random.default_rng(args.seed)
    for _ in range(args.rounds):
        names = list(timers)
        order_rng.shuffle(names)
        block = {name: 1000.0 * timers[name](args.steps) / args.steps for name in names}
        for name, value in block.items():
            times[name].append(value)
            ratios[name].append(value / block[peer_name])
            quality = name.rsplit(" ", 1)[-1]
            if name.split()[0] in AXES:
                vs_none[name].append(value / block[f"{'none':11s} {quality}"])

    print(
        f"{args.domain}-{args.task}, {args.image_size}x{args.image_size}, action_repeat={args.action_repeat}, "
        f"{args.rounds} rounds x {args.steps} steps per configuration"
    )
    print(f"{'configuration':36s} {'ms/step':>8s} {'ratio':>6s}  target")
    for name in timers:
        value = statistics.median(times[name])
        ratio = statistics.median(ratios[name])
        target = _target(name, peer_name, ratio, vs_none[name])
        print(f"{name:36s} {value:8.2f} {ratio:6.2f}  {target}")
    print("\nthe colour / camera code alone (axis steps and info, no render), per agent step:")
    for quality in qualities:
        none_ms = statistics.median(times[f"{'none':11s} {quality}"])
        for axis in ("color", "camera"):
            cost = axis_code_ms(timers[f"{axis:11s} {quality}"].env)
            share = cost / none_ms
            verdict = "ok" if share <= 0.05 else "MISSED"
            print(f"{axis:9s} {quality:7s} {cost:8.3f} ms = {100 * share:.1f}% of 'none {quality}' (target <= 5%) {verdict}")


if __name__ == "__main__":
    main()
