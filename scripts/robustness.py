"""How the three baselines survive a model that is wrong: payload, friction, sensor noise, delay.

    python scripts/robustness.py --out docs/robustness          # figures, table.md, results.json
    python scripts/robustness.py --quick --out /tmp/robustness

Each sweep varies one model-mismatch option of IiwaReach-v0 (the report's goals, start noise
0.02 rad) while the controllers keep the nominal Pinocchio model, over --episodes seeded episodes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import matplotlib
import numpy as np
from cli_common import add_scale_arguments, check_scale_arguments, fail, make_out_dir
from tqdm import tqdm

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import iiwa_env  # noqa: F401
from baselines import POLICIES, make_policy
from baselines.evaluate import run_episode
from baselines.parallel import run_jobs

SWEEPS = {
    "payload_mass": ("payload at the flange [kg]", [0.0, 1.0, 2.0, 3.0, 4.0, 5.0]),
    "joint_friction": ("Coulomb friction on every joint [N m]", [0.0, 0.5, 1.0, 2.0, 5.0]),
    "obs_noise_std": ("noise on observed q [rad] and dq [rad/s]", [0.0, 1e-4, 1e-3, 3e-3, 1e-2]),
    "action_delay": ("action delay [ms] (control steps at 1 kHz)", [0, 1, 2, 5, 10]),
}
QUICK_SWEEPS = {name: (label, values[:: max(len(values) // 3, 1)]) for name, (label, values) in SWEEPS.items()}


def sweep_point(option: str, value: float, name: str, episodes: int) -> dict:
    """One point of a sweep: `episodes` seeded episodes of policy `name` with `option` = `value`."""
    env = gym.make("IiwaReach-v0", init_qpos_noise=0.02, **{option: value})
    policy = make_policy(name, env)
    results = [run_episode(env, policy, seed=seed) for seed in range(episodes)]
    env.close()
    errors_mm = np.array([r.deadline_errors_m for r in results]) * 1e3
    return {
        "option": option,
        "value": value,
        "policy": name,
        "episodes": episodes,
        "success_rate": float(np.mean([r.success for r in results])),
        "max_error_mm": float(errors_mm.max()),
        "mean_error_mm": float(errors_mm.mean()),
        "torque_sq_integral": float(np.mean([r.torque_sq_integral for r in results])),
        "clipped_fraction": float(np.mean([r.clipped_fraction for r in results])),
        "peak_speed_fraction": float(np.max([r.peak_speed_fraction for r in results])),
    }


def run_sweeps(
    sweeps: dict, episodes: int, policies: list[str], workers: int = 1, ray_address: str | None = None
) -> list[dict]:
    """Every sweep point, one job each (Ray tasks with `workers` > 1 or a `ray_address`), in order."""
    jobs = [
        (option, value, name, episodes)
        for option, (_, values) in sweeps.items()
        for value in values
        for name in policies
    ]
    progress = lambda done: tqdm(done, total=len(jobs), desc="robustness", file=sys.stderr)  # noqa: E731
    return run_jobs(sweep_point, jobs, workers, ray_address, progress)


def plot(rows: list[dict], sweeps: dict, out: Path) -> list[Path]:
    paths = []
    for option, (label, _) in sweeps.items():
        fig, (ax_error, ax_success) = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
        for name in dict.fromkeys(r["policy"] for r in rows):
            mine = [r for r in rows if r["option"] == option and r["policy"] == name]
            x = [r["value"] for r in mine]
            ax_error.semilogy(x, [max(r["max_error_mm"], 1e-3) for r in mine], marker="o", label=name)
            ax_success.plot(x, [100 * r["success_rate"] for r in mine], marker="o", label=name)
        ax_error.axhline(10.0, color="grey", ls=":", label="1 cm tolerance")
        ax_error.set_ylabel("worst deadline error [mm]")
        ax_success.set_ylabel("success [%]")
        ax_success.set_xlabel(label)
        ax_error.legend(fontsize=8)
        fig.suptitle(f"robustness to {option}")
        fig.tight_layout()
        path = out / f"robustness_{option}.png"
        fig.savefig(path, dpi=90)
        plt.close(fig)
        paths.append(path)
    return paths


def markdown(rows: list[dict]) -> str:
    lines = [
        "| option | value | policy | success | worst / mean deadline error mm | ∫τ² dt N²m²s | clipped steps | "
        "peak speed / limit |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['option']} | {r['value']:g} | {r['policy']} | {100 * r['success_rate']:.0f} % | "
            f"{r['max_error_mm']:.2f} / {r['mean_error_mm']:.2f} | {r['torque_sq_integral']:.0f} | "
            f"{100 * r['clipped_fraction']:.1f} % | {r['peak_speed_fraction']:.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=3, help="seeded episodes per point")
    parser.add_argument("--policies", nargs="+", default=list(POLICIES))
    parser.add_argument("--quick", action="store_true", help="three points per sweep, one episode")
    parser.add_argument("--out", default="results/robustness")
    add_scale_arguments(parser)
    args = parser.parse_args(argv)
    check_scale_arguments(args, "robustness.py")
    unknown = [p for p in args.policies if p not in POLICIES]
    if unknown:
        fail("robustness.py", f"unknown policy {unknown[0]!r}; known policies: {', '.join(POLICIES)}")
    if args.episodes < 1:
        fail("robustness.py", "--episodes must be >= 1")
    sweeps = QUICK_SWEEPS if args.quick else SWEEPS
    episodes = 1 if args.quick else args.episodes
    out = make_out_dir(args.out, "robustness.py")
    start = time.perf_counter()
    rows = run_sweeps(sweeps, episodes, args.policies, args.workers, args.ray_address)
    wall_s = time.perf_counter() - start
    n_episodes = sum(r["episodes"] for r in rows)
    table = markdown(rows)
    print(table)
    (out / "table.md").write_text(table + "\n")
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    plot(rows, sweeps, out)
    print(f"{n_episodes} episodes in {wall_s:.1f} s ({n_episodes / wall_s:.2f} episodes/s, workers {args.workers})")
    print(f"wrote {out}/table.md, results.json and {len(sweeps)} figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
