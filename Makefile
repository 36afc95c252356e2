# Two entry points: `make demo` (set up what the demo needs, then a short CPU DBCSAC run) and `make test` (set up
# everything, then ruff and pytest). Everything installs into a local virtual environment, pinned by constraints.txt.
VENV ?= .venv
PYTHON ?= python3
PY := $(VENV)/bin/python
PIP := $(PY) -m pip -q --disable-pip-version-check
# One stamp per install: every extra (test, lint, setup) and the demo's (the core and `zoo`, for `sb3-dbc train`).
STAMP := $(VENV)/.installed
DEMO_STAMP := $(VENV)/.installed-demo
# Empty (the default, and CI's): torch from the indexes pip is configured with; from PyPI on Linux that is the CUDA
# build, several GB. On a CPU-only machine, `make demo TORCH_INDEX=https://download.pytorch.org/whl/cpu` adds
# PyTorch's CPU wheel index for the torch step: its torch==X+cpu wheel (about 190 MB) satisfies constraints.txt's
# torch==X and sorts above PyPI's torch==X, so pip takes it. Read when torch is installed (a fresh .venv).
TORCH_INDEX ?=
export MUJOCO_GL ?= egl

.PHONY: setup test demo lint bench clean

setup: $(STAMP)

# A fresh venv, then torch on its own before the package, so the build pip picks is the one chosen here.
define install_torch
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --upgrade "pip>=24"
	$(PIP) install -c constraints.txt $(if $(TORCH_INDEX),--extra-index-url $(TORCH_INDEX) )torch
endef

$(STAMP): pyproject.toml constraints.txt
	$(install_torch)
	$(PIP) install -c constraints.txt -e ".[zoo,notebooks,driving,test]"
	touch $@

$(DEMO_STAMP): pyproject.toml constraints.txt
	$(install_torch)
	$(PIP) install -c constraints.txt -e ".[zoo]"
	touch $@

test: $(STAMP)
	$(VENV)/bin/ruff check sb3_dbc tests benchmarks
	$(PY) -m pytest -q

demo: $(DEMO_STAMP)
	$(PY) -m sb3_dbc demo --output demo_output

lint: $(STAMP)
	$(VENV)/bin/ruff check sb3_dbc tests benchmarks
	$(VENV)/bin/ruff format --check sb3_dbc tests benchmarks

clean:
	rm -rf $(VENV) demo_output .pytest_cache
