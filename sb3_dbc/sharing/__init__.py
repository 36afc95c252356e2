"""Sharing a trained agent without running anyone's code.

A model zip (``model.save()``) and a ``.pkl`` file (a replay buffer, ``VecNormalize`` statistics) are pickles:
loading one runs whatever code its author put in it. An exported folder is weights and plain JSON:

- :func:`export_policy` (a model) and :func:`export_run` (a run folder or zip, ``sb3-dbc export``; a zip or ``.pkl``
  naming unusual imports is refused unless trusted) write ``model.safetensors``, ``config.json``, a ``README.md``
  model card (with the Hugging Face Hub's metadata for SB3 agents), with ``evaluate=N`` a ``results.json``, with
  ``video=True`` a ``replay.mp4``, and ``manifest.json`` (every file's size and sha256);
- :func:`load_policy` rebuilds the policy (no pickle, no import of a module the folder names: its classes come from
  an allow-list; a file changed since export is refused), ``<Method>.from_exported(folder, env)`` continues
  training, :func:`evaluate_exported` runs it (``sb3-dbc enjoy --exported``); each also takes an ``hf://ORG/NAME``
  address, downloaded from the Hub first;
- :func:`push_to_hub` uploads a folder to the Hugging Face Hub (``sb3-dbc push``; the ``hub`` extra);
- :func:`inspect_zip` lists what a zip or ``.pkl`` would import, without unpickling it.
"""

from sb3_dbc.sharing.card import card_metadata, model_card
from sb3_dbc.sharing.config import ExportError, allowed_classes
from sb3_dbc.sharing.export import export_policy, export_run
from sb3_dbc.sharing.hub import HubError, push_to_hub
from sb3_dbc.sharing.inspection import PickleImport, UnusualImportsError, ZipInspection, inspect_zip
from sb3_dbc.sharing.loading import evaluate_exported, exported_vec_normalize, load_policy, model_from_exported, read_config

__all__ = [
    "ExportError",
    "HubError",
    "PickleImport",
    "UnusualImportsError",
    "ZipInspection",
    "allowed_classes",
    "card_metadata",
    "evaluate_exported",
    "export_policy",
    "export_run",
    "exported_vec_normalize",
    "inspect_zip",
    "load_policy",
    "model_card",
    "model_from_exported",
    "push_to_hub",
    "read_config",
]
