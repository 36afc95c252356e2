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
import importlib.metadata
import inspect
import json
import os
import pickle
import platform
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch as th
import yaml
from safetensors.torch import save as safetensors_bytes
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.type_aliases import GymEnv
from stable_baselines3.common.vec_env import VecNormalize

from sb3_dbc.baselines import BASELINES
from sb3_dbc.common.checks import ArgumentTypeError, check_bool, check_int, check_number
from sb3_dbc.dbc import DBCSAC
from sb3_dbc.envs.distractor_registry import DistractorSpec
from sb3_dbc.envs.scene_axes import SCENE_AXIS_ARGUMENTS
from sb3_dbc.objective_sac import ObjectiveSAC
from sb3_dbc.objective_sac.saving import SAVED_CLASS_KEY, read_saved_data
from sb3_dbc.sharing.config import (
    CARD_FILE,
    CONFIG_FILE,
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_FILE,
    REPLAY_FILE,
    RESULTS_FILE,
    WEIGHTS_FILE,
    ExportError,
    allowed_classes,
    manifest_bytes,
    space_to_json,
    unique_state,
    value_to_json,
)
from sb3_dbc.sharing.inspection import UnusualImportsError, inspect_zip
from sb3_dbc.sharing.results import measure
from sb3_dbc.version import __version__

#: ``make_dmc_env``'s own arguments for the background; the other distractor settings are the fields of the specs
#: it builds.
BACKGROUND_ARGUMENTS = ("background", "floor_alpha", "background_dynamic", "difficulty")
#: ``make_dmc_env`` / ``make_highway_env`` arguments that set the distractor, shown on the model card: the
#: :class:`~sb3_dbc.envs.distractor_registry.DistractorSpec` fields (but its memory budget), the background
#: arguments and the colour and camera axes (:data:`~sb3_dbc.envs.scene_axes.SCENE_AXIS_ARGUMENTS`).
DISTRACTOR_SETTINGS = (
    *(field.name for field in fields(DistractorSpec) if field.name != "video_cache_mb"),
    *BACKGROUND_ARGUMENTS,
    *SCENE_AXIS_ARGUMENTS,
)
#: Constructor arguments that belong to the run rather than to the trained agent: ``from_exported`` takes them anew.
RUN_ARGUMENTS = (
    "self",
    "policy",
    "env",
    "policy_kwargs",
    "replay_buffer_class",
    "replay_buffer_kwargs",
    "tensorboard_log",
    "verbose",
    "seed",
    "device",
    "_init_setup_model",
)
#: Algorithm names of ``sb3-dbc train --algo``, for :func:`export_run`'s ``algo``.
ALGORITHM_NAMES: dict[str, type[ObjectiveSAC]] = {"objectivesac": ObjectiveSAC, "dbcsac": DBCSAC, **BASELINES}
_LIBRARIES = ("stable_baselines3", "torch", "gymnasium", "numpy", "safetensors")


# ----------------------------------------------------------------------------------------------------------------
# The parts of config.json
# ----------------------------------------------------------------------------------------------------------------


def _constructor_arguments(cls: type[ObjectiveSAC]) -> list[str]:
    names: list[str] = []
    for klass in cls.__mro__:
        if "__init__" in vars(klass) and hasattr(klass, "objective_class"):
            for name, parameter in inspect.signature(klass.__init__).parameters.items():
                keyword = parameter.kind in (parameter.KEYWORD_ONLY, parameter.POSITIONAL_OR_KEYWORD)
                if keyword and name not in RUN_ARGUMENTS and name not in names:
                    names.append(name)
    if cls.objective_class is not None:  # a method that names its objective refuses these two
        names = [name for name in names if name not in ("objective", "objective_kwargs")]
    return names


def _hyperparameters(model: ObjectiveSAC, classes: Mapping[str, type]) -> tuple[dict[str, Any], list[str]]:
    """The model's constructor arguments as JSON, and the names of those JSON cannot hold (a schedule function,
    action noise): ``from_exported`` warns about those unless given."""
    values: dict[str, Any] = {}
    not_exported: list[str] = []
    for name in _constructor_arguments(type(model)):
        value = getattr(model, "_stats_window_size" if name == "stats_window_size" else name, None)
        if name == "train_freq" and value is not None:
            value = (value.frequency, value.unit.value)  # SB3's TrainFreq, given as (n, "step" | "episode")
        if name == "action_noise" and value is None:
            continue
        try:
            values[name] = value_to_json(value, name, classes)
        except ExportError:
            not_exported.append(name)
    return values, not_exported


def _normalization(vec_normalize: VecNormalize | None, observation_space: gym.Space) -> dict[str, Any] | None:
    if vec_normalize is None:
        return None
    if not isinstance(vec_normalize, VecNormalize):
        raise ArgumentTypeError(f"vec_normalize must be a VecNormalize or None, got {type(vec_normalize).__name__}")
    # VecNormalize keeps observation statistics only with norm_obs; read them without its attribute forwarding.
    obs_rms = vars(vec_normalize).get("obs_rms") if vec_normalize.norm_obs else None
    if obs_rms is not None:
        # Statistics of another env would normalise the observations wrongly, and silently: refuse them here.
        given = {key: rms.mean.shape for key, rms in obs_rms.items()} if isinstance(obs_rms, dict) else obs_rms.mean.shape
        space = observation_space
        reads = {key: sub.shape for key, sub in space.spaces.items()} if isinstance(space, gym.spaces.Dict) else space.shape
        if isinstance(given, dict) and isinstance(reads, dict):
            fits = all(key in reads and reads[key] == shape for key, shape in given.items())
        else:
            fits = given == reads
        if not fits:
            raise ExportError(
                f"the VecNormalize statistics are for observations of shape {given}, the policy reads {reads}: give "
                "the statistics of the env it was trained on"
            )

    def statistics(rms: RunningMeanStd) -> dict[str, Any]:
        mean, var = np.asarray(rms.mean, dtype=np.float64), np.asarray(rms.var, dtype=np.float64)
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(var))):
            raise ExportError("the VecNormalize statistics hold NaN or infinite values: they cannot be exported")
        return {
            "shape": list(mean.shape),
            "mean": mean.reshape(-1).tolist(),
            "var": var.reshape(-1).tolist(),
            "count": float(rms.count),
        }

    obs_statistics: dict[str, Any] | None = None  # norm_obs=False: none kept
    if isinstance(obs_rms, dict):
        obs_statistics = {key: statistics(rms) for key, rms in obs_rms.items()}
    elif obs_rms is not None:
        obs_statistics = statistics(obs_rms)
    return {
        "norm_obs": bool(vec_normalize.norm_obs),
        "norm_reward": bool(vec_normalize.norm_reward),
        "norm_obs_keys": list(vec_normalize.norm_obs_keys) if vec_normalize.norm_obs_keys is not None else None,
        "clip_obs": float(vec_normalize.clip_obs),
        "clip_reward": float(vec_normalize.clip_reward),
        "gamma": float(vec_normalize.gamma),
        "epsilon": float(vec_normalize.epsilon),
        "obs_rms": obs_statistics,
        "ret_rms": statistics(vec_normalize.ret_rms),
    }


def _same(a: Any, b: Any) -> bool:
    try:
        return a is b or (type(a) is type(b) and bool(a == b))
    except (TypeError, ValueError):  # an array, a value that cannot say
        return False


def _kwargs_over_registered(spec: gym.envs.registration.EnvSpec) -> dict[str, Any]:
    """The kwargs an env spec records that its id's registration does not already give (what ``gym.make(id,
    **kwargs)`` was called with, as rl_zoo3's ``env_kwargs`` are): all of them for an id not registered here."""
    registered = gym.registry.get(spec.id)
    defaults = registered.kwargs if registered is not None and registered.entry_point == spec.entry_point else {}
    return {key: value for key, value in spec.kwargs.items() if not (key in defaults and _same(value, defaults[key]))}


def _env_section(model: ObjectiveSAC, env_id: str | None, env_kwargs: Mapping[str, Any] | None) -> dict[str, Any]:
    """The env id and keyword arguments (given, else read from the spec of the model's env: ``gym.make`` and
    :func:`~sb3_dbc.make_dmc_env` record one), the distractor settings they imply (the id's registered defaults,
    overridden by the keyword arguments) and the action repeat."""
    if env_id is None and model.env is not None:
        spec = model.env.get_attr("spec")[0]
        if spec is not None:
            env_id = spec.id
            if env_kwargs is None:
                env_kwargs = _kwargs_over_registered(spec)
    if env_id is not None and not isinstance(env_id, str):
        raise ArgumentTypeError(f"env_id must be a Gymnasium id (a str) or None, got {env_id!r}")
    if env_kwargs is not None and not isinstance(env_kwargs, Mapping):
        raise ArgumentTypeError(f"env_kwargs must be a dict or None, got {env_kwargs!r} ({type(env_kwargs).__name__})")
    env_kwargs = dict(env_kwargs or {})
    registered = dict(gym.spec(env_id).kwargs) if env_id is not None and env_id in gym.registry else {}
    merged = {**registered, **env_kwargs}
    return {
        "id": env_id,
        "kwargs": value_to_json(env_kwargs, "env_kwargs", {}),
        "distractor": value_to_json({key: merged[key] for key in DISTRACTOR_SETTINGS if key in merged}, "env_kwargs", {}),
        "action_repeat": merged.get("action_repeat"),
    }


def _finite(name: str, value: Any, minimum: float | None = None) -> float:
    number = check_number(name, value, minimum)
    if not np.isfinite(number):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return number


def _evaluation(
    mean_return: float | None, std_return: float | None, n_eval_episodes: int | None, invariance: Any
) -> dict[str, Any]:
    evaluation: dict[str, Any] = {}
    if mean_return is not None:
        evaluation["mean_return"] = _finite("mean_return", mean_return)
        evaluation["std_return"] = None if std_return is None else _finite("std_return", std_return, 0)
        evaluation["n_episodes"] = None if n_eval_episodes is None else check_int("n_eval_episodes", n_eval_episodes, 1)
    elif std_return is not None or n_eval_episodes is not None:
        raise ValueError("std_return and n_eval_episodes describe mean_return: give mean_return too")
    if isinstance(invariance, Mapping):  # what sb3_dbc.invariance_score returns
        if "score" not in invariance:
            raise ValueError(f"invariance must be a number or the dict sb3_dbc.invariance_score returns, got {invariance!r}")
        details = {key: invariance[key] for key in ("axis", "n_states", "n_backgrounds", "actions") if key in invariance}
        evaluation["invariance"] = {"score": _finite("invariance['score']", invariance["score"]), **details}
    elif invariance is not None:
        evaluation["invariance"] = {"score": _finite("invariance", invariance)}
    return value_to_json(evaluation, "evaluation", {})


def _versions() -> dict[str, str]:
    versions = {"sb3_dbc": __version__, "python": platform.python_version()}
    for name in _LIBRARIES:
        versions[name] = importlib.metadata.version(name)
    return versions


def _weights(model: ObjectiveSAC, include_objective: bool) -> tuple[dict[str, th.Tensor], dict[str, str]]:
    """The policy's tensors to store (float32 on the CPU; bfloat16 and float16 ones up-cast exactly) and the aliases."""
    tensors, aliases = unique_state(model.policy)
    stored = {}
    for name, tensor in tensors.items():
        if not include_objective and name.startswith("aux_objective."):
            continue
        if tensor.dtype == th.float64:
            raise ExportError(
                f"the policy tensor {name} is float64: an exported policy is float32 (convert the model back with "
                "model.policy.float() before exporting)"
            )
        if tensor.is_floating_point():
            tensor = tensor.float()  # exact for bfloat16 / float16 weights; predict runs in float32
        stored[name] = tensor.detach().to("cpu").contiguous().clone()
    return stored, {alias: target for alias, target in aliases.items() if target in stored}


def _training(model: ObjectiveSAC) -> dict[str, Any]:
    log_ent_coef = float(model.log_ent_coef.detach().reshape(())) if model.ent_coef_optimizer is not None else None
    return {
        "num_timesteps": int(model.num_timesteps),
        "n_updates": int(model._n_updates),
        "episodes": int(model._episode_num),
        "precision": model.precision,
        "log_ent_coef": log_ent_coef,
        "initial_burst_done": bool(model._initial_burst_done),
        "encoder_frozen": bool(model.encoder_frozen),
    }


# ----------------------------------------------------------------------------------------------------------------
# The model card
# ----------------------------------------------------------------------------------------------------------------


def _card_rows(config: Mapping[str, Any]) -> list[tuple[str, str]]:
    algorithm, env, training = config["algorithm"], config["env"], config["training"]
    evaluation, normalization = config["evaluation"], config["normalization"]
    steps = f"{training['num_timesteps']} agent steps"
    if isinstance(env["action_repeat"], int):
        steps += f" ({training['num_timesteps'] * env['action_repeat']} env steps at action repeat {env['action_repeat']})"
    steps += f", {training['n_updates']} gradient updates, {training['episodes']} episodes, precision {training['precision']}"
    returns = "not evaluated (export with `evaluate=N` / `--n-eval-episodes N` to measure it)"
    if _measured(evaluation):
        returns = (
            f"{evaluation['mean_return']:.2f} +/- {evaluation['std_return']:.2f} (std) over {evaluation['n_episodes']} "
            f"deterministic episodes of `{evaluation['env_id']}` (seed {evaluation['seed']}), measured at export on "
            f"{evaluation['eval_datetime']} (`{RESULTS_FILE}`)"
        )
    elif "mean_return" in evaluation:
        returns = f"{evaluation['mean_return']:.6g}"
        if evaluation.get("std_return") is not None:
            returns += f" +- {evaluation['std_return']:.6g} (std)"
        if evaluation.get("n_episodes") is not None:
            returns += f" over {evaluation['n_episodes']} episodes"
        returns += ", as reported when exported (not evaluated at export)"
    invariance = "not given"
    if "invariance" in evaluation:
        details = {key: value for key, value in evaluation["invariance"].items() if key != "score"}
        invariance = f"{evaluation['invariance']['score']:.6g} (lower: more invariant)" + (f", {details}" if details else "")
    norm = "none"
    if normalization is not None:
        parts = [
            part for part, on in (("observations", normalization["norm_obs"]), ("rewards", normalization["norm_reward"])) if on
        ]
        norm = f"VecNormalize of the {' and '.join(parts) or 'nothing'} (statistics in config.json)"
    versions = ", ".join(f"{name} {version}" for name, version in config["versions"].items())
    return [
        ("method", f"{algorithm['class'].rsplit('.', 1)[1]} (`{algorithm['class']}`)"),
        ("objective", f"`{config['policy']['kwargs']['aux_objective_class']['__class__']}`"),
        ("policy", f"`{config['policy']['class']}`"),
        ("environment", f"`{env['id']}`" if env["id"] else "not given"),
        ("env kwargs", f"`{json.dumps(env['kwargs'])}`" if env["kwargs"] else "none (the id's defaults)"),
        ("distractor", f"`{json.dumps(env['distractor'])}`" if env["distractor"] else "none set (the env's defaults)"),
        ("trained for", steps),
        ("evaluation return", returns),
        ("invariance score", invariance),
        ("observation normalisation", norm),
        ("library versions", versions),
    ]


def _shown(value: Any) -> Any:
    """A config value as Python writes it: tuples and the floats JSON lacks as themselves, classes by name."""
    if isinstance(value, list):
        return [_shown(item) for item in value]
    if isinstance(value, dict):
        if set(value) == {"__tuple__"}:
            return tuple(_shown(item) for item in value["__tuple__"])
        if set(value) == {"__float__"}:
            return float(value["__float__"])
        if set(value) == {"__class__"}:
            return _ClassName(value["__class__"])
        return {key: _shown(item) for key, item in value.items()}
    return value


class _ClassName(str):
    def __repr__(self) -> str:
        return str(self)


def _measured(evaluation: Mapping[str, Any]) -> bool:
    """Whether the evaluation was measured by ``export_policy(..., evaluate=N)`` (not given by the exporter)."""
    return "eval_datetime" in evaluation


def _algo_name(method_path: str) -> str:
    """The ``sb3-dbc train --algo`` name of a method (its class name in lower case for a class of your own)."""
    names = {f"{cls.__module__}.{cls.__qualname__}": name for name, cls in ALGORITHM_NAMES.items()}
    return names.get(method_path, method_path.rsplit(".", 1)[1].lower())


def _distractor_tag(distractor: Mapping[str, Any]) -> str:
    """``distractor-<kind>`` (``distractor-none``: the stock scene), or ``distractor-difficulty-<level>`` for a
    Distracting Control Suite preset."""
    if distractor.get("difficulty") is not None:
        return f"distractor-difficulty-{distractor['difficulty']}"
    return f"distractor-{distractor.get('distractor') or 'none'}"


def card_metadata(config: Mapping[str, Any]) -> dict[str, Any]:
    """The YAML metadata at the top of the model card, in the form huggingface_sb3 and rl_zoo3 give SB3 agents on the
    Hugging Face Hub: ``library_name``, ``tags`` (the env id, ``deep-reinforcement-learning``,
    ``reinforcement-learning``, ``stable-baselines3``, then ``sb3-dbc``, the method and the distractor setting), and,
    only for an evaluation measured at export, a ``model-index`` whose metric ``mean_reward`` reads
    ``"{mean:.2f} +/- {std:.2f}"``, unverified, on the dataset named by the evaluated env's id.

    :param config: the folder's ``config.json`` content
    """
    method_path, env, evaluation = config["algorithm"]["class"], config["env"], config["evaluation"]
    tags = [env["id"]] if env["id"] else []
    tags += ["deep-reinforcement-learning", "reinforcement-learning", "stable-baselines3", "sb3-dbc"]
    tags += [_algo_name(method_path), _distractor_tag(env["distractor"])]
    metadata: dict[str, Any] = {"library_name": "stable-baselines3", "tags": tags}
    if _measured(evaluation):
        metric = {
            "type": "mean_reward",
            "value": f"{evaluation['mean_return']:.2f} +/- {evaluation['std_return']:.2f}",
            "name": "mean_reward",
            "verified": False,
        }
        task = {"type": "reinforcement-learning", "name": "reinforcement-learning"}
        dataset = {"name": evaluation["env_id"], "type": evaluation["env_id"]}
        result = {"task": task, "dataset": dataset, "metrics": [metric]}
        metadata["model-index"] = [{"name": method_path.rsplit(".", 1)[1], "results": [result]}]
    return metadata


def _evaluation_lines(evaluation: Mapping[str, Any]) -> list[str]:
    if _measured(evaluation):
        lines = [
            f"Mean return **{evaluation['mean_return']:.2f} +/- {evaluation['std_return']:.2f}** (std) over "
            f"{evaluation['n_episodes']} deterministic episodes of `{evaluation['env_id']}`, env seed "
            f"{evaluation['seed']}, measured by `export_policy(..., evaluate={evaluation['n_episodes']})` when this "
            f"folder was written ({evaluation['eval_datetime']}); each episode's return is in `{CONFIG_FILE}`, the "
            f"summary in `{RESULTS_FILE}` and in this card's `model-index` (unverified).",
        ]
    else:
        lines = [
            "**Not evaluated**: this folder was exported without `evaluate=N` (`--n-eval-episodes N`), so it holds no "
            f"`{RESULTS_FILE}` and this card no `model-index`."
        ]
        if "mean_return" in evaluation:
            lines[0] += " The evaluation return above is the one the exporter reported, not measured at export."
    replay = evaluation.get("replay")
    if replay is not None:
        of_env = f" of `{replay['env_id']}`" if replay["env_id"] else ""
        lines += [
            "",
            f"`{REPLAY_FILE}`: one deterministic episode{of_env} (env seed {replay['seed']}), {replay['frames']} frames "
            f"at {replay['fps']:.4g} fps, return "
            f"{replay['return']:.2f} over {replay['length']} steps"
            f"{'' if replay['ended'] else ' (cut before the episode ended)'}; the frames the env renders.",
        ]
    return lines


def model_card(config: Mapping[str, Any], name: str) -> str:
    """The ``README.md`` of an exported folder: the Hub's metadata block (:func:`card_metadata`), what the agent was
    trained on, for how long, how well it does (when evaluated), how to load it, and its hyperparameters.

    :param config: the folder's ``config.json`` content
    :param name: the folder's name, used in the loading examples
    """
    method = config["algorithm"]["class"].rsplit(".", 1)[1]
    env_id = config["env"]["id"]
    weights = config["weights"]
    evaluation = config["evaluation"]
    n_params = sum(int(np.prod(entry["shape"])) for entry in weights["tensors"].values())
    metadata = yaml.safe_dump(card_metadata(config), sort_keys=False, default_flow_style=False, allow_unicode=True)
    lines = ["---", metadata.rstrip("\n"), "---", ""]
    lines += [f"# **{method}** Agent{f' playing **{env_id}**' if env_id else ''}", ""]
    lines += [
        f"A **{method}** agent{f' playing **{env_id}**' if env_id else ''}, trained with sb3-dbc (Deep Bisimulation "
        "for Control and its baselines on Stable-Baselines3) and exported with `sb3_dbc.export_policy` as weights and "
        "plain JSON: no pickle.",
        "",
    ]
    lines += ["| | |", "| --- | --- |", *[f"| {key} | {value} |" for key, value in _card_rows(config)], ""]
    lines += ["## Evaluation", "", *_evaluation_lines(evaluation), ""]
    lines += [
        "## Files",
        "",
        f"- `{WEIGHTS_FILE}`: {len(weights['tensors'])} tensors, {n_params} numbers (encoder, actor, critics and target "
        f"critics{', the objective' if weights['objective_included'] else ''}); sha256 `{weights['sha256']}`",
        f"- `{CONFIG_FILE}`: the classes (by name, from an allow-list), spaces, policy and env kwargs, hyperparameters, "
        "normalisation, evaluation and library versions",
        *([f"- `{RESULTS_FILE}`: the evaluation measured at export"] if _measured(evaluation) else []),
        *([f"- `{REPLAY_FILE}`: one deterministic episode"] if "replay" in evaluation else []),
        f"- `{CARD_FILE}`: this card",
        f"- `{MANIFEST_FILE}`: the size and sha256 of each file above; loading refuses a folder whose files differ",
        "",
        "## How to load",
        "",
        "Loading reads the weights and the JSON only: no pickle, and no module named in the files is imported. A model",
        "zip (`model.save()`) or a `.pkl` file is a pickle: loading one runs whatever code it holds.",
        "",
        "```python",
        "import sb3_dbc",
        "",
        f'policy = sb3_dbc.load_policy("{name}")  # a ObjectiveSACPolicy, in evaluation mode',
        "action, _ = policy.predict(observation, deterministic=True)",
        f'model = sb3_dbc.{method}.from_exported("{name}", env)  # fresh optimizers, empty replay buffer',
        "model.learn(100_000)",
        "```",
        "",
        "```bash",
        f"sb3-dbc enjoy --exported {name}{'' if env_id else ' --env <the env id>'} --n-episodes 10",
        "```",
        "",
        "From the Hugging Face Hub (`pip install 'sb3-dbc[hub]'`), the same with this repo's id: "
        '`sb3_dbc.load_policy("hf://ORG/NAME")`, `sb3-dbc enjoy --exported hf://ORG/NAME`. There is no model zip '
        "here for huggingface_sb3's `load_from_hub` (which unpickles one, behind `TRUST_REMOTE_CODE=True`).",
        "",
        "## Hyperparameters",
        "",
        *[f"- `{key}`: `{_shown(value)!r}`" for key, value in config["algorithm"]["hyperparameters"].items()],
    ]
    if config["algorithm"]["not_exported"]:
        lines += [
            "",
            f"Not exported (no JSON form; give them to `from_exported`): {', '.join(config['algorithm']['not_exported'])}",
        ]
    return "\n".join(lines) + "\n"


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
    hyperparameters, not_exported = _hyperparameters(model, classes)
    tensors, aliases = _weights(model, include_objective)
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
        "training": _training(model),
        "env": _env_section(model, env_id, env_kwargs),
        "normalization": _normalization(
            vec_normalize if vec_normalize is not None else model.get_vec_normalize_env(), policy.observation_space
        ),
        "evaluation": _evaluation(mean_return, std_return, n_eval_episodes, invariance),
        "versions": _versions(),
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
