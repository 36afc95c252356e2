"""What a run resumed by ``sb3-dbc train --resume`` needs around rl_zoo3: its counters kept, its monitor files cut."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

__all__ = ["ContinuedRun", "trim_monitor_files"]


class ContinuedRun:
    """Stands in for a resumed model in rl_zoo3's ``learn``: ``learn`` continues the run's counters
    (``reset_num_timesteps=False``); every other attribute is the model's."""

    def __init__(self, model: Any) -> None:
        """:param model: the model loaded from the checkpoint."""
        self._model = model

    def learn(self, total_timesteps: int, **kwargs: Any) -> Any:
        """
        The model's ``learn``, continuing its counters.

        :param total_timesteps: the steps left to the run's total
        :param kwargs: rl_zoo3's other ``learn`` arguments (callbacks, log interval)
        :return: the model
        """
        return self._model.learn(total_timesteps, reset_num_timesteps=False, **kwargs)

    def __getattr__(self, name: str) -> Any:
        if name == "_model":  # not set yet (a copy being made): no endless lookup
            raise AttributeError(name)
        return getattr(self._model, name)


def trim_monitor_files(folder: Path, steps_per_env: int) -> None:
    """Cut each ``*.monitor.csv`` of a resumed run after its last episode that ended by the checkpoint's step.

    The killed run's later episodes are redone by the resumed run; the original file is kept beside it as
    ``<name>.before-resume-<step>``.
    """
    for path in sorted(folder.glob("*.monitor.csv")):
        lines = path.read_text().splitlines(keepends=True)
        if len(lines) < 2:
            continue
        header, rows = lines[:2], lines[2:]
        columns = header[1].strip().split(",")
        length = columns.index("l") if "l" in columns else None
        if length is None:
            continue
        kept, total = [], 0
        for row in rows:
            total += int(float(row.split(",")[length]))
            if total > steps_per_env:
                break
            kept.append(row)
        if len(kept) < len(rows):
            shutil.copy(path, path.with_name(f"{path.name}.before-resume-{steps_per_env}"))
            path.write_text("".join(header + kept))
