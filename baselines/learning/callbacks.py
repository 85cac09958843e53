"""Training helpers that need stable-baselines3 (imported by scripts/train.py only)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EvalCallback

from baselines.learning.run_folder import VECNORMALIZE_NAME, RunFolder


class DeadlineEvalCallback(EvalCallback):
    """SB3's EvalCallback (with `n_goals`, the goals per episode) that also logs each evaluation's
    wall minutes since training started, success rate and mean end-effector error at every deadline [m]
    to the eval/deadline_log.csv of `run` (a `RunFolder`)
    (read by scripts/learning_curve.py), and saves the VecNormalize statistics next to each new best
    model (`best/vecnormalize.pkl`), without which a model trained on normalised observations
    cannot be scored."""

    def __init__(self, *args: Any, run: RunFolder, n_goals: int, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.run = run
        self.n_goals = int(n_goals)
        self._deadline_errors: list[np.ndarray] = []
        self._start = time.perf_counter()

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self._start = time.perf_counter()

    def _log_success_callback(self, locals_: dict[str, Any], globals_: dict[str, Any]) -> None:
        super()._log_success_callback(locals_, globals_)
        info = locals_["info"]
        if locals_["done"] and "deadline_errors" in info and info.get("is_success") is not None:
            self._deadline_errors.append(np.asarray(info["deadline_errors"], dtype=np.float64))

    def _on_step(self) -> bool:
        evaluating = self.eval_freq > 0 and self.n_calls % self.eval_freq == 0
        if evaluating:
            self._deadline_errors = []
        best_before = self.best_mean_reward
        keep_going = super()._on_step()
        if evaluating:
            self._write_row()
        if self.best_mean_reward > best_before and self.best_model_save_path:  # a new best model was saved
            vec_normalize = self.model.get_vec_normalize_env()
            if vec_normalize is not None:
                vec_normalize.save(str(Path(self.best_model_save_path) / VECNORMALIZE_NAME))
        return keep_going

    def _write_row(self) -> None:
        errors = np.array(self._deadline_errors) if self._deadline_errors else np.full((1, self.n_goals), np.nan)
        success = float(np.mean(self._is_success_buffer)) if self._is_success_buffer else float("nan")
        self.run.append_evaluation(
            env_steps=self.num_timesteps,
            wall_minutes=(time.perf_counter() - self._start) / 60.0,
            success_rate=success,
            deadline_errors_m=np.mean(errors, axis=0),
        )


class WallTimeLimit(BaseCallback):
    """Stops training once `limit_s` seconds of wall time have passed since training started."""

    def __init__(self, limit_s: float) -> None:
        super().__init__()
        self.limit_s = float(limit_s)
        self._start = 0.0

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        return time.perf_counter() - self._start < self.limit_s
