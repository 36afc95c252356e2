"""rl_zoo3 integration: DBCSAC in the zoo's registries, distractor env ids and a fixed experiment manager.

What this module adds to rl_zoo3 2.9.x (:func:`register_zoo` does it):

* ``"dbcsac"`` in ``rl_zoo3.utils.ALGOS`` (the dict ``train``, ``enjoy`` and the experiment manager all share),
  with an Optuna sampler and converter for DBCSAC's own parameters in ``rl_zoo3.hyperparams_opt``; likewise
  ``"objectivesac"`` (:class:`~sb3_dbc.ObjectiveSAC`, any objective: YAML keys ``objective`` and
  ``objective_kwargs``) and the comparison methods of :mod:`sb3_dbc.baselines` under the names of
  ``sb3_dbc.baselines.BASELINES``
  (``"encodersac"``, ``"reconstructionsac"``, ...), whose sampler searches the SAC knobs they share.
* Gymnasium ids with a fixed distractor, one per registered ``sb3_dbc/<domain>-<task>-v0`` id and key of
  :data:`DISTRACTOR_ID_KWARGS` (each distractor kind with a background, each difficulty preset), e.g.
  ``sb3_dbc/<domain>-<task>-video-v0``. They are registered with
  all the other ids on ``import sb3_dbc`` (:mod:`sb3_dbc.envs.registration`, re-exported here); stock rl_zoo3
  sees them with ``--gym-packages sb3_dbc`` (its evaluation envs then still miss the YAML ``env_kwargs``).
* :class:`DBCExperimentManager`, an ``ExperimentManager`` that

  - gives the evaluation env the YAML ``env_kwargs`` (rl_zoo3 2.9.2 applies them to the training env only:
    it binds ``eval_env_kwargs`` to the command-line dict before the YAML is read, so evaluation silently ran
    the env's defaults);
  - reads a new YAML key ``eval_env_kwargs``, merged over ``env_kwargs`` for the evaluation env only (for
    example another distractor, to measure generalisation);
  - merges ``--env-kwargs`` / ``--eval-env-kwargs`` over the YAML values key by key (rl_zoo3 replaces the
    whole YAML dict, which drops image size, action repeat and distractor when one key is overridden);
  - accepts an Optuna journal file (``*.log`` or ``*.journal``) or a database URL as ``--storage``, marks each
    trial with the worker that ran it (user attribute ``worker`` = ``"<hostname>:<pid>"``), writes its report
    without pandas (rl_zoo3's needs it; it is not installed) and an optimization-history PNG instead of plotly
    windows;
  - loads ``--trial-id 0`` too (rl_zoo3 tests ``if trial_id:`` and skips trial 0);
  - turns a bad hyperparameter or env keyword argument (a typo in ``-params``, an out-of-range or wrong-type
    ``--env-kwargs`` value), refused by the package's own checks while the envs and the model are built, into a
    :class:`SetupError` naming it, which ``sb3-dbc train`` prints as one line (exit code 2); a setup that fails
    removes the run folder it created (rl_zoo3 leaves an empty ``<env>_<N>`` folder behind).

The modules: :mod:`~sb3_dbc.zoo.registry` (:func:`register_zoo`, the samplers), :mod:`~sb3_dbc.zoo.manager`
(:class:`DBCExperimentManager`), :mod:`~sb3_dbc.zoo.setup_checks` (:class:`SetupError`, :func:`is_input_check`),
:mod:`~sb3_dbc.zoo.resuming` (a resumed run's counters and monitor files), :mod:`~sb3_dbc.zoo.studies` (Optuna
storage and reports). Everything public is importable from ``sb3_dbc.zoo``.
"""

from sb3_dbc.envs.registration import (
    DISTRACTOR_ID_KWARGS,
    base_env_ids,
    distractor_env_id,
    register_distractor_env_ids,
)
from sb3_dbc.zoo.manager import DBCExperimentManager
from sb3_dbc.zoo.registry import convert_dbcsac_params, register_zoo, sample_dbcsac_params, sample_objective_sac_params
from sb3_dbc.zoo.setup_checks import PACKAGE_DIR, SetupError, is_input_check
from sb3_dbc.zoo.studies import (
    JOURNAL_SUFFIXES,
    WORKER_ATTR,
    check_storage,
    report_study,
    resolve_storage,
    worker_name,
    write_trials_csv,
)

__all__ = [
    "DISTRACTOR_ID_KWARGS",
    "JOURNAL_SUFFIXES",
    "PACKAGE_DIR",
    "WORKER_ATTR",
    "DBCExperimentManager",
    "SetupError",
    "base_env_ids",
    "check_storage",
    "convert_dbcsac_params",
    "distractor_env_id",
    "is_input_check",
    "register_distractor_env_ids",
    "register_zoo",
    "report_study",
    "resolve_storage",
    "sample_dbcsac_params",
    "sample_objective_sac_params",
    "worker_name",
    "write_trials_csv",
]
