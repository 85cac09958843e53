"""How the baselines, as the report wrote them and robust, survive a model that is wrong.

    python scripts/robustness.py --episodes 20 --combined-episodes 60 --workers 2 --out docs/robustness
    python scripts/robustness.py --quick --out /tmp/robustness
    python scripts/robustness.py --policies --model iiwa14-reach-random --sweeps --combined-episodes 40 --out /tmp/a

Each sweep varies one thing the controllers' Pinocchio model does not know (payload, friction, sensor
noise, loop delay) or the control rate, over --episodes seeded random-goal episodes of IiwaReach-v0
(seeds --seed...), for every law with and without its robust compensation; the combined sweep draws
every mismatch at each reset from a range. The delay sweeps tell the laws the delay they face
(`make_policy(..., loop_delay_s=...)`), as a user who measured the loop would. Each --model agent is
scored at every point on the same env and seeds (bound to it as scripts/evaluate.py binds it).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import matplotlib
from cli_common import (
    add_resume_argument,
    add_scale_arguments,
    check_scale_arguments,
    fail,
    interrupted,
    load_agent_or_fail,
    make_out_dir,
)

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from baselines import POLICIES
from baselines.evaluation.journal import Journal, JournalMismatchError
from baselines.evaluation.robustness import COMBINED, QUICK_SWEEPS, SWEEPS, VARIANTS, run_sweeps
from baselines.evaluation.tables import markdown_table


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


ROBUSTNESS_HEADERS = (
    "sweep",
    "value",
    "policy",
    "success",
    "clean success",
    "median / worst error mm (seed)",
    "∫τ² dt N²m²s",
    "clipped steps",
    "episodes clipping > 1 % / over speed",
    "peak speed / limit",
)


def markdown(rows: list[dict]) -> str:
    """The study's rows as one Markdown table."""
    cells = [
        [
            r["option"],
            "ranges" if r["option"] == COMBINED else _value(r["value"]),
            r["policy"],
            f"{100 * r['success_rate']:.0f} % ({r['episodes']})",
            f"{100 * r['clean_success_rate']:.0f} %",
            f"{r['median_error_mm']:.2f} / {r['max_error_mm']:.2f} ({r['worst_seed']})",
            f"{r['torque_sq_integral']:.0f}",
            f"{100 * r['clipped_fraction']:.2f} %",
            f"{r['episodes_clipping']} / {r['episodes_over_speed']}",
            f"{r['peak_speed_fraction']:.2f}",
        ]
        for r in rows
    ]
    return "\n".join(markdown_table(ROBUSTNESS_HEADERS, cells))


def _value(value: float | str) -> str:
    """A sweep point's value as the table shows it: a number in its shortest form, a name as it is."""
    return value if isinstance(value, str) else f"{value:g}"


def load_agents(paths: list[str], prog: str) -> dict:
    """name -> `bind` of each trained agent (flat observations: the study's env is made without options)."""
    agents = {}
    for path in paths:
        agent = load_agent_or_fail(path, prog)
        if agent.obs_mode != "flat":
            fail(prog, f"{agent.name}: trained with obs_mode={agent.obs_mode!r}; the study's env has flat observations")
        agents[agent.name] = agent.bind
    return agents


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=3, help="seeded random-goal episodes per point")
    parser.add_argument("--combined-episodes", type=int, default=0, help="episodes of the combined sweep (0: none)")
    parser.add_argument("--seed", type=int, default=1000, help="first seed of every point")
    parser.add_argument("--policies", nargs="*", default=list(POLICIES), help="laws to score (none: only --model)")
    parser.add_argument("--model", action="append", default=[], help="a trained agent (folder, .zip or shipped name)")
    parser.add_argument("--robust", choices=tuple(VARIANTS), default="both", help="which variants of each law")
    parser.add_argument("--quick", action="store_true", help="three points per sweep, one episode")
    parser.add_argument(
        "--sweeps",
        nargs="*",
        default=None,
        help=f"which of {', '.join(SWEEPS)} to run (default: all; none: only the combined sweep)",
    )
    parser.add_argument("--out", default="results/robustness")
    add_resume_argument(parser)
    add_scale_arguments(parser)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    prog = "robustness.py"
    check_scale_arguments(args, prog)
    unknown = [p for p in args.policies if p not in POLICIES]
    if unknown:
        fail(prog, f"unknown policy {unknown[0]!r}; known policies: {', '.join(POLICIES)}")
    if not args.policies and not args.model:
        fail(prog, "nothing to score: give --policies or --model")
    agents = load_agents(args.model, prog)
    if args.episodes < 1:
        fail(prog, "--episodes must be >= 1")
    if args.combined_episodes < 0 or args.seed < 0:
        fail(prog, "--combined-episodes and --seed must be >= 0")
    sweeps = QUICK_SWEEPS if args.quick else SWEEPS
    if args.sweeps is not None:
        unknown_sweeps = [name for name in args.sweeps if name not in SWEEPS]
        if unknown_sweeps:
            fail(prog, f"unknown sweep {unknown_sweeps[0]!r}; known sweeps: {', '.join(SWEEPS)}")
        if not args.sweeps and not args.combined_episodes:
            fail(prog, "nothing to run: give --sweeps names or --combined-episodes")
        sweeps = {name: sweeps[name] for name in args.sweeps}
    episodes = 1 if args.quick else args.episodes
    out = make_out_dir(args.out, prog)
    # A point's row depends on its key, its episode count and the first seed: the journal's header.
    header = {"episodes": episodes, "combined_episodes": args.combined_episodes, "seed": args.seed}
    try:
        journal = Journal(out / "points.jsonl", header, resume=args.resume)
    except JournalMismatchError as error:
        fail(prog, str(error))
    resumed_episodes = sum(r["episodes"] for r in journal.done.values())
    start = time.perf_counter()
    try:
        rows = run_sweeps(
            sweeps,
            episodes,
            args.policies,
            workers=args.workers,
            ray_address=args.ray_address,
            variants=VARIANTS[args.robust],
            first_seed=args.seed,
            combined_episodes=args.combined_episodes,
            done=journal.done,
            on_result=journal.record,
            agents=agents,
        )
    except KeyboardInterrupt:
        interrupted(prog, f"{journal.count_saved()} sweep points", journal.path)
    wall_s = time.perf_counter() - start
    n_episodes = sum(r["episodes"] for r in rows) - resumed_episodes
    table = markdown(rows)
    print(table)
    (out / "table.md").write_text(table + "\n")
    (out / "results.json").write_text(json.dumps(rows, indent=1))
    plot(rows, sweeps, out)
    print(
        f"{n_episodes} episodes in {wall_s:.1f} s ({n_episodes / wall_s:.2f} episodes/s, workers {args.workers}; "
        f"{journal.resumed} points read back from {journal.path.name})"
    )
    print(f"wrote {out}/table.md, results.json and {len(sweeps)} figures")
    return 0


if __name__ == "__main__":
    sys.exit(main())
