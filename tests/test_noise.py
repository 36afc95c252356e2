"""What a newcomer should not see: dm-control's settotalmass deprecation, setuptools' licence-table deprecation, Ray's
colour codes in a log file, and one pasted heading repeated in the results page's sidebar."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import textwrap
import warnings
from collections import Counter
from pathlib import Path

import pytest
from markdown_it import MarkdownIt

REPO = Path(__file__).resolve().parents[1]
SETTOTALMASS = "compiler attribute 'settotalmass' is deprecated"


def run_python(script: str, unset: tuple[str, ...] = (), **env: str) -> subprocess.CompletedProcess:
    """``script`` in a fresh interpreter, its stdout and stderr pipes (not terminals), as when written to a file.

    :param unset: environment variables removed for it
    :param env: environment variables set for it
    """
    env = {**{k: v for k, v in os.environ.items() if k not in unset}, "MUJOCO_GL": "egl", **env}
    script = textwrap.dedent(script)
    return subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, env=env)


def test_cheetah_envs_do_not_print_the_settotalmass_deprecation():
    # dm-control's cheetah.xml sets <compiler settotalmass>; MuJoCo reports it through absl at every load.
    result = run_python(
        f"""
        import gymnasium as gym
        from absl import logging
        import sb3_dbc

        sb3_dbc.make_dmc_env("cheetah", "run", from_pixels=False).close()
        gym.make("sb3_dbc/cheetah-run-v0", from_pixels=False).close()
        logging.warning("after the load: {SETTOTALMASS} (still shown)")  # only the load is filtered
        print("OK")
        """
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "OK"
    assert result.stderr.count("settotalmass") == 1 and "(still shown)" in result.stderr, result.stderr


def test_pyproject_license_is_an_spdx_expression_without_deprecation_warnings():
    from packaging.requirements import Requirement
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # setuptools' SetuptoolsDeprecationWarning for `license = {text = ...}`
        dist = apply_configuration(Distribution(), str(REPO / "pyproject.toml"))
    assert dist.metadata.license_expression == "MIT"
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    build_requires = tomllib.loads((REPO / "pyproject.toml").read_text())["build-system"]["requires"]
    (setuptools,) = [Requirement(r) for r in build_requires if Requirement(r).name == "setuptools"]
    # An SPDX string needs setuptools >= 77 (PEP 639); an older one would refuse it.
    assert "77.0" in setuptools.specifier and "76.9" not in setuptools.specifier


RAY_LOG_LINE = """
    import io, os
    from sb3_dbc.experiments.ray_backend import import_ray

    ray = import_ray()
    from ray._private import ray_constants
    from ray._private.worker import print_worker_logs

    out = io.StringIO()
    line = {"pid": 4321, "ip": "10.0.0.1", "localhost": "10.0.0.1", "task_name": "_execute", "lines": ["step 10"]}
    print_worker_logs(line, out)
    print(repr(out.getvalue()), ray_constants.RAY_DEDUP_LOGS)
"""


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs the ray extra")
def test_ray_worker_lines_are_plain_text_when_not_written_to_a_terminal():
    """Ray's driver prints each worker line behind a coloured ``(task pid=...)`` prefix; written to a file (no
    terminal), the prefix is plain and deduplication (whose notes are always coloured) is off. Starts no Ray."""
    plain = run_python(RAY_LOG_LINE, unset=("RAY_COLOR_PREFIX", "RAY_DEDUP_LOGS"))
    assert plain.returncode == 0, plain.stderr
    assert plain.stdout.strip() == "'(_execute pid=4321) step 10\\n' False"
    # A value the user set is kept: RAY_COLOR_PREFIX=1 still colours the prefix.
    coloured = run_python(RAY_LOG_LINE, RAY_COLOR_PREFIX="1", RAY_DEDUP_LOGS="1")
    assert coloured.returncode == 0, coloured.stderr
    assert "\\x1b[" in coloured.stdout and coloured.stdout.strip().endswith("True")


def headings(path: Path) -> list[str]:
    """The text of every heading of a Markdown page, as MyST and GitHub parse it (fenced code aside)."""
    tokens = MarkdownIt("commonmark").enable("table").parse(path.read_text(encoding="utf-8"))
    return [tokens[i + 1].content for i, token in enumerate(tokens) if token.type == "heading_open"]


def test_results_page_headings_are_its_own_not_pasted_output():
    """Script output pasted verbatim into results.md keeps its text, but a heading line in it is escaped (``\\##``):
    otherwise each paste adds the same section to the page's sidebar (25 times, once)."""
    page = REPO / "docs" / "results.md"
    repeated = {text: n for text, n in Counter(headings(page)).items() if n > 1}
    assert not repeated, f"{page.name}: headings repeated (escape a pasted heading as '\\##'): {repeated}"
    pasted = {text for output in (REPO / "docs" / "results").rglob("*.md") for text in headings(output)}
    assert not pasted & set(headings(page)), f"script-output headings made sections of {page.name}; escape them as '\\##'"
    assert "## cartpole-swingup (action repeat 8), return at 100k environment steps" in page.read_text()  # still there
