"""The full run's Markdown report: step rates, policies and IK in tables."""

from __future__ import annotations

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines.benchmarks.ik_suite import ik_markdown
from baselines.benchmarks.loops import VEC_CONTROL_HZ
from baselines.evaluation.tables import markdown_table
from iiwa_env.robots import IIWA14


def markdown(figures: dict) -> str:
    """All figures as Markdown tables."""
    lines = markdown_table(
        ["what", "steps/s", "simulated s per wall s", "physics steps / bare torque loop (measured in alternation)"],
        _rate_rows(figures),
    )
    resets = figures["env"]["reset (random goals)"]["resets_per_s"]
    lines += ["", f"`reset` with random goals: {resets:,.0f} per second.", ""]
    policy_rows = [
        [name, f"{fig['compute_us']:.0f}", f"{fig['episode_wall_s']:.2f}", f"{fig['real_time_factor']:.1f}"]
        for name, fig in figures["policies"].items()
    ]
    headers = ["policy", "compute us/step (median)", "10 s episode wall s", "real-time factor"]
    lines += [*markdown_table(headers, policy_rows), "", *ik_markdown(figures["ik"])]
    lines += ["", "Versions: " + ", ".join(f"{k} {v}" for k, v in figures["versions"].items())]
    return "\n".join(lines)


def _rate_rows(figures: dict) -> list[list[str]]:
    """The step-rate rows: the bare loops, the env at each setting, the vector envs and the peers."""
    bare, step = figures["bare"]["bare_torque_loop"], figures["bare"]["stepSimulation"]
    n = IIWA14.n_joints
    rows = [
        ["`stepSimulation` alone", f"{step:,.0f}", f"{step / 1000:.1f}", f"{step / bare:.2f}"],
        [f"bare torque loop (read {n} states, send {n} torques, step)", f"{bare:,.0f}", f"{bare / 1000:.1f}", "1.00"],
    ]
    for label, fig in figures["env"].items():
        if "steps_per_s" in fig:
            ratio = f"{fig['ratio_to_bare']:.2f} (loop {fig['paired_bare_torque_loop']:,.0f}/s)"
            rows.append(
                [f"IiwaReach-v0 `env.step`, {label}", f"{fig['steps_per_s']:,.0f}", f"{fig['sim_s_per_s']:.1f}", ratio]
            )
    for label, fig in figures["vector"].items():
        rows.append([f"{label}, {VEC_CONTROL_HZ} Hz", f"{fig['steps_per_s']:,.0f}", f"{fig['sim_s_per_s']:.1f}", ""])
    for label, fig in figures["peers"].items():
        if "error" in fig:
            rows.append([label, f"not measured: {fig['error']}", "", ""])
        else:
            name = f"{label} ({fig['control_dt_s'] * 1e3:.0f} ms per step)"
            rows.append([name, f"{fig['steps_per_s']:,.0f}", f"{fig['sim_s_per_s']:.1f}", ""])
    return rows
