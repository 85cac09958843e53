"""Learning curves of training runs: success rate and mean deadline error against timesteps or wall time.

    python scripts/learning_curve.py runs/sac runs/ppo --out docs/figures/learning_curve.png
    python scripts/learning_curve.py runs/ppo --x wall_minutes --out docs/figures/learning_curve_wall.png

Reads <run>/eval/deadline_log.csv written by scripts/train.py (and scripts/clone.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from cli_common import fail, make_out_dir

from baselines.learning.run_folder import RunFolder


def read_log(run: Path) -> dict[str, np.ndarray]:
    """The run's evaluation log as columns (`RunFolder.read_evaluations`)."""
    return RunFolder(run).read_evaluations()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("runs", nargs="+", help="training output folders")
    parser.add_argument("--out", default="learning_curve.png")
    parser.add_argument(
        "--x",
        choices=("timesteps", "wall_minutes"),
        default="timesteps",
        help="horizontal axis (wall_minutes: runs whose log records it)",
    )
    args = parser.parse_args(argv)
    try:
        logs = {Path(run).name: read_log(Path(run)) for run in args.runs}
    except (FileNotFoundError, ValueError) as error:
        fail("learning_curve.py", str(error))
    lacking = [name for name, log in logs.items() if args.x not in log]
    if lacking:
        fail("learning_curve.py", f"{', '.join(lacking)}: no {args.x} column in the evaluation log (an older run)")
    fig, (ax_success, ax_error) = plt.subplots(2, 1, figsize=(10, 6), sharex=True)
    styles = ("-", "--", ":", "-.")
    for name, log in logs.items():
        (line,) = ax_success.plot(log[args.x], 100 * log["success_rate"], marker="o", label=name)
        # one colour per run; goal 1 solid, goal 2 dashed
        for key, style in zip(sorted(k for k in log if k.endswith("_error_m")), styles * 4, strict=False):
            ax_error.semilogy(
                log[args.x],
                1e3 * log[key],
                ls=style,
                marker=".",
                color=line.get_color(),
                label=f"{name} {key[:5]}",
            )
    ax_success.set_ylabel("success at both deadlines [%]")
    ax_success.set_ylim(-5, 105)
    ax_error.axhline(10.0, color="grey", ls=":", label="1 cm tolerance")
    ax_error.set_ylabel("mean deadline error [mm]")
    ax_error.set_xlabel("training timesteps" if args.x == "timesteps" else "training wall time [min]")
    for ax in (ax_success, ax_error):  # beside the axes, where no curve runs under them
        ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
    fig.tight_layout()
    make_out_dir(str(Path(args.out).parent), "learning_curve.py")
    fig.savefig(args.out, dpi=90)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
