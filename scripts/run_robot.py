"""Run a law on a Franka arm over libfranka (the `franka` extra): to a real robot's address, or to franka-sim.

    python scripts/run_robot.py --host 172.16.0.2 --law impedance --goals '[[0.55, 0.15, 0.45], [0.3, 0.4, 0.6]]'
    python scripts/run_robot.py --franka-sim --law joint_pd_ik --robust --random-goals 20 --loop-delay-s 0.005

Prints each deadline's error measured from the robot's own O_T_EE, the loop's compute per cycle and libfranka's
control_command_success_rate; the robot holds the last goal when the run ends. With --random-goals, each episode
starts at the arm's home posture (moved there by the robot's own joint-position control) and the summary
counts the episodes within 1 cm at both deadlines. A refused or lost connection, a reflex, a failed safety check
or a goal out of reach ends the run with one line and exit status 2.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys

import numpy as np
from cli_common import fail

from baselines.control.registry import CONTROLLERS, make_controller
from baselines.robot.franka import FrankaError, FrankaRobot, franka_limits
from baselines.robot.loop import SafetyStopError
from baselines.robot.reach import ReachRun, random_goals, reach_goals
from iiwa_env.goals import as_deadlines, as_goals
from iiwa_env.robots import ROBOTS, RobotModel

PROG = "run_robot.py"
FRANKA_ARMS = ("fr3",)
"""The arms of `iiwa_env.robots.ROBOTS` that libfranka drives."""
PERIOD_S = 1e-3
"""libfranka's control period [s]."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__.splitlines()[0])
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--host", help="the robot's address (or a franka-sim server's)")
    where.add_argument(
        "--franka-sim",
        action="store_true",
        help="start franka-sim on this machine for the run (its own virtual environment, made on first use)",
    )
    parser.add_argument("--robot", default="fr3", choices=FRANKA_ARMS)
    parser.add_argument("--law", required=True, choices=sorted(CONTROLLERS))
    parser.add_argument("--robust", action="store_true", help="the law's robust variant")
    goals = parser.add_mutually_exclusive_group(required=True)
    goals.add_argument("--goals", help="JSON list of goals: [x, y, z] [m], or [x, y, z, qx, qy, qz, qw]")
    goals.add_argument("--random-goals", type=int, help="this many seeded episodes of two random goals")
    parser.add_argument("--deadlines", default="[5.0, 10.0]", help="JSON list, one deadline per goal [s]")
    parser.add_argument("--seed", type=int, default=1000, help="first seed of --random-goals")
    parser.add_argument("--home", action="store_true", help="move to the arm's home posture first")
    parser.add_argument("--loop-delay-s", type=float, default=0.0, help="loop delay the gains are designed for [s]")
    parser.add_argument("--out", help="write the episodes' figures to this JSON file")
    return parser.parse_args(argv)


def episodes(args: argparse.Namespace) -> list[tuple[int | None, np.ndarray, np.ndarray]]:
    """(seed or None, goals, deadlines) of each episode, checked before anything connects."""
    spec = ROBOTS[args.robot]
    try:
        if args.random_goals is not None:
            if args.random_goals < 1:
                raise ValueError(f"--random-goals must be >= 1, got {args.random_goals}")
            deadlines = as_deadlines(json.loads(args.deadlines), 2)
            seeds = range(args.seed, args.seed + args.random_goals)
            return [(seed, random_goals(spec, seed=seed), deadlines) for seed in seeds]
        raw = json.loads(args.goals)
        goals = as_goals(raw, "pose" if np.asarray(raw).shape[-1] == 7 else "position")
        sphere = RobotModel(spec).reach_sphere
        for k, goal in enumerate(goals):
            if sphere.beyond_m(goal[:3]) > 0.0:
                raise ValueError(
                    f"--goals: goal {k + 1} {goal[:3].tolist()} lies {sphere.beyond_m(goal[:3]):.3f} m beyond the "
                    f"{spec.name}'s reach ({sphere.radius_m:.3f} m from {sphere.p_world_centre.tolist()})"
                )
        return [(None, goals, as_deadlines(json.loads(args.deadlines), len(goals)))]
    except json.JSONDecodeError as error:
        fail(PROG, f"--goals and --deadlines must be JSON lists: {error}")
    except ValueError as error:
        fail(PROG, str(error))


def report(label: str, run: ReachRun) -> None:
    errors = ", ".join(f"{1e3 * e:.3f} mm" for e in run.deadline_errors_m)
    angles = "".join(f", {1e3 * a:.2f} mrad" for a in run.deadline_angles_rad)
    t = run.timing
    print(
        f"{label}: deadline errors from O_T_EE {errors}{angles}; compute per cycle median {t['compute_median_us']:.0f}"
        f" us, p99 {t['compute_p99_us']:.0f} us, largest gap {t['largest_gap_ms']:.1f} ms; "
        f"control_command_success_rate {run.control_success_rate:.3f}"
    )


def run_episodes(args: argparse.Namespace, robot, todo) -> list[dict]:
    """Each episode on `robot`, printed as it ends; with --random-goals a failed episode is recorded, the robot
    recovered, and the next one run."""
    spec = ROBOTS[args.robot]
    model, results = RobotModel(spec), []
    for seed, goals, deadlines in todo:
        label = "episode" if seed is None else f"seed {seed}"
        controller = make_controller(
            args.law,
            robot=spec,
            control_freq=1000,
            gravity_by_robot=True,
            robust=args.robust,
            loop_delay_s=args.loop_delay_s,
        )
        try:
            if args.home or seed is not None:
                robot.move_to(spec.q_start)
            robot.align_end_effector(model)
            # the loop plans from the robot's idle sample: a goal out of reach raises before any torque
            run = reach_goals(
                robot, controller, franka_limits(spec), goals=goals, deadlines_s=deadlines, period_s=PERIOD_S
            )
        except (FrankaError, SafetyStopError, ValueError) as error:
            if seed is None:
                fail(PROG, str(error))
            print(f"{label}: stopped: {error}")
            results.append({"seed": seed, "goals": goals.tolist(), "stopped": str(error)})
            robot.recover()
            continue
        report(label, run)
        results.append({"seed": seed, "goals": goals.tolist(), **run.to_dict(), "success": run.success()})
    return results


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    todo = episodes(args)
    with contextlib.ExitStack() as stack:
        try:
            if args.franka_sim:
                from baselines.robot.franka_sim import FrankaSimServer

                stack.enter_context(FrankaSimServer(ROBOTS[args.robot]))
            robot = FrankaRobot("127.0.0.1" if args.franka_sim else args.host, spec=ROBOTS[args.robot])
        except (FrankaError, ImportError, ValueError) as error:
            fail(PROG, str(error))
        results = run_episodes(args, robot, todo)
        robot.close()
    if args.random_goals is not None:
        reached = sum(bool(r.get("success")) for r in results)
        errors = [max(r["deadline_errors_m"]) for r in results if "deadline_errors_m" in r]
        worst = (
            f", median worst-deadline {1e3 * np.median(errors):.3f} mm, worst {1e3 * max(errors):.3f} mm"
            if errors
            else ""
        )
        name = args.law + ("+robust" if args.robust else "")
        print(f"{name}: {reached} of {len(results)} within 1 cm at both deadlines{worst}")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as stream:
            json.dump({"args": vars(args), "episodes": results}, stream, indent=1)
    return 0 if all("stopped" not in r for r in results) else 1


if __name__ == "__main__":
    sys.exit(main())
