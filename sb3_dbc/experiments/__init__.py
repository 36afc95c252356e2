"""Machinery of the benchmark scripts (``benchmarks/*.py``), importable from any working directory.

* :mod:`sb3_dbc.experiments.sweep`: resumable sweeps of CPU-scale pixel training runs (one ``result.json`` per run).
* :mod:`sb3_dbc.experiments.timing`: milliseconds per gradient step of several models, rounds interleaved.

The submodules import torch, SB3 and dm-control only where they need them; import them by name.
"""
