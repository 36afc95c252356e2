"""``sb3-dbc export`` (a trained model as an exported folder), ``sb3-dbc push`` (a folder to the Hugging Face Hub)
and ``sb3-dbc enjoy --exported`` (an exported folder's returns), on :mod:`sb3_dbc.sharing`."""

from __future__ import annotations

import argparse
import json
import os
from collections.abc import Sequence
from typing import Any

from sb3_dbc.cli.commands.shared import (
    PROG,
    CLIError,
    _import_gym_packages,
    _register_env_ids_quietly,
    check_env_id,
)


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
