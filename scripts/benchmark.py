"""Speed and accuracy of IiwaReach-v0 and its baselines, measured side by side in one process run.

    python scripts/benchmark.py                      # the full run (a few minutes): step rates, policies, IK
    python scripts/benchmark.py all --quick          # a short full run
    python scripts/benchmark.py all --json out.json --markdown docs/benchmarks.md
    python scripts/benchmark.py engines              # PyBullet against MuJoCo (the mujoco extra)
    python scripts/benchmark.py goal-types           # the env step of pose goals against position goals
    python scripts/benchmark.py batched              # the vector env: N arms in one world
    python scripts/benchmark.py policies [--against REV [--evaluate]]   # each law against env.step
    python scripts/benchmark.py laws                 # each law per arm, one arm and batched over 16, vs env.step
    python scripts/benchmark.py agent                # an agent's action: SB3's predict, its torch and numpy layers
    python scripts/benchmark.py ik                   # position IK on every arm of the catalogue
    python scripts/benchmark.py pose-ik [ARM ...]    # pose IK on TRAC-IK's protocol (default: iiwa14 panda)
    python scripts/benchmark.py ray --episodes 2     # robustness.py's quick sweep, serial and on Ray
    python scripts/benchmark.py dagger --episodes 16 # DAgger's rollouts: one arm against 4 and 8 (the rl extra)

Every rate is the median over --repeats runs. Peers (panda-gym PandaReach-v3, Gymnasium-Robotics
FetchReach-v4) and SB3's SubprocVecEnv are measured when installed (`pip install -e ".[bench]"`,
and the `rl` extra for SB3). The suites are `baselines.benchmarks`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from cli_common import fail

PROG = "benchmark.py"
SUITES = ("all", "engines", "goal-types", "batched", "policies", "laws", "agent", "ik", "pose-ik", "ray", "dagger")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("suite", nargs="?", default="all", choices=SUITES, help="what to measure (default: all)")
    parser.add_argument("arms", nargs="*", default=[], help="pose-ik: the arms (default: iiwa14 panda)")
    parser.add_argument("--quick", action="store_true", help="fewer steps, repeats and IK targets")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--targets", type=int, default=None, help="IK targets (default 2,000; 10,000 for pose-ik)")
    parser.add_argument("--episodes", type=int, default=0, help="ray: episodes per point; all: also the Ray figure")
    parser.add_argument("--json", default=None, help="write the figures to this JSON file")
    parser.add_argument("--markdown", default=None, help="all: write the tables to this Markdown file")
    parser.add_argument("--against", default=None, metavar="REV", help="policies: also commit REV, alternating")
    parser.add_argument("--evaluate", action="store_true", help="policies --against: also time the main job")
    args = parser.parse_args(argv)
    if args.targets is None:
        args.targets = 10_000 if args.suite == "pose-ik" else 2000
    if args.repeats < 1 or args.targets < 1 or args.episodes < 0:
        fail(PROG, "--repeats and --targets must be >= 1, --episodes >= 0")
    if args.arms and args.suite != "pose-ik":
        fail(PROG, f"arms are pose-ik's argument, not {args.suite}'s: {' '.join(args.arms)}")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    calls, repeats = (2000, 3) if args.quick else (20000, args.repeats)
    run = {
        "all": full_run,
        "engines": engines,
        "goal-types": goal_types,
        "batched": batched,
        "policies": policies,
        "laws": laws,
        "agent": agent,
        "ik": ik,
        "pose-ik": pose_ik,
        "ray": ray,
        "dagger": dagger,
    }[args.suite]
    text, figures = run(args, calls, repeats)
    print(text)
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=1))
    if args.markdown:
        Path(args.markdown).write_text(text + "\n")
    return 0


def full_run(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import batched, engines, ik_suite, peers, policies, report, scale, timing

    figures = {
        "versions": timing.versions(),
        "bare": engines.bare_loops(calls, repeats),
        "env": engines.env_rates(calls, repeats),
        "vector": engines.vector_rates(calls, repeats),
        "peers": peers.peer_rates(calls, repeats),
        "policies": policies.policy_figures(1 if args.quick else 3),
        "ik": ik_suite.ik_per_arm(200 if args.quick else args.targets),
    }
    figures.update(batched.batched_figures(calls, repeats))
    text = report.markdown(figures) + "\n" + "\n".join(batched.batched_markdown(figures))
    if args.episodes:
        figures["ray"] = scale.ray_figures(args.episodes)
        text += "\n" + "\n".join(scale.ray_markdown(figures["ray"]))
    return text, figures


def engines(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import engines as suite

    try:
        figures = suite.engine_rates(calls, repeats)
        periods = suite.rollout_rates(max(calls // 10, 200), repeats)
    except ImportError as error:
        fail(PROG, str(error))
    return "\n".join(suite.engine_markdown(figures) + suite.rollout_markdown(periods)), {**figures, "rollout": periods}


def goal_types(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import engines as suite

    fig = suite.goal_type_step_us(calls, repeats)
    line = f"IiwaReach-v0 step {fig['position_step_us']:.1f} us, IiwaPoseReach-v0 step {fig['pose_step_us']:.1f} us"
    vector = (
        f"per arm of {suite.GOAL_TYPE_VECTOR_ARMS}: {fig['vector_position_arm_step_us']:.1f} and "
        f"{fig['vector_pose_arm_step_us']:.1f} us"
    )
    ratios = f"pose / position {fig['pose_over_position']:.2f} (vector env {fig['vector_pose_over_position']:.2f})"
    return f"{line}; {vector}; {ratios}", fig


def batched(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import batched as suite

    figures = suite.batched_figures(calls, repeats)
    return "\n".join(suite.batched_markdown(figures)[1:]), figures


def policies(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    """This tree's per-step costs, or with --against both commits' in alternation."""
    from baselines.benchmarks import policies as suite

    steps = 500 if args.quick else 4000
    if args.against is None:
        figures = suite.policy_step_figures(suite.ROOT, [1000, 1001], steps)
        return "\n".join(suite.step_lines(figures)), figures
    try:
        figures = suite.against_figures(args.against, repeats, evaluate=args.evaluate, steps=steps)
    except subprocess.CalledProcessError as error:
        fail(PROG, f"measuring {args.against} failed: {' '.join(map(str, error.cmd[:3]))} exited {error.returncode}")
    return "\n".join(suite.against_markdown(figures)), figures


def laws(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    """Each law's per-arm compute against the 1 kHz env step, one arm and batched over 16 arms."""
    from baselines.benchmarks import laws as suite

    episodes, steps = (1, 300) if args.quick else (repeats, 2000)
    figures = suite.law_figures(n_arms=16, episodes=episodes, steps=steps)
    return "\n".join(suite.law_markdown(figures, n_arms=16)), figures


def agent(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import policies as suite

    try:
        fig = suite.agent_action_figures(500 if args.quick else 5000)
        bound = suite.bound_agent_figures(1000 if args.quick else 10000)
    except ImportError as error:
        fail(PROG, f"{error}: the agent needs the rl extra")
    lines = [
        f"{fig['agent']}, one action [us, median / p99]: predict {fig['predict_us']:.0f} / "
        f"{fig['predict_p99_us']:.0f}, torch layers {fig['layers_us']:.0f} / {fig['layers_p99_us']:.0f}, "
        f"numpy layers {fig['numpy_us']:.0f} / {fig['numpy_p99_us']:.0f}; predict / torch {fig['ratio']:.1f}, "
        f"torch / numpy {fig['numpy_ratio']:.1f}",
        f"{bound['agent']} at 1 kHz [us, median / p99]: its action {bound['action_us']:.0f} / "
        f"{bound['action_p99_us']:.0f}, the env step {bound['step_us']:.0f} / {bound['step_p99_us']:.0f}; "
        f"action / step {bound['ratio']:.2f} (p99: {bound['p99_ratio']:.2f})",
    ]
    return "\n".join(lines), {"action": fig, "bound": bound}


def ik(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import ik_suite

    per_arm = ik_suite.ik_per_arm(args.targets)
    return "\n".join(ik_suite.ik_markdown(per_arm)), per_arm


def pose_ik(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import ik_suite, timing
    from iiwa_env.robots import ROBOTS

    arms = args.arms or ["iiwa14", "panda"]
    unknown = [arm for arm in arms if arm not in ROBOTS]
    if unknown:
        fail(PROG, f"unknown arm {unknown[0]!r}; known: {', '.join(ROBOTS)}")
    try:
        per_arm = {arm: ik_suite.pose_ik_figures(args.targets, ROBOTS[arm]) for arm in arms}
    except ImportError as error:
        fail(PROG, str(error))
    return "\n".join([f"pose IK on {timing.cpu_model()}, one core", *ik_suite.pose_ik_markdown(per_arm)]), per_arm


def ray(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    from baselines.benchmarks import scale

    try:
        fig = scale.ray_figures(max(args.episodes, 1))
    except ImportError:
        fail(PROG, 'Ray is not installed: pip install -e ".[scale]"')
    return "\n".join(scale.ray_markdown(fig)[1:]), fig


def dagger(args: argparse.Namespace, calls: int, repeats: int) -> tuple[str, dict]:
    try:
        import torch

        from baselines.benchmarks import dagger_rollouts as suite
    except ImportError:
        fail(PROG, 'DAgger needs stable-baselines3: pip install torch==2.13.0 && pip install -e ".[rl]"')
    torch.set_num_threads(1)  # as scripts/clone.py by default
    episodes = args.episodes or (8 if args.quick else 16)
    try:
        fig = suite.dagger_rollout_figures(episodes, 1 if args.quick else repeats)
    except ValueError as error:
        fail(PROG, str(error))
    return "\n".join(suite.dagger_rollout_markdown(fig)), fig


if __name__ == "__main__":
    sys.exit(main())
