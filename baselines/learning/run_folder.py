"""The run folder of a training or DAgger run: the one writer and the one reader of its files.

    <run>/model.zip            the SB3 model
    <run>/vecnormalize.pkl     the VecNormalize statistics (runs trained on normalised observations)
    <run>/config.json          how the run was made: algorithm, env id and keywords, the training env's
                               interface (control rate, actuation, observation layout), seed, wall time
    <run>/eval/deadline_log.csv one row per evaluation: env steps, wall minutes, success rate and the
                               mean end-effector error at each deadline [m]
    <run>/checkpoints/rl_model_<n>_steps.zip (and rl_model_vecnormalize_<n>_steps.pkl beside it)
    <run>/best/best_model.zip  SB3's EvalCallback's best model (and vecnormalize.pkl beside it)
    <run>/dagger_state.npz     a DAgger run after its last finished round: data, actor, normaliser,
                               random state (what scripts/clone.py --resume continues from)

No SB3 here: the folder's layout and its files, for the scripts, the agents and the callbacks alike.
"""

from __future__ import annotations

import csv
import importlib.resources
import json
from pathlib import Path
from typing import Any

import numpy as np

CONFIG_NAME = "config.json"
VECNORMALIZE_NAME = "vecnormalize.pkl"
MODEL_NAME = "model.zip"
DEADLINE_LOG = Path("eval") / "deadline_log.csv"
CHECKPOINT_PREFIX = "rl_model_"  # SB3 CheckpointCallback's naming: rl_model_<n>_steps.zip
BEST_MODEL_NAME = "best_model.zip"  # what SB3's EvalCallback saves in best_model_save_path
DAGGER_STATE_NAME = "dagger_state.npz"


class RunFolder:
    """The files of one run under `path` (see the module docstring)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    @property
    def config_path(self) -> Path:
        return self.path / CONFIG_NAME

    @property
    def model_path(self) -> Path:
        return self.path / MODEL_NAME

    @property
    def stats_path(self) -> Path:
        return self.path / VECNORMALIZE_NAME

    @property
    def deadline_log_path(self) -> Path:
        return self.path / DEADLINE_LOG

    @property
    def dagger_state_path(self) -> Path:
        return self.path / DAGGER_STATE_NAME

    def write_config(self, config: dict[str, Any]) -> None:
        """config.json, written whole (a run writes it before training and again at the end)."""
        self.path.mkdir(parents=True, exist_ok=True)
        self.config_path.write_text(json.dumps(config, indent=1))

    def read_config(self) -> dict[str, Any]:
        """config.json as a dict ({} when the run has none)."""
        return json.loads(self.config_path.read_text()) if self.config_path.is_file() else {}

    def append_evaluation(
        self, *, env_steps: int, wall_minutes: float, success_rate: float, deadline_errors_m: np.ndarray
    ) -> None:
        """One row of eval/deadline_log.csv (its header first, in a new log)."""
        path = self.deadline_log_path
        path.parent.mkdir(parents=True, exist_ok=True)
        errors = np.asarray(deadline_errors_m, dtype=np.float64).tolist()
        new = not path.is_file()
        with path.open("a", newline="") as handle:
            writer = csv.writer(handle)
            if new:
                writer.writerow(
                    ["timesteps", "wall_minutes", "success_rate", *[f"goal{i + 1}_error_m" for i in range(len(errors))]]
                )
            writer.writerow([env_steps, wall_minutes, success_rate, *errors])

    def keep_evaluations(self, n_rows: int) -> None:
        """Cut eval/deadline_log.csv to its first `n_rows` rows (a resumed run drops the rows of a round
        it will run again)."""
        path = self.deadline_log_path
        if path.is_file():
            lines = path.read_text().splitlines(keepends=True)
            path.write_text("".join(lines[: 1 + n_rows]))

    def read_evaluations(self) -> dict[str, np.ndarray]:
        """eval/deadline_log.csv as columns; FileNotFoundError or ValueError saying what is missing."""
        path = self.deadline_log_path
        if not path.is_file():
            raise FileNotFoundError(f"no {path}: is {self.path} a scripts/train.py or scripts/clone.py output folder?")
        with path.open() as handle:
            rows = list(csv.DictReader(handle))
        if not rows:
            raise ValueError(f"{path} has no evaluations yet")
        return {key: np.array([float(r[key]) for r in rows]) for key in rows[0]}

    @classmethod
    def of_model(cls, model_path: str | Path) -> RunFolder:
        """The run a model file belongs to: its folder, or the folder above for a checkpoint
        (checkpoints/rl_model_<n>_steps.zip) and SB3's best model (best/best_model.zip)."""
        folder = Path(model_path).parent
        return cls(next((f for f in (folder, folder.parent) if (f / CONFIG_NAME).is_file()), folder))


def stats_path_for(model_path: str | Path) -> Path:
    """Where the VecNormalize statistics of a model file are: a checkpoint's
    rl_model_vecnormalize_<n>_steps.pkl beside it, or vecnormalize.pkl in the model's folder."""
    model_path = Path(model_path)
    if model_path.name.startswith(CHECKPOINT_PREFIX):
        stats_name = model_path.name.replace(CHECKPOINT_PREFIX, CHECKPOINT_PREFIX + "vecnormalize_", 1)
        return model_path.with_name(stats_name).with_suffix(".pkl")
    return model_path.parent / VECNORMALIZE_NAME


SHIPPED_PACKAGE = "iiwa_reach_models"
"""The package the shipped agents install as (the repository's models/ folder)."""


def _shipped_root() -> Path:
    try:
        return Path(str(importlib.resources.files(SHIPPED_PACKAGE)))
    except ModuleNotFoundError:  # an install older than the shipped package, or a bare source tree
        raise FileNotFoundError(f"the shipped agents ({SHIPPED_PACKAGE}) are not installed: pip install -e .") from None


def shipped_agents() -> list[str]:
    """The names of the agents shipped with the package (folders of `SHIPPED_PACKAGE` with a model)."""
    return sorted(entry.name for entry in _shipped_root().iterdir() if (entry / MODEL_NAME).is_file())


def resolve_run(path_or_name: str | Path) -> Path:
    """A run's folder or model file as given, or, where no such path exists, the shipped agent of that name."""
    path = Path(path_or_name)
    if path.exists() or path.parent != Path("."):
        return path
    shipped = _shipped_root() / path.name
    if not (shipped / MODEL_NAME).is_file():
        raise FileNotFoundError(
            f"no run folder or model at {path_or_name!r}, and no shipped agent of that name (shipped: "
            f"{', '.join(shipped_agents())})"
        )
    return shipped
