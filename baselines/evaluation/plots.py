"""The report's figures, drawn headless: desired vs actual joint and end-effector motion.

Figures are made with `matplotlib.figure.Figure` directly, which needs no display and leaves the
caller's pyplot backend alone (nothing is switched at import time).
"""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from baselines.evaluation.scoring import EpisodeTrace


def _panels(trace: EpisodeTrace, actual, desired, labels: list[str], unit: str, title: str, path: Path) -> Path:
    n = actual.shape[1]
    fig = Figure(figsize=(8, 1.6 * n + 1))
    axes = fig.subplots(n, 1, sharex=True, squeeze=False)
    for i, ax in enumerate(axes[:, 0]):
        ax.plot(trace.t_s, actual[:, i], label="actual", color="tab:blue")
        if desired is not None:
            ax.plot(trace.t_s, desired[:, i], "--", label="desired", color="tab:orange")
        for deadline in trace.deadlines_s:
            ax.axvline(deadline, color="grey", lw=0.8, ls=":")
        ax.set_ylabel(f"{labels[i]} [{unit}]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s] (dotted: deadlines)")
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    return path


def plot_episode(trace: EpisodeTrace, out_dir: str | Path, name: str) -> list[Path]:
    """Write the four figures of one episode as PNG files; returns their paths.

    `<name>_joint_positions.png`, `<name>_joint_velocities.png`, `<name>_ee_positions.png`,
    `<name>_ee_velocities.png`, and for pose goals `<name>_rotation_error.png` (the angle to the active
    goal's orientation, log scale). Desired curves appear where the policy has a reference (joint
    references for joint_pd_ik, end-effector references for all three baselines).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    joints = [f"q{i + 1}" for i in range(trace.q.shape[1])]
    axes = ["x", "y", "z"]
    rotation = [] if trace.rotation_error_rad is None else [_rotation_panel(trace, name, out)]
    return [
        *rotation,
        _panels(
            trace, trace.q, trace.q_des, joints, "rad", f"{name}: joint positions", out / f"{name}_joint_positions.png"
        ),
        _panels(
            trace,
            trace.dq,
            trace.dq_des,
            [f"d{j}" for j in joints],
            "rad/s",
            f"{name}: joint velocities",
            out / f"{name}_joint_velocities.png",
        ),
        _panels(
            trace,
            trace.p_world_ee,
            trace.p_des,
            axes,
            "m",
            f"{name}: end-effector position",
            out / f"{name}_ee_positions.png",
        ),
        _panels(
            trace,
            trace.v_world_ee,
            trace.v_des,
            [f"v{a}" for a in axes],
            "m/s",
            f"{name}: end-effector velocity",
            out / f"{name}_ee_velocities.png",
        ),
    ]


def _rotation_panel(trace: EpisodeTrace, name: str, out: Path) -> Path:
    """The angle [rad] between the end-effector frame and the active goal's orientation over the episode."""
    fig = Figure(figsize=(8, 2.6))
    ax = fig.subplots()
    ax.semilogy(trace.t_s, trace.rotation_error_rad, color="tab:blue")
    for deadline in trace.deadlines_s:
        ax.axvline(deadline, color="grey", lw=0.8, ls=":")
    ax.set_ylabel("angle to goal [rad]")
    ax.set_xlabel("time [s] (dotted: deadlines)")
    fig.suptitle(f"{name}: orientation error")
    fig.tight_layout()
    path = out / f"{name}_rotation_error.png"
    fig.savefig(path, dpi=90)
    return path
