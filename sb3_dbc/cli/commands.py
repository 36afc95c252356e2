"""The ``sb3-dbc`` commands that go through rl_zoo3 (``train``, ``enjoy``), ``plot``, ``envs``, ``export`` (with
``enjoy --exported``) and ``push``, and what they share (the program name, the error type of bad input, the shipped
configs)."""

from __future__ import annotations

import argparse
import contextlib
import difflib
import importlib
import importlib.util
import io
import json
import os
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import yaml

PROG = "sb3-dbc"
#: Algorithm used when ``--algo`` is not given (rl_zoo3's own default is ppo).
DEFAULT_ALGO = "dbcsac"
#: Configs shipped in the repository (next to the package in a source checkout / editable install).
CONFIG_DIR = Path(__file__).resolve().parents[2] / "zoo_configs"


class CLIError(ValueError):
    """Bad command-line input: printed as ``sb3-dbc <command>: error: <message>``, exit code 2."""


# ----------------------------------------------------------------------------------------------------------------
# Checks shared by train and enjoy
# ----------------------------------------------------------------------------------------------------------------


def check_algo(algo: str) -> None:
    """:raises CLIError: if ``algo`` is not in rl_zoo3's ``ALGOS`` (the message lists the known ones)."""
    from rl_zoo3.utils import ALGOS

    if algo not in ALGOS:
        raise CLIError(f"unknown algorithm {algo!r}; known algorithms: {', '.join(sorted(ALGOS))}")


def check_env_id(env_id: str) -> None:
    """:raises CLIError: if ``env_id`` is not registered with Gymnasium (the message suggests close ids)."""
    import gymnasium as gym

    if env_id in gym.registry:
        return
    from sb3_dbc.envs.registration import DISTRACTOR_ID_KWARGS
    from sb3_dbc.zoo import base_env_ids

    close = difflib.get_close_matches(env_id, list(gym.registry), n=3, cutoff=0.6)
    examples = [name for name in base_env_ids() if any(key in name for key in ("cheetah-run", "walker-walk"))]
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    variants = ", ".join(f"'-{infix}-v0'" for infix in DISTRACTOR_ID_KWARGS)
    raise CLIError(
        f"environment id {env_id!r} is not registered with Gymnasium{hint}. sb3_dbc registers "
        f"'sb3_dbc/<domain>-<task>-v0' for every dm-control task, plus the variants {variants} (a distractor kind "
        f"or a difficulty preset; e.g. {', '.join(examples)}); `{PROG} envs` lists them all. Ids from another "
        "package need --gym-packages <module>."
    )


def load_yaml(path: Path) -> Any:
    try:
        with open(path) as file:
            return yaml.safe_load(file)
    except yaml.YAMLError as error:
        raise CLIError(f"config file {path} is not valid YAML: {error}") from error


def resolve_config(algo: str, conf: str | None) -> tuple[str, bool]:
    """
    Find the hyperparameter file ``train`` will read.

    :param algo: algorithm name.
    :param conf: the ``-conf`` value, or ``None``.
    :return: the path or module name, and whether it has to be added to rl_zoo3's arguments (no ``-conf`` given:
        rl_zoo3's packaged ``hyperparams/<algo>.yml`` if it exists, else this repository's
        ``zoo_configs/<algo>.yml``).
    :raises CLIError: if the file does not exist.
    """
    if conf is None:
        import rl_zoo3

        packaged = Path(rl_zoo3.__file__).parent / "hyperparams" / f"{algo}.yml"
        if packaged.is_file():
            return str(packaged), False
        ours = CONFIG_DIR / f"{algo}.yml"
        if ours.is_file():
            return str(ours), True
        raise CLIError(f"no hyperparameter file for {algo!r}: pass one with -conf (e.g. -conf zoo_configs/{algo}.yml)")
    if conf.endswith((".yml", ".yaml", ".py")):
        if not Path(conf).is_file():
            raise CLIError(f"config file {conf} does not exist (resolved to {Path(conf).resolve()})")
    elif importlib.util.find_spec(conf.split(".")[0]) is None:
        raise CLIError(f"config {conf!r} is neither a .yml/.yaml/.py file nor an importable Python module")
    return conf, False


def check_config_entry(conf: str, env_id: str) -> None:
    """
    Check that a YAML config has an entry for ``env_id`` (or rl_zoo3's ``default`` fallback) and that the entry's
    ``env_kwargs`` / ``eval_env_kwargs`` are mappings. Python configs are left to rl_zoo3.

    :raises CLIError: naming the env and listing the file's entries.
    """
    if not conf.endswith((".yml", ".yaml")):
        return
    content = load_yaml(Path(conf))
    if not isinstance(content, dict):
        raise CLIError(f"config file {conf} must map env ids to hyperparameters, got {type(content).__name__}")
    entry = content.get(env_id, content.get("default"))
    if entry is None:
        keys = sorted(map(str, content))
        shown = ", ".join(keys[:25]) + (f", ... ({len(keys)} in all)" if len(keys) > 25 else "")
        raise CLIError(f"config file {conf} has no entry for env {env_id!r} (and no 'default' entry); its entries: {shown}")
    if not isinstance(entry, dict):
        raise CLIError(f"entry {env_id!r} of {conf} must be a mapping of hyperparameters, got {entry!r}")
    for key in ("env_kwargs", "eval_env_kwargs"):
        if entry.get(key) is not None and not isinstance(entry[key], dict):
            raise CLIError(f"{key} of entry {env_id!r} in {conf} must be a mapping, got {entry[key]!r}")


def _import_gym_packages(packages: Sequence[str]) -> None:
    for package in packages:
        try:
            importlib.import_module(package)
        except ImportError as error:
            raise CLIError(f"--gym-packages: cannot import {package!r}: {error}") from error


def _peek(argv: Sequence[str], *options: tuple[tuple[str, ...], dict[str, Any]]) -> argparse.Namespace:
    # Read the few flags we check without consuming anything: rl_zoo3 parses the full list afterwards.
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    for flags, kwargs in options:
        parser.add_argument(*flags, **kwargs)
    known, _ = parser.parse_known_args(list(argv))
    return known


def _wants_help(argv: Sequence[str]) -> bool:
    return "-h" in argv or "--help" in argv


@contextlib.contextmanager
def _rl_zoo3_call(prog: str, argv: Sequence[str], patches: Sequence[tuple[Any, str, Any]] = ()) -> Iterator[None]:
    # rl_zoo3's train()/enjoy() parse sys.argv; swap it (and module attributes) for the call, then restore. Their
    # --num-threads sets torch's global thread count: restore that too, for callers in the same process.
    import torch

    saved_threads = torch.get_num_threads()
    saved_argv = sys.argv
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    sys.argv = [prog, *argv]
    for owner, name, value in patches:
        setattr(owner, name, value)
    try:
        yield
    finally:
        sys.argv = saved_argv
        torch.set_num_threads(saved_threads)
        for owner, name, value in saved:
            setattr(owner, name, value)


#: How ``--env-kwargs``, ``--eval-env-kwargs`` and ``-params`` values are written, for the error messages.
KEY_VALUE_FORM = (
    "name:value, the value a Python expression: image_size:32, render_quality:\"'fast'\" (a string in quotes inside "
    'the shell\'s quotes), task_kwargs:"dict(time_limit=2)"'
)


def _key_value_error(option: str, item: str, error: BaseException | None = None) -> str:
    """The one-line message for a ``name:value`` item of ``option`` that rl_zoo3 cannot read.

    :param option: the flag as given (``--env-kwargs``, ``-params``, ...)
    :param item: the item as given
    :param error: what evaluating its value raised (``None``: the item is not ``name:value`` at all)
    """
    key, _, value = item.partition(":")
    if error is None:
        name, equals, rest = item.partition("=")
        hint = f" (did you mean {name}:{rest}?)" if equals and name.isidentifier() else ""
        return f"{option} {item!r} is not name:value{hint}; accepted: {KEY_VALUE_FORM}"
    if isinstance(error, NameError) and value.isidentifier():  # an unquoted string
        return (
            f"{option} {item!r}: {value} is not a Python value ({error}); a string needs quotes inside the shell's "
            f"quotes: {key}:\"'{value}'\""
        )
    what = f"{type(error).__name__}: {error}"
    return f"{option} {item!r}: the value {value!r} is not a Python expression ({what}); accepted: {KEY_VALUE_FORM}"


def _checked_store_dict(store_dict: type) -> type:
    """rl_zoo3's ``StoreDict`` argparse action (``name:value`` items, each value evaluated as Python), with a
    :class:`CLIError` naming the item instead of a ``NameError`` / ``SyntaxError`` traceback.

    :param store_dict: ``rl_zoo3.utils.StoreDict`` (rl_zoo3 is imported only by the commands that use it)
    """

    class CheckedStoreDict(store_dict):  # type: ignore[misc, valid-type]
        def __call__(
            self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any, option_string: str | None = None
        ) -> None:
            option = option_string or self.dest
            parsed: dict[str, Any] = {}
            for item in values:
                key, colon, _ = item.partition(":")
                if not colon or not key.isidentifier():
                    raise CLIError(_key_value_error(option, item))
                try:  # rl_zoo3's own parsing of the one item: the values are what rl_zoo3 would make of them
                    super().__call__(parser, namespace, [item], option_string)
                except Exception as error:  # evaluating the user's expression can raise anything
                    raise CLIError(_key_value_error(option, item, error)) from error
                parsed.update(getattr(namespace, self.dest))
            setattr(namespace, self.dest, parsed)

    return CheckedStoreDict


def _check_n_timesteps(argv: Sequence[str]) -> None:
    """:raises CLIError: if ``-n`` / ``--n-timesteps`` is given and is not an integer >= 1 (rl_zoo3 silently runs
    the config's ``n_timesteps`` for any value <= 0)."""
    value = _peek(argv, (("-n", "--n-timesteps"), {"dest": "n_timesteps", "default": None})).n_timesteps
    if value is None:
        return
    try:
        number = int(value)
    except ValueError:
        number = None
    if number is None or number < 1:
        raise CLIError(
            f"-n / --n-timesteps must be an integer >= 1 (agent steps; leave it out for the config's n_timesteps), "
            f"got {value!r}"
        )


def _warn_if_device_missing(algo: str, device: str) -> None:
    """Warn (once) when ``--device`` names CUDA and there is none: SB3's algorithms then train on the CPU without a
    word. The package's methods warn themselves, when the model is built."""
    from rl_zoo3.utils import ALGOS

    from sb3_dbc.common.devices import resolve_device
    from sb3_dbc.objective_sac import ObjectiveSAC

    algo_class = ALGOS[algo]
    if not (isinstance(algo_class, type) and issubclass(algo_class, ObjectiveSAC)):
        resolve_device(device)


def _register() -> None:
    from sb3_dbc.common.extras import install_hint

    try:
        from sb3_dbc.zoo import register_zoo
    except ImportError as error:  # rl_zoo3 / optuna are the optional "zoo" extra
        raise CLIError(f"{install_hint('the zoo commands', 'rl_zoo3 and optuna', 'zoo')}: {error}") from error
    register_zoo()


# ----------------------------------------------------------------------------------------------------------------
# Commands
# ----------------------------------------------------------------------------------------------------------------


def _check_algo_and_env(known: argparse.Namespace, argv: list[str]) -> str:
    """Import ``--gym-packages``, default ``--algo`` (added to ``argv``) and check it and ``--env``; return the algo."""
    _import_gym_packages(known.gym_packages)
    if known.algo is None:
        argv += ["--algo", DEFAULT_ALGO]
    algo = known.algo or DEFAULT_ALGO
    check_algo(algo)
    if known.env is None:
        raise CLIError("--env is required, e.g. --env sb3_dbc/cheetah-run-v0")
    check_env_id(known.env)
    return algo


#: ``sb3-dbc train``'s own flags, printed before rl_zoo3's help.
CHECKPOINT_HELP = f"""{PROG} train adds to rl_zoo3's flags:
  --checkpoint-freq N   write a resumable checkpoint (model with optimizers, replay buffer, random states,
                        VecNormalize statistics) every N agent steps into <run folder>/checkpoints/step_<step>,
                        and one at the last step of a run that reaches its n_timesteps
  --keep-checkpoints K  keep the K newest complete checkpoints (default 2; 0 keeps all)
  --resume RUN_FOLDER   continue a killed run from its newest complete checkpoint to its n_timesteps, in the same
                        folder (flags given with it are added after the original command's, e.g. --device cuda);
                        a run that already finished is left as it is
"""
_CHECKPOINT_FLAGS = ("--checkpoint-freq", "--keep-checkpoints", "--resume")


def _without_checkpoint_flags(argv: list[str]) -> list[str]:
    kept, skip = [], False
    for arg in argv:
        if skip:
            skip = False
        elif arg in _CHECKPOINT_FLAGS:
            skip = True
        elif not arg.startswith(tuple(f"{flag}=" for flag in _CHECKPOINT_FLAGS)):
            kept.append(arg)
    return kept


def _resumable_manager(argv: list[str], base: type) -> type:
    """A subclass of ``base`` (:class:`~sb3_dbc.zoo.DBCExperimentManager`) configured by ``--checkpoint-freq``,
    ``--keep-checkpoints`` and ``--resume`` (whose run's original command line replaces ``argv``)."""
    from sb3_dbc.checkpoints import CheckpointError, latest_checkpoint

    known = _peek(
        argv,
        (("--checkpoint-freq",), {"type": int, "default": 0}),
        (("--keep-checkpoints",), {"type": int, "default": 2}),
        (("--resume",), {}),
    )
    if known.checkpoint_freq < 0:
        raise CLIError(f"--checkpoint-freq must be an integer >= 0 (0: no checkpoints), got {known.checkpoint_freq}")
    if known.keep_checkpoints < 0:
        raise CLIError(f"--keep-checkpoints must be an integer >= 0 (0: keep all), got {known.keep_checkpoints}")
    settings: dict[str, Any] = {
        "checkpoint_freq": known.checkpoint_freq,
        "keep_checkpoints": known.keep_checkpoints or None,
        "command_argv": _without_checkpoint_flags(argv),
    }
    if known.resume is not None:
        run = Path(known.resume)
        if run.name == "checkpoints":
            run = run.parent
        try:
            newest = latest_checkpoint(run / "checkpoints")
        except CheckpointError as error:
            raise CLIError(f"--resume {known.resume}: {error}") from error
        import json

        manifest = json.loads((newest / "manifest.json").read_text())
        original = manifest["extra"].get("cli_argv")
        if original is None:
            raise CLIError(f"--resume {known.resume}: {newest} was not written by {PROG} train (no command line in it)")
        callback = manifest["extra"].get("callback", {})
        given = _without_checkpoint_flags(argv)
        n_timesteps = _peek(given, (("-n", "--n-timesteps"), {"dest": "n_timesteps", "default": None})).n_timesteps
        if n_timesteps is not None and n_timesteps.strip() != str(manifest["total_timesteps"]):
            raise CLIError(
                f"--resume {known.resume} -n {n_timesteps}: a resumed run continues to the n_timesteps it was started "
                f"with ({manifest['total_timesteps']}); -n cannot change it (train a new run for another total)"
            )
        from sb3_dbc.checkpoints import finished_run
        from sb3_dbc.zoo_logs import env_folder_name

        # rl_zoo3 saves the final model as <run>/<env>.zip: it tells a run of an older version that finished.
        env_id = _peek(original, (("--env",), {"default": None})).env
        final_model = run / f"{env_folder_name(env_id)}.zip" if env_id else None
        settings.update(
            checkpoint_freq=callback.get("save_freq", 0),
            keep_checkpoints=callback.get("keep_last"),
            # The original flags, then the ones given with --resume (argparse: the last one wins).
            command_argv=[*original, *given],
            resume_run=run,
            resume_manifest=manifest,
            resume_finished=finished_run(run / "checkpoints", final_model),
        )
    return type(base.__name__, (base,), settings)


def train_command(argv: Sequence[str], manager_base: type | None = None) -> int:
    """``sb3-dbc train``: validate, then run rl_zoo3's ``train()`` with :class:`~sb3_dbc.zoo.DBCExperimentManager`
    (or ``manager_base``, a subclass of it: ``sb3-dbc sweep``'s, which fixes the run folder)."""
    _register()
    import rl_zoo3.train
    from rl_zoo3.utils import StoreDict

    from sb3_dbc.zoo import DBCExperimentManager, SetupError

    argv = list(argv)
    manager = _resumable_manager(argv, manager_base or DBCExperimentManager)
    finished = getattr(manager, "resume_finished", None)
    if finished is not None and not _wants_help(argv):
        # Nothing is built or opened: rl_zoo3 would rewrite the final model, the monitor files and the evaluations.
        print(
            f"{manager.resume_run}: the run already finished at step {finished[0]} (its n_timesteps: {finished[1]}); "
            "nothing to resume, nothing changed"
        )
        return 0
    argv = list(manager.command_argv) if manager.resume_run is not None else _without_checkpoint_flags(argv)
    if _wants_help(argv):
        print(CHECKPOINT_HELP)
    else:
        known = _peek(
            argv,
            (("--algo",), {}),
            (("--env",), {}),
            (("-conf", "--conf-file"), {"dest": "conf_file"}),
            (("--storage",), {}),
            (("--gym-packages",), {"nargs": "+", "default": []}),
            (("--device",), {"default": "auto"}),
        )
        algo = _check_algo_and_env(known, argv)
        _warn_if_device_missing(algo, known.device)
        conf, add_conf = resolve_config(algo, known.conf_file)
        if add_conf:
            argv += ["-conf", conf]
        check_config_entry(conf, known.env)
        from sb3_dbc.zoo import check_storage

        try:
            check_storage(known.storage)
        except ValueError as error:
            raise CLIError(str(error)) from error
        _check_n_timesteps(argv)
    patches = [(rl_zoo3.train, "ExperimentManager", manager), (rl_zoo3.train, "StoreDict", _checked_store_dict(StoreDict))]
    with _rl_zoo3_call(f"{PROG} train", argv, patches):
        try:
            rl_zoo3.train.train()
        except SetupError as error:  # a -params / --env-kwargs value refused before any training step
            raise CLIError(str(error)) from error
    return 0


class _LoadWithoutReplayMemory:
    """Stand-in for an ``ALGOS`` entry in ``enjoy``: ``load()`` with a one-transition replay buffer.

    rl_zoo3's enjoy shrinks the buffer only for the off-policy algorithms it knows by name; a DBCSAC model
    would otherwise re-allocate its full replay buffer (1e6 transitions) just to be watched.
    """

    def __init__(self, algo_class: type) -> None:
        self.algo_class = algo_class

    def load(self, path: str, **kwargs: Any) -> Any:
        kwargs.setdefault("buffer_size", 1)
        return self.algo_class.load(path, **kwargs)


def _display_available() -> bool:
    return (
        bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")) and importlib.util.find_spec("pygame") is not None
    )


def enjoy_command(argv: Sequence[str]) -> int:
    """``sb3-dbc enjoy``: validate, then run rl_zoo3's ``enjoy()`` (trained DBCSAC models load without replay memory);
    with ``--exported FOLDER``, evaluate an exported folder instead (:func:`enjoy_exported`)."""
    if any(arg == "--exported" or arg.startswith("--exported=") for arg in argv):
        return enjoy_exported(argv)
    _register()
    import rl_zoo3.enjoy
    from rl_zoo3.utils import ALGOS, StoreDict, get_model_path

    argv = list(argv)
    algo = DEFAULT_ALGO
    if not _wants_help(argv):
        known = _peek(
            argv,
            (("--algo",), {}),
            (("--env",), {}),
            (("-f", "--folder"), {"default": "rl-trained-agents"}),
            (("--exp-id",), {"type": int, "default": 0}),
            (("--load-best",), {"action": "store_true"}),
            (("--load-checkpoint",), {"type": int}),
            (("--load-last-checkpoint",), {"action": "store_true"}),
            (("--no-render",), {"action": "store_true"}),
            (("--gym-packages",), {"nargs": "+", "default": []}),
        )
        algo = _check_algo_and_env(known, argv)
        from huggingface_sb3 import EnvironmentName

        try:
            with contextlib.redirect_stdout(io.StringIO()):  # it prints "Loading latest experiment"; enjoy will too
                get_model_path(
                    known.exp_id,
                    known.folder,
                    algo,
                    EnvironmentName(known.env),
                    known.load_best,
                    str(known.load_checkpoint) if known.load_checkpoint is not None else None,
                    known.load_last_checkpoint,
                )
        except (AssertionError, ValueError) as error:
            # rl_zoo3 downloads its own algorithms' agents from the Hugging Face hub into rl-trained-agents.
            if not ("rl-trained-agents" in known.folder and algo != DEFAULT_ALGO):
                raise CLIError(
                    f"no trained {algo} model for {known.env} under {known.folder!r} ({error}); train one with "
                    f"`{PROG} train --algo {algo} --env {known.env} -f {known.folder}` or pass -f <log folder>"
                ) from error
        if not known.no_render and not _display_available():
            raise CLIError("no display to render to (needs $DISPLAY and pygame): pass --no-render")
    # The stand-in only changes how enjoy loads the model; the registry entry is restored afterwards.
    # Every method on the ObjectiveSAC scaffold gets it: rl_zoo3 would rebuild their full replay buffer.
    from sb3_dbc.objective_sac import ObjectiveSAC

    saved = ALGOS.get(algo)
    if isinstance(saved, type) and issubclass(saved, ObjectiveSAC):
        ALGOS[algo] = _LoadWithoutReplayMemory(saved)  # type: ignore[assignment]
    try:
        with _rl_zoo3_call(f"{PROG} enjoy", argv, [(rl_zoo3.enjoy, "StoreDict", _checked_store_dict(StoreDict))]):
            rl_zoo3.enjoy.enjoy()
    finally:
        if saved is not None:
            ALGOS[algo] = saved
    return 0


def _literal_kwargs(option: str, items: Sequence[str] | None) -> dict[str, Any] | None:
    """``name:value`` items whose values are Python literals (``image_size:64``, ``distractor:'video'``) as a dict."""
    import ast

    if items is None:
        return None
    parsed: dict[str, Any] = {}
    for item in items:
        key, colon, value = item.partition(":")
        if not colon or not key.isidentifier():
            raise CLIError(
                f"{option} {item!r} is not name:value; accepted: name:value with a Python literal value (image_size:64)"
            )
        try:
            parsed[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError) as error:
            raise CLIError(
                f"{option} {item!r}: {value!r} is not a Python literal ({type(error).__name__}); a string needs quotes "
                f"inside the shell's quotes: {key}:\"'{value}'\""
            ) from error
    return parsed


def export_command(argv: Sequence[str]) -> int:
    """``sb3-dbc export RUN_OR_ZIP FOLDER``: write a trained model as an exported folder (weights, JSON, model card),
    the format to share (:func:`sb3_dbc.sharing.export_run`)."""
    parser = argparse.ArgumentParser(
        prog=f"{PROG} export",
        description="Export a model you trained as a folder others can load without running code from it: "
        "model.safetensors, config.json, a README.md model card and manifest.json (each file's sha256). Reading the "
        "run's zip and vecnormalize.pkl unpickles them: export your own runs only. A zip or .pkl whose pickles name "
        "imports that SB3 and sb3-dbc zips do not hold is refused (nothing unpickled) unless --trust is given.",
    )
    parser.add_argument("source", metavar="RUN_OR_ZIP", help="an rl_zoo3 run folder (logs/<algo>/<env>_<id>) or a model zip")
    parser.add_argument("folder", metavar="FOLDER", help="the new folder (must not exist, or be empty)")
    parser.add_argument("--algo", default=None, help="the method, if the zip does not say (dbcsac, encodersac, ...)")
    parser.add_argument("--load-best", action="store_true", help="export the run's best_model.zip, not its final model")
    parser.add_argument("--env", default=None, help="the env id it was trained on (default: the run's)")
    parser.add_argument("--env-kwargs", nargs="+", default=None, help="name:value env kwargs (default: the run's)")
    parser.add_argument("--vecnormalize", default=None, help="a vecnormalize.pkl (default: the run's, if any)")
    parser.add_argument("--no-objective", action="store_true", help="leave out the objective's networks")
    parser.add_argument(
        "--mean-return", type=float, default=None, help="a return measured elsewhere, for the card (default: the run's last)"
    )
    parser.add_argument("--std-return", type=float, default=None, help="its standard deviation")
    parser.add_argument(
        "--n-eval-episodes",
        type=int,
        default=None,
        metavar="N",
        help="evaluate the policy for N deterministic episodes: results.json and the card's model-index",
    )
    parser.add_argument("--video", action="store_true", help="record one deterministic episode as replay.mp4")
    parser.add_argument(
        "--eval-env", default=None, help="env id to evaluate / record on (default: the run's), with the run's env kwargs"
    )
    parser.add_argument("--eval-seed", type=int, default=None, help="env seed of the evaluation and the replay (default 0)")
    parser.add_argument("--invariance", type=float, default=None, help="invariance score, for the model card")
    parser.add_argument("--gym-packages", nargs="+", default=[], help="modules to import that register the env id")
    parser.add_argument(
        "--trust", action="store_true", help="load the zip / .pkl even if they name unusual imports (your own files only)"
    )
    args = parser.parse_args(list(argv))
    _import_gym_packages(args.gym_packages)
    _register_env_ids_quietly()  # the distractor settings of an sb3_dbc id come from its registration
    from sb3_dbc.sharing import UnusualImportsError, export_run

    if args.n_eval_episodes is not None and args.mean_return is not None:
        raise CLIError(
            f"--mean-return {args.mean_return} gives a return measured elsewhere, --n-eval-episodes {args.n_eval_episodes} "
            "measures one: give one of them"
        )
    if args.n_eval_episodes is not None and args.n_eval_episodes < 1:
        raise CLIError(f"--n-eval-episodes must be an integer >= 1, got {args.n_eval_episodes}")
    measure = args.n_eval_episodes is not None or args.video
    for flag, value in (("--eval-env", args.eval_env), ("--eval-seed", args.eval_seed)):
        if value is not None and not measure:
            raise CLIError(f"{flag} {value} sets the env of --n-eval-episodes N / --video: give one of them too")
    if args.eval_env is not None:
        check_env_id(args.eval_env)
    try:
        folder = export_run(
            args.source,
            args.folder,
            algo=args.algo,
            load_best=args.load_best,
            env_id=args.env,
            env_kwargs=_literal_kwargs("--env-kwargs", args.env_kwargs),
            vec_normalize_path=args.vecnormalize,
            include_objective=not args.no_objective,
            mean_return=args.mean_return,
            std_return=args.std_return,
            invariance=args.invariance,
            trust=args.trust,
            evaluate=args.n_eval_episodes,
            video=args.video,
            eval_env=args.eval_env,
            eval_seed=0 if args.eval_seed is None else args.eval_seed,
        )
    except UnusualImportsError as error:
        raise CLIError(error.message("--trust")) from error
    except (ValueError, FileNotFoundError) as error:
        raise CLIError(str(error)) from error
    print(f"Exported {args.source} to {folder}: {', '.join(sorted(path.name for path in folder.iterdir()))}")
    if args.n_eval_episodes is not None:
        results = json.loads((folder / "results.json").read_text())
        print(
            f"Evaluated over {args.n_eval_episodes} deterministic episodes: mean reward {results['mean_reward']:.2f} +/- "
            f"{results['std_reward']:.2f}"
        )
    return 0


def push_command(argv: Sequence[str]) -> int:
    """``sb3-dbc push FOLDER --repo-id ORG/NAME``: upload an exported folder, as it is, to the Hugging Face Hub
    (:func:`sb3_dbc.sharing.push_to_hub`; the ``hub`` extra)."""
    parser = argparse.ArgumentParser(
        prog=f"{PROG} push",
        description="Upload a folder written by `sb3-dbc export` to a model repo of the Hugging Face Hub, as it is, "
        "after checking every file against its manifest.json; load it back with sb3_dbc.load_policy('hf://ORG/NAME') or "
        "`sb3-dbc enjoy --exported hf://ORG/NAME`. Logs in as huggingface_hub does (`hf auth login` or HF_TOKEN).",
    )
    parser.add_argument("folder", metavar="FOLDER", help="the exported folder")
    parser.add_argument("--repo-id", required=True, metavar="ORG/NAME", help="the model repo (created if missing)")
    parser.add_argument("--private", action="store_true", help="create the repo private")
    parser.add_argument("--commit-message", default=None, help="the commit's message")
    parser.add_argument("--revision", default=None, help="the branch to commit to (default: main)")
    args = parser.parse_args(list(argv))
    from sb3_dbc.sharing import push_to_hub

    try:
        commit = push_to_hub(
            args.folder,
            args.repo_id,
            private=True if args.private else None,
            commit_message=args.commit_message,
            revision=args.revision,
        )
    except (ValueError, ImportError) as error:
        raise CLIError(str(error)) from error
    url = getattr(commit, "commit_url", None) or f"the repo {args.repo_id}"
    print(f"Pushed {args.folder} to {url}: load it with sb3_dbc.load_policy('hf://{args.repo_id}')")
    return 0


def enjoy_exported(argv: Sequence[str]) -> int:
    """``sb3-dbc enjoy --exported FOLDER``: run an exported policy for some episodes and print its returns, with no
    pickle read (:func:`sb3_dbc.sharing.evaluate_exported`); rl_zoo3's other enjoy flags do not apply."""
    parser = argparse.ArgumentParser(
        prog=f"{PROG} enjoy",
        description="Evaluate a folder written by `sb3-dbc export` / sb3_dbc.export_policy (no rendering).",
    )
    parser.add_argument(
        "--exported", required=True, metavar="FOLDER", help="the exported folder, or its hf://ORG/NAME address on the Hub"
    )
    parser.add_argument("--env", default=None, help="env id (default: the folder's), made with the folder's env kwargs")
    parser.add_argument("--env-kwargs", nargs="+", default=None, help="name:value env kwargs over the folder's")
    parser.add_argument("--n-episodes", type=int, default=5, help="episodes to run (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="env seed (default 0)")
    parser.add_argument("--stochastic", action="store_true", help="sample actions instead of the mean action")
    parser.add_argument("--device", default="cpu", help="cpu (default), cuda or auto")
    parser.add_argument("--gym-packages", nargs="+", default=[], help="modules to import that register the env id")
    args = parser.parse_args(list(argv))
    _import_gym_packages(args.gym_packages)
    _register_env_ids_quietly()
    from sb3_dbc.sharing import evaluate_exported, read_config
    from sb3_dbc.sharing.hub import local_folder

    env_kwargs = _literal_kwargs("--env-kwargs", args.env_kwargs)
    try:
        folder = local_folder(args.exported)  # an hf://ORG/NAME address: downloaded once
        env_id = args.env or read_config(folder)["env"]["id"]
        if env_id is None:
            raise CLIError(
                f"{os.path.join(args.exported, 'config.json')} names no env id (it was exported without one): pass "
                "--env ID, the id it was trained on"
            )
        check_env_id(env_id)
        # An id: made with the folder's env kwargs (image size, frame stack...), --env-kwargs over them.
        result = evaluate_exported(folder, env_id, args.n_episodes, not args.stochastic, args.seed, env_kwargs, args.device)
    except (ValueError, FileNotFoundError, ImportError) as error:
        raise CLIError(str(error)) from error
    for i, (episode_return, length) in enumerate(zip(result["returns"], result["lengths"], strict=True)):
        print(f"Episode {i + 1}: return {episode_return:.4g}, length {length}")
    print(
        f"{args.exported} on {env_id}: mean return {result['mean_return']:.4g} +- {result['std_return']:.4g} (std) "
        f"over {args.n_episodes} episodes ({'stochastic' if args.stochastic else 'deterministic'} actions)"
    )
    return 0


def _register_env_ids_quietly() -> list[str]:
    # Every sb3_dbc id (distractor variants and highway included) comes from sb3_dbc.envs.registration, without the
    # zoo extra: plotting looks default action repeats up by id, and `envs` lists them.
    from sb3_dbc.envs.registration import register_env_ids

    return register_env_ids()


def _plot_gaps(
    log_folder: Path,
    asked: Sequence[str],
    algos: Sequence[str],
    env_ids: Sequence[str],
    rows: Sequence[dict[str, Any]],
    action_repeat: int | None,
) -> list[str]:
    """What ``plot`` was asked for and has no curve of (when none of it has one, ``summarize_runs`` already refused).

    :param log_folder: the log folder.
    :param asked: the algorithms given with ``--algos`` (none: every folder, which is not a request for each).
    :param algos: the algorithms plotted for.
    :param env_ids: the ``--env`` ids.
    :param rows: the final-return rows (a ``"mean"`` row per plotted env and algorithm).
    :param action_repeat: ``--action-repeat``.
    :return: one line per env id without a panel, then per asked-for algorithm missing from some panels.
    """
    from sb3_dbc.zoo_logs import env_folder_name, find_runs

    plotted = {(row["env"], row["algo"]) for row in rows if row["row"] == "mean"}
    no_panel = [env_id for env_id in env_ids if not any((env_id, algo) in plotted for algo in algos)]
    lines = [
        f"no run of {', '.join(algos)} for {env_id} (--env) under {log_folder} has a curve: it has no panel"
        for env_id in no_panel
    ]
    for algo in asked:
        missing = [env_id for env_id in env_ids if env_id not in no_panel and (env_id, algo) not in plotted]
        if not missing:
            continue
        if not (log_folder / algo).is_dir():
            folders = sorted(path.name for path in log_folder.iterdir() if path.is_dir())
            why = f"(it has no folder {algo}; its algorithm folders: {', '.join(folders)})"
        elif any(find_runs(log_folder, algo, env_id, action_repeat) for env_id in missing):
            why = "with a curve (the skipped runs are named above)"
        else:
            why = f"(expected folders like {log_folder / algo / env_folder_name(missing[0])}_1)"
        in_panels = len(env_ids) - len(no_panel)
        left_out = "it is not in the figure" if len(missing) == in_panels else "those panels have no line for it"
        lines.append(f"no run of {algo} (--algos) for {', '.join(missing)} under {log_folder} {why}: {left_out}")
    return lines


def plot_command(argv: Sequence[str]) -> int:
    """``sb3-dbc plot``: learning curves (mean +- standard error over seeds, x in environment steps) and a CSV."""
    from sb3_dbc import plotting
    from sb3_dbc.common.stats import format_mean_sem
    from sb3_dbc.zoo_logs import CURVE_SOURCES, SkippedRunWarning

    parser = argparse.ArgumentParser(
        prog=f"{PROG} plot",
        description="Plot rl_zoo3 runs: one panel per env, one line per algorithm (mean +- 1 standard error over "
        "seeds), x in environment steps (agent steps x action repeat, read from each run's config), and write the "
        "final returns (per run and averaged) to a CSV file.",
    )
    parser.add_argument("-f", "--log-folder", default="logs", help="rl_zoo3 log folder (train -f); default: logs")
    parser.add_argument("--algos", nargs="+", default=None, help="algorithms (default: every folder in the log folder)")
    parser.add_argument("--env", nargs="+", required=True, help="env id(s), one panel each")
    parser.add_argument("-o", "--output", default="learning_curves.png", help="PNG file (default: learning_curves.png)")
    parser.add_argument("--csv", default=None, help="final-return CSV file (default: the PNG path with .csv)")
    parser.add_argument("--source", choices=CURVE_SOURCES, default="eval", help="evaluations (default) or training episodes")
    parser.add_argument("--action-repeat", type=int, default=None, help="override the action repeat of every run")
    parser.add_argument("--title", default=None, help="figure title")
    args = parser.parse_args(list(argv))

    log_folder = Path(args.log_folder)
    if not log_folder.is_dir():
        raise CLIError(f"log folder {log_folder} does not exist")
    algos = args.algos or sorted(path.name for path in log_folder.iterdir() if path.is_dir())
    if not algos:
        raise CLIError(f"log folder {log_folder} holds no algorithm folder")
    if args.action_repeat is not None and args.action_repeat < 1:
        raise CLIError(f"--action-repeat must be >= 1, got {args.action_repeat}")
    _register_env_ids_quietly()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", SkippedRunWarning)
            png, csv_path, rows = plotting.summarize_runs(
                log_folder, algos, args.env, args.output, args.csv, args.source, args.action_repeat, args.title
            )
    except (FileNotFoundError, ValueError) as error:
        raise CLIError(str(error)) from error
    # A crashed run is left out, one line each; the other runs are plotted.
    for warning in caught:
        if issubclass(warning.category, SkippedRunWarning):
            print(f"{PROG} plot: warning: {warning.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(warning.message, warning.category, warning.filename, warning.lineno)
    for line in _plot_gaps(log_folder, args.algos or [], algos, args.env, rows, args.action_repeat):
        print(f"{PROG} plot: warning: {line}", file=sys.stderr)
    for row in rows:
        if row["row"] == "mean":
            final = format_mean_sem(row["final_return"], row["sem"], separator=" +- ")
            print(
                f"{row['env']} {row['algo']}: final return {final} (sem, "
                f"{row['n_runs']} runs) at {row['env_steps']} env steps (action repeat {row['action_repeat']})"
            )
    print(f"Learning curves: {png}\nFinal returns: {csv_path}")
    return 0


def envs_command(argv: Sequence[str]) -> int:
    """``sb3-dbc envs``: print the registered ``sb3_dbc/*`` Gymnasium ids."""
    argparse.ArgumentParser(prog=f"{PROG} envs", description="List the sb3_dbc/* Gymnasium ids.").parse_args(list(argv))
    for env_id in _register_env_ids_quietly():
        print(env_id)
    return 0
