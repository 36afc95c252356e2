"""sb3-dbc: Deep Bisimulation for Control for Stable-Baselines3."""

import os

# MuJoCo renders offscreen through EGL on headless machines; glfw needs a display and osmesa is
# rarely installed. Respect a user's explicit choice, set before the first dm-control import.
os.environ.setdefault("MUJOCO_GL", "egl")

from sb3_dbc.common.native_libraries import preload_triton  # noqa: E402

# Before dm-control's rendering loads Mesa: Triton's LLVM and Mesa's clash when Triton comes second.
preload_triton()

from sb3_dbc.analysis import (  # noqa: E402
    distractor_gallery,
    evaluate_zero_shot,
    freeze_encoder,
    invariance_score,
    latent_tsne,
    transfer_encoder,
)
from sb3_dbc.baselines import (  # noqa: E402
    CastroBisimSAC,
    ContrastiveSAC,
    DeepMDPSAC,
    EncoderSAC,
    ReconstructionSAC,
)
from sb3_dbc.buffers import DictFrameStackReplayBuffer, FrameStackReplayBuffer  # noqa: E402
from sb3_dbc.checkpoints import ResumableCheckpoint, resume  # noqa: E402
from sb3_dbc.common.allocator import tune_cpu_allocator  # noqa: E402
from sb3_dbc.common.torch_layers import DBCEncoder  # noqa: E402
from sb3_dbc.dbc import DBCSAC  # noqa: E402
from sb3_dbc.envs import make_dmc_env, make_highway_env, split_video_files  # noqa: E402  (also registers the sb3_dbc/... env ids)
from sb3_dbc.objective_sac import ObjectiveSAC  # noqa: E402
from sb3_dbc.sharing import export_policy, inspect_zip, load_policy  # noqa: E402
from sb3_dbc.version import __version__  # noqa: E402

__all__ = [
    "DBCSAC",
    "CastroBisimSAC",
    "ContrastiveSAC",
    "DBCEncoder",
    "DeepMDPSAC",
    "EncoderSAC",
    "DictFrameStackReplayBuffer",
    "FrameStackReplayBuffer",
    "ObjectiveSAC",
    "ReconstructionSAC",
    "ResumableCheckpoint",
    "__version__",
    "distractor_gallery",
    "evaluate_zero_shot",
    "export_policy",
    "freeze_encoder",
    "inspect_zip",
    "invariance_score",
    "latent_tsne",
    "load_policy",
    "make_dmc_env",
    "make_highway_env",
    "resume",
    "split_video_files",
    "transfer_encoder",
    "tune_cpu_allocator",
]
