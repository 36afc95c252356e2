"""What ``export_policy(..., evaluate=N, video=True)`` measures and records before the folder is written: the
policy's returns over ``N`` deterministic episodes (``results.json``, with the keys huggingface_sb3 and rl_zoo3
write, and the card's ``model-index``) and one deterministic episode as ``replay.mp4`` (H.264, written with imageio's
PyAV plugin: PyAV ships FFmpeg, so no system ``ffmpeg`` is needed).

Both run the policy being exported on the env the folder records (its id and env kwargs; the env given instead),
normalised as the folder records, exactly as ``sb3-dbc enjoy --exported`` would: the same seed gives the same returns.
"""

from __future__ import annotations

import datetime
import json
import tempfile
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecEnv

from sb3_dbc.common.checks import check_int
from sb3_dbc.objective_sac.policies import ObjectiveSACPolicy
from sb3_dbc.sharing.config import REPLAY_FILE, RESULTS_FILE, ExportError
from sb3_dbc.sharing.loading import exported_env

#: A replay stops after this many agent steps if its episode has not ended (an env without a time limit).
MAX_REPLAY_STEPS = 10_000
#: Frames per second of a replay whose env's metadata gives no ``render_fps`` (SB3's VecVideoRecorder's default).
DEFAULT_FPS = 30.0
#: Encoders tried for ``replay.mp4``, in order: H.264 is what browsers and the Hub's player play.
VIDEO_CODECS = ("libx264", "h264")


def _evaluated_env_id(env: GymEnv | str | None, venv: VecEnv, config: Mapping[str, Any]) -> str | None:
    if isinstance(env, str):
        return env
    if env is None:
        return config["env"]["id"]
    spec = venv.get_attr("spec")[0]
    return getattr(spec, "id", None)


def _frame(image: Any) -> np.ndarray:
    """A rendered frame as ``(H, W, 3)`` uint8 of even height and width (H.264's yuv420p needs them even: an odd
    one is padded by repeating its last row or column)."""
    if image is None:
        raise ExportError(
            "video=True: the env's render() returned None: give an env made with render_mode='rgb_array' (an env made "
            "here from its id is)"
        )
    frame = np.asarray(image)
    if frame.ndim != 3 or frame.shape[2] != 3 or frame.dtype != np.uint8:
        raise ExportError(
            f"video=True: the env's render() returned an array of shape {frame.shape} and dtype {frame.dtype}; a video "
            "needs (H, W, 3) uint8 RGB frames (render_mode='rgb_array')"
        )
    return np.pad(frame, ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0)), mode="edge")


def _video_codec() -> str:
    import av  # noqa: PLC0415  (PyAV: a core dependency)

    for name in VIDEO_CODECS:
        try:
            av.codec.Codec(name, "w")
        except (av.codec.codec.UnknownCodecError, ValueError):
            continue
        return name
    raise ExportError(f"video=True needs an H.264 encoder, and this PyAV ({av.__version__}) has none of {VIDEO_CODECS}")


def _record(policy: ObjectiveSACPolicy, venv: VecEnv, seed: int | None) -> tuple[bytes, dict[str, Any]]:
    """One deterministic episode of ``policy`` on ``venv``'s first env, as mp4 bytes, and what it shows."""
    import imageio.v3 as iio  # noqa: PLC0415

    codec = _video_codec()
    fps = venv.get_attr("metadata")[0].get("render_fps") or DEFAULT_FPS
    if seed is not None:
        venv.seed(seed)  # the same first episode as the evaluation's
    obs = venv.reset()
    episode_return, length, frames, ended = 0.0, 0, 0, False
    with tempfile.TemporaryDirectory() as directory:
        path = Path(directory) / REPLAY_FILE
        with iio.imopen(path, "w", plugin="pyav") as video:
            video.init_video_stream(codec, fps=float(fps), pixel_format="yuv420p")
            video.write_frame(_frame(venv.render()))
            frames += 1
            while length < MAX_REPLAY_STEPS:
                action, _ = policy.predict(obs, deterministic=True)
                obs, rewards, dones, _ = venv.step(action)
                episode_return += float(rewards[0])
                length += 1
                if dones[0]:  # the next frame would be the auto-reset's first one
                    ended = True
                    break
                video.write_frame(_frame(venv.render()))
                frames += 1
        data = path.read_bytes()
    if not ended:
        warnings.warn(
            f"the replay's episode did not end in {MAX_REPLAY_STEPS} steps: {REPLAY_FILE} shows its first {MAX_REPLAY_STEPS}",
            UserWarning,
            stacklevel=4,
        )
    info = {"file": REPLAY_FILE, "frames": frames, "fps": float(fps), "length": length, "ended": ended}
    return data, {**info, "return": episode_return}


def measure(
    policy: ObjectiveSACPolicy,
    config: Mapping[str, Any],
    evaluate: int | None,
    video: bool,
    env: GymEnv | str | None,
    env_kwargs: Mapping[str, Any] | None,
    seed: int | None,
) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Evaluate ``policy`` for ``evaluate`` deterministic episodes and / or record one as a video.

    :param policy: the policy being exported
    :param config: the folder's ``config.json`` content so far (its env id, env kwargs and normalisation)
    :param evaluate: the number of episodes (``None``: no evaluation)
    :param video: record ``replay.mp4``
    :param env: the env to run on (``None``: the folder's env id and kwargs; an id: that id with the folder's kwargs)
    :param env_kwargs: keyword arguments over the folder's (with ``env`` ``None`` or an id)
    :param seed: seeds the env before the evaluation and again before the replay (``None``: unseeded)
    :return: the ``evaluation`` entries for ``config.json`` and the files to add (``results.json``, ``replay.mp4``)
    :raises ExportError: no env to make, an env of other spaces, one that does not render, or, with ``evaluate``, an
        env with no Gymnasium id (``results.json`` and the model-index name it)
    """
    if evaluate is not None:
        evaluate = check_int("evaluate", evaluate, 1)
    if seed is not None:
        seed = check_int("eval_seed", seed, 0)
    entries: dict[str, Any] = {}
    files: dict[str, bytes] = {}
    if env is None and config["env"]["id"] is None:
        raise ExportError(
            "evaluate=N / video=True run the policy on the env it was trained on, and the model's env records no "
            "Gymnasium id to make it from: pass eval_env= (an env, or the id it was trained on) or env_id="
        )
    made_here = env is None or isinstance(env, str)
    venv, made = exported_env(
        config,
        policy.observation_space,
        policy.action_space,
        env,
        env_kwargs,
        render_mode="rgb_array" if video and made_here else None,
    )
    try:
        env_id = _evaluated_env_id(env, venv, config)
        if evaluate is not None:
            if env_id is None:
                raise ExportError(
                    "evaluate=N: the env to evaluate on has no Gymnasium id (its spec is None), which results.json and "
                    "the card's model-index name: make it with gym.make(id, ...), or pass eval_env='<id>'"
                )
            if seed is not None:
                venv.seed(seed)
            returns, lengths = evaluate_policy(policy, venv, evaluate, deterministic=True, return_episode_rewards=True)
            when = datetime.datetime.now().isoformat()
            mean, std = float(np.mean(returns)), float(np.std(returns))
            entries.update(
                mean_return=mean,
                std_return=std,
                n_episodes=evaluate,
                deterministic=True,
                env_id=env_id,
                seed=seed,
                eval_datetime=when,
                returns=[float(value) for value in returns],
                lengths=[int(value) for value in lengths],
            )
            results = {
                "mean_reward": mean,
                "std_reward": std,
                "is_deterministic": True,
                "n_eval_episodes": evaluate,
                "eval_datetime": when,
            }
            files[RESULTS_FILE] = (json.dumps(results, indent=1) + "\n").encode()
        if video:
            files[REPLAY_FILE], replay = _record(policy, venv, seed)
            entries["replay"] = {**replay, "env_id": env_id, "seed": seed}
    finally:
        if made:
            venv.close()
    return entries, files
