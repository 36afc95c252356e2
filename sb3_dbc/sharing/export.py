"""Writing an exported folder: :func:`export_policy` (a model in memory) and :func:`export_run` (an rl_zoo3 run
folder or a model zip, what ``sb3-dbc export`` calls).

The folder holds ``model.safetensors`` (the policy's tensors: encoder, actor, critics and target critics, and the
objective's networks unless left out), ``config.json`` (everything needed to rebuild them, as plain JSON: see
:mod:`sb3_dbc.sharing.config`), ``README.md`` (a model card, with the Hugging Face Hub's metadata block for
Stable-Baselines3 agents), with ``evaluate=N`` a ``results.json``, with ``video=True`` a ``replay.mp4`` (see
:mod:`sb3_dbc.sharing.results`), and ``manifest.json`` (the size and sha256 of each of the others). Nothing in it is
a pickle.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from safetensors.torch import save as safetensors_bytes
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dbc.common.checks import ArgumentTypeError, check_bool, check_int
from sb3_dbc.objective_sac import ObjectiveSAC
from sb3_dbc.objective_sac.saving import SAVED_CLASS_KEY, read_saved_data
from sb3_dbc.sharing.card import model_card
from sb3_dbc.sharing.config import (
    CARD_FILE,
    CONFIG_FILE,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_FILE,
    WEIGHTS_FILE,
    ExportError,
    allowed_classes,
    space_to_json,
    value_to_json,
)
from sb3_dbc.sharing.folder_checks import manifest_bytes
from sb3_dbc.sharing.inspection import UnusualImportsError, inspect_zip
from sb3_dbc.sharing.results import measure
from sb3_dbc.sharing.sections import (
    ALGORITHM_NAMES,
    env_section,
    evaluation_section,
    hyperparameters_section,
    library_versions,
    normalization_section,
    stored_weights,
    training_section,
)

# ----------------------------------------------------------------------------------------------------------------
# Writing
# ----------------------------------------------------------------------------------------------------------------


def _check_target(folder: str | os.PathLike) -> Path:
    if not isinstance(folder, (str, os.PathLike)):
        raise ArgumentTypeError(f"folder must be a path, got {folder!r} ({type(folder).__name__})")
    target = Path(folder)
    if target.exists() and not (target.is_dir() and not any(target.iterdir())):
        raise ExportError(
            f"{os.fspath(folder)!r} exists and is not an empty folder: export into a new folder (nothing was written)"
        )
    return target


def _write_folder(target: Path, files: Mapping[str, bytes]) -> None:
    """Write ``files`` and their ``manifest.json`` into a hidden sibling folder, then rename it to ``target``: a
    failed or killed export leaves no half-written folder under that name."""
    files = {**files, MANIFEST_FILE: manifest_bytes(files)}
    target.parent.mkdir(parents=True, exist_ok=True)
    temporary = target.parent / f".{target.name}.tmp-{os.getpid()}"
    shutil.rmtree(temporary, ignore_errors=True)
    temporary.mkdir()
    try:
        for name, content in files.items():
            (temporary / name).write_bytes(content)
        os.replace(temporary, target)  # also replaces an empty folder of that name
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


def export_policy(
    model: ObjectiveSAC,
    folder: str | os.PathLike,
    *,
    include_objective: bool = True,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    vec_normalize: VecNormalize | None = None,
    mean_return: float | None = None,
    std_return: float | None = None,
    n_eval_episodes: int | None = None,
    invariance: float | Mapping[str, Any] | None = None,
    extra_classes: Sequence[type] = (),
    evaluate: int | None = None,
    video: bool = False,
    eval_env: GymEnv | str | None = None,
    eval_env_kwargs: Mapping[str, Any] | None = None,
    eval_seed: int | None = 0,
) -> Path:
    """Write ``model``'s policy as a folder anyone can load without running code from it (see
    :func:`~sb3_dbc.sharing.load_policy`): ``model.safetensors``, ``config.json``, a ``README.md`` model card and
    ``manifest.json`` (each file's size and sha256: loading refuses a folder changed since export).

    With ``evaluate=N``, the policy is run for ``N`` deterministic episodes on the env the folder records (the env it
    was trained on: its id with its env kwargs; or ``eval_env``) and ``results.json`` (``mean_reward``,
    ``std_reward``, ``is_deterministic``, ``n_eval_episodes``, ``eval_datetime``, as huggingface_sb3 writes it) and
    the card's ``model-index`` give that evaluation; without it the card says the agent was not evaluated. With
    ``video=True``, one deterministic episode (the evaluation's first, on the same seed) is recorded as
    ``replay.mp4``. Both files are listed in the manifest like the others.

    Everything is checked, measured and recorded before anything is written; the folder appears whole or not at all.

    :param model: a model of an sb3-dbc method (:class:`~sb3_dbc.ObjectiveSAC`, :class:`~sb3_dbc.DBCSAC`, a baseline)
    :param folder: a new (or empty) folder
    :param include_objective: also store the objective's networks (DBC's dynamics model and reward decoder, a
        decoder...): needed to continue training them; ``False`` leaves them out (``from_exported`` then trains them
        from scratch, and says so)
    :param env_id: the Gymnasium id it was trained on (``None``: the id of the model's env when ``gym.make`` or
        :func:`~sb3_dbc.make_dmc_env` made it, from ``env.spec``)
    :param env_kwargs: the keyword arguments of that env over the id's registered ones, as ``gym.make(env_id,
        **env_kwargs)`` takes them (``None``: those of the model's env, when its id is read from it); the distractor
        settings on the card are the id's registered ones overridden by these
    :param vec_normalize: the observation / reward normalisation it was trained with (``None``: the model's own
        ``VecNormalize`` wrapper, if any); its statistics go into ``config.json``
    :param mean_return: its mean evaluation return measured elsewhere, for the card, which says it was reported, not
        evaluated at export (``None``: not given); not with ``evaluate``
    :param std_return: the standard deviation of those returns (with ``mean_return``)
    :param n_eval_episodes: the number of evaluation episodes (with ``mean_return``)
    :param invariance: its invariance score, a number or the dict :func:`sb3_dbc.invariance_score` returns
    :param extra_classes: classes of your own the policy uses (an objective, an encoder), allowed by name in the
        config; pass the same to ``load_policy``
    :param evaluate: evaluate the policy for this many deterministic episodes and write ``results.json`` and the
        card's ``model-index`` (``None``: not evaluated)
    :param video: record one deterministic episode as ``replay.mp4`` (the env's ``render()`` frames)
    :param eval_env: the env to evaluate and record on: ``None``, the folder's env id with its env kwargs (made with
        ``render_mode="rgb_array"`` for the video); an id, that id with the folder's env kwargs (a distractor variant,
        at the trained image size); or an env (a VecEnv or a Gymnasium env; with ``video``, made with
        ``render_mode="rgb_array"``), which is not closed
    :param eval_env_kwargs: keyword arguments over the folder's env kwargs, for the env made from an id
    :param eval_seed: seeds the env before the evaluation and again before the replay (``None``: unseeded); the
        evaluation is then the one ``evaluate_exported(folder, n_episodes=evaluate, seed=eval_seed)`` gives
    :return: the folder
    :raises ArgumentTypeError: ``model`` is not an sb3-dbc method's model, or an argument of the wrong type
    :raises ExportError: the folder exists and is not empty, a policy argument that plain JSON cannot hold or a class
        outside the allow-list, float64 weights, or (``evaluate`` / ``video``) no env to run on, an env of other
        spaces, one that does not render, or an env with no id to name in ``results.json``
    """
    if not isinstance(model, ObjectiveSAC):
        raise ArgumentTypeError(
            "export_policy needs a model of an sb3-dbc method (ObjectiveSAC, DBCSAC, EncoderSAC, ...), got "
            f"{type(model).__name__}"
        )
    include_objective = check_bool("include_objective", include_objective)
    video = check_bool("video", video)
    if evaluate is not None:
        evaluate = check_int("evaluate", evaluate, 1)
        if mean_return is not None or std_return is not None or n_eval_episodes is not None:
            raise ValueError(
                "mean_return, std_return and n_eval_episodes give a return measured elsewhere, evaluate=N measures one "
                "at export: give one or the other"
            )
    if evaluate is None and not video and (eval_env is not None or eval_env_kwargs is not None):
        raise ValueError("eval_env and eval_env_kwargs are the env of evaluate=N / video=True: give one of those too")
    if eval_env_kwargs is not None and not isinstance(eval_env_kwargs, Mapping):
        raise ArgumentTypeError(f"eval_env_kwargs must be a dict or None, got {eval_env_kwargs!r}")
    target = _check_target(folder)
    classes = allowed_classes(extra_classes)
    policy = model.policy
    constructor = policy._get_constructor_parameters()
    for name in ("observation_space", "action_space", "lr_schedule"):
        constructor.pop(name)
    hyperparameters, not_exported = hyperparameters_section(model, classes)
    tensors, aliases = stored_weights(model, include_objective)
    weights = safetensors_bytes(tensors, metadata={"format": "pt", "sb3_dbc_format_version": str(FORMAT_VERSION)})
    config = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "algorithm": {
            "class": value_to_json(type(model), "the model's class", classes)["__class__"],
            "hyperparameters": hyperparameters,
            "policy_kwargs": value_to_json(model.policy_kwargs, "policy_kwargs", classes),
            "not_exported": not_exported,
        },
        "policy": {
            "class": value_to_json(type(policy), "the policy's class", classes)["__class__"],
            "kwargs": value_to_json(constructor, "the policy's constructor arguments", classes),
        },
        "observation_space": space_to_json(policy.observation_space, "the observation space"),
        "action_space": space_to_json(policy.action_space, "the action space"),
        "weights": {
            "file": WEIGHTS_FILE,
            "bytes": len(weights),
            "sha256": hashlib.sha256(weights).hexdigest(),
            "objective_included": include_objective,
            "tensors": {
                name: {"shape": list(t.shape), "dtype": str(t.dtype).removeprefix("torch.")} for name, t in tensors.items()
            },
            "aliases": aliases,
        },
        "training": training_section(model),
        "env": env_section(model, env_id, env_kwargs),
        "normalization": normalization_section(
            vec_normalize if vec_normalize is not None else model.get_vec_normalize_env(), policy.observation_space
        ),
        "evaluation": evaluation_section(mean_return, std_return, n_eval_episodes, invariance),
        "versions": library_versions(),
    }
    measured: dict[str, bytes] = {}
    if evaluate is not None or video:
        entries, measured = measure(policy, config, evaluate, video, eval_env, eval_env_kwargs, eval_seed)
        config["evaluation"] = value_to_json({**entries, **config["evaluation"]}, "evaluation", {})
    config_bytes = (json.dumps(config, indent=1, allow_nan=False) + "\n").encode()
    card = model_card(config, target.name).encode()
    _write_folder(target, {WEIGHTS_FILE: weights, CONFIG_FILE: config_bytes, CARD_FILE: card, **measured})
    return target


# ----------------------------------------------------------------------------------------------------------------
# From a run folder or a zip
# ----------------------------------------------------------------------------------------------------------------


def _algorithm_of(zip_path: Path, data: Mapping[str, Any], algo: str | type[ObjectiveSAC] | None) -> type[ObjectiveSAC]:
    if isinstance(algo, type) and issubclass(algo, ObjectiveSAC):
        return algo
    if isinstance(algo, str):
        if algo not in ALGORITHM_NAMES:
            raise ValueError(f"Unknown algo {algo!r}; accepted: {', '.join(ALGORITHM_NAMES)}")
        return ALGORITHM_NAMES[algo]
    if algo is not None:
        raise ArgumentTypeError(
            f"algo must be a name ({', '.join(ALGORITHM_NAMES)}), an ObjectiveSAC subclass or None, got {algo!r}"
        )
    saved = allowed_classes().get(str(data.get(SAVED_CLASS_KEY)))
    if not (isinstance(saved, type) and issubclass(saved, ObjectiveSAC)):
        raise ExportError(
            f"{os.fspath(zip_path)!r} does not say which sb3-dbc method saved it (its {SAVED_CLASS_KEY!r} is "
            f"{data.get(SAVED_CLASS_KEY)!r}): pass algo= (one of {', '.join(ALGORITHM_NAMES)})"
        )
    return saved


def _find_run_files(run: Path, load_best: bool) -> tuple[Path, Path]:
    """The model zip and the parameter folder (``<run>/<env name>/`` with ``args.yml``) of an rl_zoo3 run folder."""
    params = [path for path in sorted(run.iterdir()) if path.is_dir() and (path / "args.yml").is_file()]
    if len(params) != 1:
        raise ExportError(
            f"{os.fspath(run)!r} is not an rl_zoo3 run folder: it should hold one <env name>/args.yml, found {len(params)}"
        )
    zip_path = run / ("best_model.zip" if load_best else f"{params[0].name}.zip")
    if not zip_path.is_file():
        hint = "" if load_best else " (a run killed before its end has none: pass --load-best, or a checkpoint's model.zip)"
        raise ExportError(f"the run folder {os.fspath(run)!r} has no {zip_path.name}{hint}")
    return zip_path, params[0]


def _last_evaluation(run: Path) -> tuple[float, float, int] | None:
    path = run / "evaluations.npz"
    if not path.is_file():
        return None
    with np.load(path) as data:  # allow_pickle stays False: arrays only
        results = data["results"]
    if results.ndim != 2 or not len(results):
        return None
    return float(results[-1].mean()), float(results[-1].std()), int(results.shape[1])


def export_run(
    source: str | os.PathLike,
    folder: str | os.PathLike,
    *,
    algo: str | type[ObjectiveSAC] | None = None,
    load_best: bool = False,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    vec_normalize_path: str | os.PathLike | None = None,
    trust: bool = False,
    **export_kwargs: Any,
) -> Path:
    """Export a model you trained: an rl_zoo3 run folder (``sb3-dbc train``'s ``logs/<algo>/<env>_<id>``) or a model
    zip. Loading the zip (and the run's ``vecnormalize.pkl``) unpickles them: use it on your own files only. Each is
    first read with :func:`~sb3_dbc.sharing.inspect_zip` (nothing unpickled) and refused, before anything is loaded,
    if its pickles name an import that zips of SB3 and sb3-dbc do not hold (or cannot be read), unless ``trust``.

    From a run folder: the final model (``<env name>.zip``; ``load_best``: ``best_model.zip``), the env id and
    env kwargs of its ``args.yml`` / ``config.yml``, its ``vecnormalize.pkl`` if any, and the last evaluation of
    its ``evaluations.npz`` as the card's reported evaluation return (unless given, or ``evaluate=N`` measures one).
    ``evaluate`` and ``video`` run on the run's eval env: its id with the ``eval_env_kwargs`` its ``config.yml`` /
    ``args.yml`` record (``sb3-dbc train`` writes them when the evaluation env differs), else its env kwargs.

    :param source: a run folder or a ``.zip`` saved by an sb3-dbc method
    :param folder: the new folder (see :func:`export_policy`)
    :param algo: the method (a ``sb3-dbc train --algo`` name or class; ``None``: the class the zip names)
    :param load_best: export the run's ``best_model.zip`` instead of its final model
    :param env_id: the env id (overrides the run's)
    :param env_kwargs: the env kwargs (override the run's)
    :param vec_normalize_path: a ``vecnormalize.pkl`` to read the normalisation from (overrides the run's)
    :param trust: load the zip and ``.pkl`` even if their pickles name unusual imports (a lambda schedule of your
        own, for one): only for your own files
    :param export_kwargs: more :func:`export_policy` arguments (``include_objective``, ``evaluate``, ``video``,
        ``eval_env``, ``mean_return``, ``invariance``...)
    :return: the folder
    :raises UnusualImportsError: (an ExportError) the zip or ``.pkl`` names unusual imports, and ``trust`` is False
    :raises ExportError: not a run folder or model zip, no model in it, or what :func:`export_policy` refuses
    """
    trust = check_bool("trust", trust)
    source_path = Path(source)
    _check_target(folder)  # before the (slow) load
    run_env_id, run_env_kwargs, vec_path = None, None, None
    if source_path.is_dir():
        from sb3_dbc.zoo_logs import read_run_file  # noqa: PLC0415  (yaml, only for run folders)

        zip_path, params = _find_run_files(source_path, check_bool("load_best", load_best))
        args, run_config = read_run_file(params / "args.yml"), read_run_file(params / "config.yml")
        run_env_id = args.get("env")
        run_env_kwargs = run_config.get("env_kwargs") or args.get("env_kwargs") or {}
        vec_path = params / "vecnormalize.pkl" if (params / "vecnormalize.pkl").is_file() else None
        evaluation = _last_evaluation(source_path)
        measuring = export_kwargs.get("evaluate") is not None  # measured at export: the run's last one is not reported
        if evaluation is not None and export_kwargs.get("mean_return") is None and not measuring:
            export_kwargs.update(mean_return=evaluation[0], std_return=evaluation[1], n_eval_episodes=evaluation[2])
        # The run's eval env: sb3-dbc train records its env kwargs (over the training env's) when they differ.
        run_eval_kwargs = run_config.get("eval_env_kwargs") or args.get("eval_env_kwargs")
        given = export_kwargs.get("eval_env") is not None or export_kwargs.get("eval_env_kwargs") is not None
        if run_eval_kwargs and not given and (measuring or export_kwargs.get("video")):
            export_kwargs["eval_env_kwargs"] = run_eval_kwargs
    elif source_path.is_file():
        zip_path = source_path
    else:
        raise ExportError(f"{os.fspath(source)!r} is neither an rl_zoo3 run folder nor a model zip (no such file or folder)")
    data, _ = read_saved_data(zip_path)  # the JSON only
    cls = _algorithm_of(zip_path, data, algo)
    path = vec_normalize_path if vec_normalize_path is not None else vec_path
    if path is not None and not Path(path).is_file():
        raise ExportError(f"cannot read the VecNormalize statistics {os.fspath(path)!r} (no such file)")
    if not trust:  # before anything is unpickled: SB3's load runs whatever the zip's pickles name
        for file, what in ((zip_path, "the model zip"), (path, "the VecNormalize statistics")):
            inspection = inspect_zip(file) if file is not None else None
            if inspection is not None and (inspection.unusual or inspection.errors):
                raise UnusualImportsError(inspection, what)
    # buffer_size=1: no full replay buffer just to read the weights; the saved value goes into the config.
    model = cls.load(zip_path, device="cpu", buffer_size=1)
    model.buffer_size = data.get("buffer_size", model.buffer_size)
    vec_normalize = None
    if path is not None:
        try:
            with open(path, "rb") as file:
                vec_normalize = pickle.load(file)  # your own run's statistics (see the docstring)
        except (OSError, pickle.UnpicklingError, EOFError, AttributeError, ImportError) as error:
            raise ExportError(f"cannot read the VecNormalize statistics {os.fspath(path)!r} ({error})") from error
    return export_policy(
        model,
        folder,
        env_id=env_id if env_id is not None else run_env_id,
        env_kwargs=env_kwargs if env_kwargs is not None else run_env_kwargs,
        vec_normalize=vec_normalize,
        **export_kwargs,
    )
