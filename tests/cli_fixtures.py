"""A tiny DBCSAC config and helpers shared by the tests of the ``sb3-dbc`` commands (test_cli, test_demo).

Runs use the real DBCSAC on a registered distractor id with tiny settings (32x32 frames, action repeat 8, 2-second
episodes = 25 agent steps, a few hundred agent steps).
"""

from pathlib import Path

import pytest
import yaml

from sb3_dbc.cli import main

REPO = Path(__file__).resolve().parent.parent
ENV_ID = "sb3_dbc/cartpole-swingup-ideal_gas-v0"
TINY_ENTRY = {
    "n_timesteps": 100,
    "policy": "CnnPolicy",
    "buffer_size": 200,
    "batch_size": 16,
    "learning_starts": 30,
    "policy_kwargs": "dict(net_arch=[32, 32], features_extractor_kwargs=dict(features_dim=8))",
    "env_kwargs": {
        "image_size": 32,
        "frame_stack": 2,
        "action_repeat": 8,
        "render_quality": "fast",
        "task_kwargs": {"time_limit": 2},
    },
    "eval_env_kwargs": {"distractor": "video"},
}


def write_config(path, entries):
    """Write ``entries`` as a YAML config file and return its path as a string."""
    path.write_text(yaml.safe_dump(entries))
    return str(path)


@pytest.fixture(scope="module", name="tiny_config")
def tiny_config_fixture(tmp_path_factory):
    """Path of a YAML config with one tiny entry, ``ENV_ID``; import ``tiny_config_fixture`` to use ``tiny_config``."""
    return write_config(tmp_path_factory.mktemp("conf") / "tiny.yml", {ENV_ID: TINY_ENTRY})


def error_of(capsys, args):
    """Run ``main(args)``, check it exits with code 2, and return what it wrote to stderr."""
    assert main(args) == 2
    return capsys.readouterr().err
