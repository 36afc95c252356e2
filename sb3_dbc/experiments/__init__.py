"""Machinery of the benchmark scripts (``benchmarks/*.py``), importable from any working directory.

* :mod:`sb3_dbc.experiments.methods`: the methods the sweeps train, read from ``zoo_configs/``, and their scale.
* :mod:`sb3_dbc.experiments.pixel_run`: one pixel training run (:class:`~sb3_dbc.experiments.pixel_run.RunSpec`,
  ``train_run``), which checkpoints itself and keeps a resumable learning curve.
* :mod:`sb3_dbc.experiments.curves`: a run's learning curve and loop profile callbacks.
* :mod:`sb3_dbc.experiments.run_folders`: a run's stored ``result.json``, the committed summaries, the folder's lock.
* :mod:`sb3_dbc.experiments.pool`: ``run_sweep``, every run without a result, in local processes or on Ray.
* :mod:`sb3_dbc.experiments.benchmark_cli`: the flags, summaries and ``--publish`` the benchmark grids share.
* :mod:`sb3_dbc.experiments.timing`: milliseconds per gradient step of several models, rounds interleaved.

The submodules import torch, SB3 and dm-control only where they need them; import them by name.
"""
