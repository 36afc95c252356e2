# Two entry points: `make demo` (set up what the demo needs, then a short CPU DBCSAC run) and `make test` (set up
# everything, then ruff and pytest). Everything installs into a local virtual environment, pinned by constraints.txt.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
PIP := $(PY) -m pip -q --disable-pip-version-check
# One stamp per install: every extra (test, lint, setup) and the demo's (the core and `zoo`, for `sb3-dbc train`).
STAMP := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.installed-demo
DOCS_STAMP := $(VENV)/.installed-docs
# Empty (the default, and CI's): torch from the indexes pip is configured with; from PyPI on Linux that is the CUDA
# build, several GB. On a CPU-only machine, `make demo TORCH_INDEX=https://download.pytorch.org/whl/cpu` adds
# PyTorch's CPU wheel index for the torch step: its torch==X+cpu wheel (about 190 MB) satisfies constraints.txt's
# torch==X and sorts above PyPI's torch==X, so pip takes it. Read when torch is installed (a fresh .venv).
TORCH_INDEX ?=
export MUJOCO_GL ?= egl

.PHONY: setup test test-ray demo lint bench clean docs

setup: $(STAMP)

# A fresh venv, then torch on its own before the package, so the build pip picks is the one chosen here.
define install_torch
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade "pip>=24"
	$(PIP) install -c constraints.txt $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX) )torch
endef

$(STAMP): pyproject.toml constraints.txt
	$(install_torch)
	$(PIP) install -c constraints.txt -e ".[zoo,notebooks,driving,test,ray]"
	touch $@

$(DEMO_STAMP): pyproject.toml constraints.txt
	$(install_torch)
	$(PIP) install -c constraints.txt -e ".[zoo]"
	touch $@

# The docs import every module (rl_zoo3 for sb3_dbc.zoo...): everything `make test` installs, then Sphinx.
$(DOCS_STAMP): $(STAMP)
	$(PIP) install -c constraints.txt -e ".[docs]"
	touch $@

test: $(STAMP)
	$(VENV)/bin/ruff check sb3_dbc tests benchmarks
	$(PY) -m pytest -q
	$(MAKE) test-ray

# The tests that start Ray (pytest -m ray), in a network namespace of their own that holds only loopback (needs root:
# `unshare --net`): Ray advertises the machine's interface address otherwise, and a test may talk to loopback only.
test-ray: $(STAMP)
	unshare --net sh -c 'ip link set lo up && $(PY) -m pytest -q -m ray tests/test_ray_sweep.py'

demo: $(DEMO_STAMP)
	$(PY) -m sb3_dbc demo --output demo_output

lint: $(STAMP)
	$(VENV)/bin/ruff check sb3_dbc tests benchmarks
	$(VENV)/bin/ruff format --check sb3_dbc tests benchmarks

# The documentation site, docs/_build/html/index.html. Strict: -W makes a warning an error, -n makes every
# cross-reference one that must resolve (the API pages in docs/api/ are generated from __all__ by docs/conf.py).
docs: $(DOCS_STAMP)
	$(PY) -m sphinx -b html -W -n --keep-going -q docs docs/_build/html

clean:
	rm -rf $(VENV) demo_output .pytest_cache docs/_build docs/api
