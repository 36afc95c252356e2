"""Which features need which packages: core dependencies in pyproject.toml, a one-line hint for a missing extra,
and a run of the core features with every extra made unimportable."""

import os
import re
import subprocess
import sys
import textwrap

import pytest
from cli_fixtures import ENV_ID, REPO, error_of, tiny_config_fixture  # noqa: F401  (the tiny_config fixture)
from dbc_fakes import TinyImageEnv

from sb3_dbc import DBCSAC, EncoderSAC
from sb3_dbc.common.extras import require_module, require_tensorboard

tomllib = pytest.importorskip("tomllib")  # Python >= 3.11

#: Importable only with an extra of pyproject.toml (or the test tools).
EXTRA_MODULES = ("rl_zoo3", "optuna", "tensorboard", "highway_env", "nbclient", "nbformat", "ipykernel", "huggingface_sb3")


def _requirement_names(requirements):
    # "scikit-learn>=1.3" -> "scikit-learn", "imageio[pyav]>=2.31" -> "imageio"
    return {re.split(r"[\[<>=!~ ;]", requirement, maxsplit=1)[0].lower() for requirement in requirements}


def test_progress_bars_and_analysis_packages_are_core_dependencies_and_pinned():
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    core = _requirement_names(project["dependencies"])
    assert {"rich", "tqdm", "scikit-learn"} <= core
    assert "tensorboard" not in core and "tensorboard" in _requirement_names(project["optional-dependencies"]["tensorboard"])
    pinned = {line.split("==")[0].lower() for line in (REPO / "constraints.txt").read_text().splitlines() if "==" in line}
    assert {"rich", "tqdm", "scikit-learn", "tensorboard"} <= pinned


def _extras_named(text: str, pattern: str, where: str) -> list[str]:
    """The comma-separated extras that the one match of ``pattern`` (one group) names, backticks stripped."""
    matches = re.findall(pattern, text)
    assert len(matches) == 1, f"{where}: expected one match of {pattern!r}, found {len(matches)}"
    return [name.strip(" `") for name in re.split(r"[,;]", matches[0]) if name.strip(" `")]


@pytest.mark.parametrize("page", ["README.md", "docs/guides/installation.md"])
def test_the_install_pages_name_exactly_the_extras_of_pyproject(page):
    """One list of extras: the install command's comment names every extra of pyproject.toml once, the paragraph after
    it says what each adds, and what ``make test`` installs is what the Makefile installs."""
    extras = list(tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["optional-dependencies"])
    text = (REPO / page).read_text()
    listed = _extras_named(text, r'-e "\.\[zoo,notebooks\]"\s+# extras: ([^\n]*)', page)
    assert sorted(listed) == sorted(extras) and len(listed) == len(set(listed)), (page, listed, extras)
    paragraph = text[text.index("A plain `pip install -e .`") :].split("\n\n")[0]
    assert not [name for name in extras if f"`{name}`" not in paragraph], f"{page}: extras the paragraph leaves out"
    makefile = (REPO / "Makefile").read_text()
    installed = _extras_named(
        makefile, r'\$\(STAMP\):[^\n]*\n[^\n]*\n\t\$\(PIP\) install [^\n]*-e "\.\[([^\]]*)\]"', "Makefile"
    )
    said = _extras_named(" ".join(text.split()), r"`make test` the extras its tests need \(([^);]*)", page)
    assert sorted(said) == sorted(installed) and set(installed) <= set(extras), (page, said, installed)


@pytest.fixture
def no_tensorboard(monkeypatch):
    monkeypatch.setitem(sys.modules, "tensorboard", None)  # `import tensorboard` now raises ImportError


def test_tensorboard_log_without_tensorboard_names_the_extra(no_tensorboard, tmp_path):
    with pytest.raises(ImportError, match=r"^tensorboard_log='tb' needs tensorboard \(pip install 'sb3-dbc\[tensorboard\]'\)"):
        require_tensorboard("tb")
    require_tensorboard(None)  # nothing to write: nothing needed
    for method in (DBCSAC, EncoderSAC):  # every method of the scaffold, not only DBCSAC
        with pytest.raises(ImportError, match=r"pip install 'sb3-dbc\[tensorboard\]'"):
            method("CnnPolicy", TinyImageEnv(), buffer_size=10, tensorboard_log=str(tmp_path))
    with pytest.raises(ImportError, match=r"^the t-SNE needs scikit-learn \(pip install 'sb3-dbc\[x\]'\): "):
        require_module("no_such_module_here", "the t-SNE", "x", "scikit-learn")


def test_train_with_tensorboard_log_without_tensorboard_is_a_one_line_error(no_tensorboard, capsys, tiny_config, tmp_path):
    err = error_of(capsys, ["train", "--env", ENV_ID, "-conf", tiny_config, "-f", str(tmp_path), "-tb", str(tmp_path / "tb")])
    assert err.count("\n") == 1 and "pip install 'sb3-dbc[tensorboard]'" in err and err.startswith("sb3-dbc train: error: -tb")


CORE_ONLY_RUN = """
import importlib.abc, sys

class BlockExtras(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {blocked!r}:
            raise ImportError(f"No module named {{name!r}} (blocked: not a core dependency)")

sys.meta_path.insert(0, BlockExtras())

import gymnasium as gym
import sb3_dbc
from sb3_dbc import DBCSAC
from sb3_dbc.analysis import latent_tsne

env = gym.make("sb3_dbc/cartpole-swingup-video-v0", image_size=32, action_repeat=8, render_quality="fast",
               task_kwargs={{"time_limit": 2}})
model = DBCSAC("CnnPolicy", env, buffer_size=100, batch_size=8, learning_starts=10, seed=0,
               policy_kwargs=dict(net_arch=[16], features_extractor_kwargs=dict(features_dim=8)))
model.learn(20, progress_bar=True)
result = latent_tsne(model, env, n_points=12, path={png!r}, n_thumbnails=2, figsize=(3, 2), dpi=40)
print(result)
assert not any(name.split(".")[0] in {blocked!r} for name in sys.modules if sys.modules[name] is not None)
"""


@pytest.mark.slow
def test_core_features_run_with_every_extra_unimportable(tmp_path):
    code = textwrap.dedent(CORE_ONLY_RUN).format(blocked=EXTRA_MODULES, png=str(tmp_path / "tsne.png"))
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "PYTHONPATH": str(REPO)}
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    assert "LatentTSNE(12 points" in result.stdout and (tmp_path / "tsne.png").is_file()
