# Read the Docs: the same strict build as `make docs` (conf.py sets nitpicky; fail_on_warning is -W).
version: 2

build:
  os: ubuntu-24.04
  tools:
    python: "3.11"
  # Importing dm-control loads the EGL library named by MUJOCO_GL=egl (docs/conf.py's default); nothing renders.
  apt_packages:
    - libegl1
    - libgl1
  jobs:
    install:
      # PyTorch's CPU wheel (about 190 MB) instead of PyPI's CUDA build (several GB): the docs only import torch.
      - pip install -c constraints.txt --extra-index-url https://download.pytorch.org/whl/cpu torch
      # Every extra whose package a module imports (rl_zoo3 for sb3_dbc.zoo), pinned as in CI.
      - pip install -c constraints.txt -e ".[docs,zoo,notebooks,driving]"

sphinx:
  configuration: docs/conf.py
  fail_on_warning: true
