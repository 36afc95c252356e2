"""Every Python block of the README and of the documentation pages runs, so an example cannot drift from the code.

The blocks of one page run in order in one namespace, as a reader pastes them into one Python session, in a
temporary working directory. They run at tiny sizes (:func:`tiny_sizes`): 40 px images rendered fast, 20-step
episodes, at most 40 agent steps per ``learn``, a replay buffer of 300 transitions, batches of 8. A block that
must not run is marked ``<!-- docs-test: compile-only (why) -->`` on the line before its fence; it is compiled.
"""

from __future__ import annotations

import inspect
import re
import textwrap
from pathlib import Path

import pytest
import torch as th
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

import sb3_dbc
import sb3_dbc.checkpoints
import sb3_dbc.envs
import sb3_dbc.envs.dmc

REPO = Path(__file__).resolve().parents[1]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md")), *sorted((REPO / "docs" / "guides").glob("*.md"))]
# A fence at any indent (inside a list item too), optionally preceded by the marker line.
BLOCK = re.compile(
    r"^(?:[ ]*<!-- docs-test: (?P<mode>[\w-]+)(?P<reason>[^>]*)-->\n)?(?P<indent>[ ]*)```python\n(?P<code>.*?)^(?P=indent)```",
    re.M | re.S,
)
MODES = ("compile-only",)

MAX_IMAGE_SIZE = 48
TINY_IMAGE_SIZE = 40  # SB3's NatureCNN (SAC's CnnPolicy) needs 36 px and up
MAX_LEARN_STEPS = 40
MAX_BUFFER = 300
MAX_LEARNING_STARTS = 16
MAX_BATCH = 8
EPISODE_SECONDS = 0.4  # 40 physics steps of 10 ms: 20 agent steps at action repeat 2
MAX_CHECKPOINT_FREQ = 10


def python_blocks(page: Path) -> list[tuple[int, str | None, str]]:
    """(line, mode, code) of every Python block of a page; mode is None for a block that runs."""
    text = page.read_text()
    blocks = []
    for match in BLOCK.finditer(text):
        mode = match.group("mode")
        if mode is not None and mode not in MODES:
            raise ValueError(f"{page.name}: unknown docs-test marker {mode!r}; accepted: {', '.join(MODES)}")
        line = text.count("\n", 0, match.start("code")) + 1
        blocks.append((line, mode, textwrap.dedent(match.group("code"))))
    return blocks


@pytest.fixture
def tiny_sizes(monkeypatch, tmp_path):
    """Shrink what the examples build, without changing what they call: image size, episode length, learn steps,
    buffer, batch and checkpoint frequency. The examples run in ``tmp_path``, on one torch thread (tiny tensors gain
    nothing from two, and on a busy machine two threads' barriers make each gradient step 20x slower)."""
    monkeypatch.chdir(tmp_path)
    threads = th.get_num_threads()
    th.set_num_threads(1)
    make_dmc_env = sb3_dbc.envs.dmc.make_dmc_env

    def tiny_make_dmc_env(*args, **kwargs):
        if kwargs.get("image_size", 84) > MAX_IMAGE_SIZE:
            kwargs["image_size"] = TINY_IMAGE_SIZE
        kwargs.setdefault("render_quality", "fast")
        kwargs["task_kwargs"] = {"time_limit": EPISODE_SECONDS, **(kwargs.get("task_kwargs") or {})}
        return make_dmc_env(*args, **kwargs)

    for module in (sb3_dbc, sb3_dbc.envs, sb3_dbc.envs.dmc):
        monkeypatch.setattr(module, "make_dmc_env", tiny_make_dmc_env)

    off_policy_init = OffPolicyAlgorithm.__init__
    signature = inspect.signature(off_policy_init)

    def tiny_init(self, *args, **kwargs):
        bound = signature.bind(self, *args, **kwargs)
        for name, limit in (("buffer_size", MAX_BUFFER), ("learning_starts", MAX_LEARNING_STARTS), ("batch_size", MAX_BATCH)):
            bound.arguments[name] = min(bound.arguments.get(name, signature.parameters[name].default), limit)
        off_policy_init(*bound.args, **bound.kwargs)

    monkeypatch.setattr(OffPolicyAlgorithm, "__init__", tiny_init)

    setup_learn = BaseAlgorithm._setup_learn

    def tiny_setup_learn(self, total_timesteps, *args, **kwargs):
        return setup_learn(self, min(total_timesteps, MAX_LEARN_STEPS), *args, **kwargs)

    monkeypatch.setattr(BaseAlgorithm, "_setup_learn", tiny_setup_learn)

    checkpoint_init = sb3_dbc.checkpoints.ResumableCheckpoint.__init__

    def tiny_checkpoint_init(self, folder, save_freq, *args, **kwargs):
        checkpoint_init(self, folder, min(save_freq, MAX_CHECKPOINT_FREQ), *args, **kwargs)

    monkeypatch.setattr(sb3_dbc.checkpoints.ResumableCheckpoint, "__init__", tiny_checkpoint_init)
    yield
    th.set_num_threads(threads)


@pytest.mark.parametrize("page", PAGES, ids=lambda page: page.relative_to(REPO).as_posix())
def test_every_python_block_of_the_page_runs(page, tiny_sizes):
    namespace = {"__name__": "__docs_example__"}
    for line, mode, code in python_blocks(page):
        compiled = compile(code, f"{page.relative_to(REPO)}:{line}", "exec")
        if mode is None:
            exec(compiled, namespace)


def test_blocks_are_found_in_list_items_and_markers_are_checked(tmp_path):
    page = tmp_path / "page.md"
    page.write_text(
        "text\n\n```python\nx = 1\n```\n\n- item\n\n  ```python\n  y = x\n  ```\n\n"
        "<!-- docs-test: compile-only (needs a file) -->\n```python\nopen('missing.zip')\n```\n\n```bash\nls\n```\n"
    )
    assert python_blocks(page) == [(4, None, "x = 1\n"), (10, None, "y = x\n"), (15, "compile-only", "open('missing.zip')\n")]
    page.write_text("<!-- docs-test: skip -->\n```python\nx = 1\n```\n")
    with pytest.raises(ValueError, match="unknown docs-test marker 'skip'; accepted: compile-only"):
        python_blocks(page)


def test_the_tiny_sizes_reach_what_the_examples_build(tiny_sizes):
    env = sb3_dbc.make_dmc_env("cartpole", "swingup")
    model = sb3_dbc.DBCSAC("CnnPolicy", env, buffer_size=100_000).learn(100_000)
    assert env.observation_space.shape == (9, TINY_IMAGE_SIZE, TINY_IMAGE_SIZE)
    assert model.num_timesteps == MAX_LEARN_STEPS and model.replay_buffer.buffer_size == MAX_BUFFER
    assert model.batch_size == MAX_BATCH
