"""Success against the tolerance: the fraction of episodes whose every deadline is within a threshold, over
thresholds from 0.1 mm to 5 cm, so this project's 1 cm criterion reads beside the peers' 5 cm (panda-gym,
FetchReach) and 5 cm with 0.2 rad (Isaac Lab).

For pose goals each position threshold d is paired with the angle d * `RAD_PER_M` (0.2 rad at 5 cm, the peers'
pair): an episode succeeds at d when every deadline's position error is within d and its angle within the pair.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from baselines.evaluation.episode import EpisodeResult

THRESHOLDS_M = np.geomspace(1e-4, 5e-2, 41)
"""The thresholds of a curve [m]: 0.1 mm to 5 cm, 41 geometric steps."""
PEER_POSITION_M = 0.05
PEER_ROTATION_RAD = 0.2
RAD_PER_M = PEER_ROTATION_RAD / PEER_POSITION_M
"""Angle per metre of position threshold paired along a pose curve [rad/m]: the peers' 0.2 rad at 5 cm."""


def worst_errors(results: Sequence[EpisodeResult]) -> tuple[np.ndarray, np.ndarray | None]:
    """Each episode's largest deadline position error [m] and, for pose goals, its largest angle [rad]."""
    position = np.array([max(r.deadline_errors_m) for r in results])
    if any(r.deadline_rotation_errors_rad is None for r in results):
        return position, None
    return position, np.array([max(r.deadline_rotation_errors_rad) for r in results])


def success_curve(results: Sequence[EpisodeResult], thresholds_m: Iterable[float] = THRESHOLDS_M) -> np.ndarray:
    """The fraction of `results` within each threshold (see the module docstring), one per threshold."""
    position, angle = worst_errors(results)
    rates = []
    for threshold in np.asarray(list(thresholds_m), dtype=np.float64):
        within = position <= threshold
        if angle is not None:
            within &= angle <= threshold * RAD_PER_M
        rates.append(float(np.mean(within)))
    return np.array(rates)


def peer_success(results: Sequence[EpisodeResult]) -> float:
    """The peers' criterion: every deadline within 5 cm (and 0.2 rad for pose goals)."""
    position, angle = worst_errors(results)
    within = position <= PEER_POSITION_M
    if angle is not None:
        within &= angle <= PEER_ROTATION_RAD
    return float(np.mean(within))


def curves_by_policy(results: Sequence[EpisodeResult]) -> dict[str, np.ndarray]:
    """policy name -> its `success_curve` over `THRESHOLDS_M`, in the order the policies first appear."""
    names = dict.fromkeys(r.policy for r in results)
    return {name: success_curve([r for r in results if r.policy == name]) for name in names}


def plot_curves(curves: Mapping[str, np.ndarray], path: str | Path, *, title: str, pose: bool = False) -> Path:
    """One figure: each policy's success against the threshold (log axis), with this project's 1 cm and the
    peers' 5 cm marked; returns its path."""
    fig = Figure(figsize=(7, 4.2))
    ax = fig.subplots()
    for name, rates in curves.items():
        ax.semilogx(THRESHOLDS_M * 1e3, 100 * rates, marker=".", label=name)
    ax.axvline(10.0, color="grey", ls=":", label="1 cm (this project)")
    ax.axvline(50.0, color="grey", ls="--", label="5 cm (panda-gym, FetchReach, Isaac Lab)")
    unit = f"position threshold [mm] (angle {RAD_PER_M:g} rad per m)" if pose else "position threshold [mm]"
    ax.set_xlabel(unit)
    ax.set_ylabel("episodes with every deadline within it [%]")
    ax.set_ylim(-2, 102)
    ax.legend(fontsize=7, loc="lower right")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    return path
