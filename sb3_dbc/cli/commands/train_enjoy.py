"""``sb3-dbc train`` and ``sb3-dbc enjoy``: rl_zoo3's ``train()`` and ``enjoy()``, after checking the algorithm,
env id, config file and entry, the ``name:value`` flags and ``-n``; ``train``'s resumable checkpoints
(``--checkpoint-freq``, ``--keep-checkpoints``, ``--resume``)."""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import os
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from sb3_dbc.cli.commands.export_push import enjoy_exported
from sb3_dbc.cli.commands.shared import (
    DEFAULT_ALGO,
    PROG,
    CLIError,
    _import_gym_packages,
    _peek,
    _wants_help,
    check_algo,
    check_config_entry,
    check_env_id,
    resolve_config,
)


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
