"""Watch one scored episode: a Meshcat replay page (--html) and/or an MP4 video (--video).

    python scripts/visualize.py --policy impedance --seed 0 --html out/impedance.html
    python scripts/visualize.py --policy joint_pd_ik --video out/joint_pd_ik.mp4 --fps 40
    python scripts/visualize.py --model runs/tqc --env-kwargs '{"goal_sampling": "random"}' --html out/agent.html

The page is one self-contained HTML file (open it in a browser, no server): the arm's meshes, the goals,
the end-effector path (blue) and the policy's reference path (green), with play, pause and a time
slider under "Animations". The video comes from the env's headless renderer at --fps frames per
simulated second, streamed to the encoder. Either or both in one run; the episode's scores are printed.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym
from cli_common import check_env_kwargs, fail, load_agent_or_fail, make_out_dir, parse_env_kwargs

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES, make_policy
from baselines.evaluation.episode import run_episode

PROG = "visualize.py"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--policy", default="impedance", help=f"one of {', '.join(POLICIES)}")
    parser.add_argument("--model", default=None, help="a trained agent (folder or .zip) instead of --policy")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-id", default="IiwaReach-v0")
    parser.add_argument("--env-kwargs", default="{}", help="JSON dict of env keyword arguments")
    parser.add_argument("--robot", default=None, help="an arm of iiwa_env.robots.ROBOTS (default: the env's)")
    parser.add_argument("--html", default=None, help="write the Meshcat replay page here")
    parser.add_argument("--video", default=None, help="write an MP4 video here")
    parser.add_argument("--fps", type=float, default=40.0, help="frames per simulated second (page and video)")
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if not (args.html or args.video):
        fail(PROG, "give --html PATH, --video PATH or both")
    if args.model is None and args.policy not in POLICIES:
        fail(PROG, f"unknown policy {args.policy!r}; known policies: {', '.join(POLICIES)}")
    if args.seed < 0:
        fail(PROG, f"--seed must be >= 0, got {args.seed}")
    if not 1.0 <= args.fps <= 100.0:
        fail(PROG, f"--fps must be in [1, 100], got {args.fps}")
    env_kwargs = parse_env_kwargs(args.env_kwargs, PROG)
    if args.robot is not None:
        env_kwargs["robot"] = args.robot
    if args.video:
        env_kwargs = {
            **env_kwargs,
            "render_mode": "rgb_array",
            "render_width": args.width,
            "render_height": args.height,
        }
    check_env_kwargs(args.env_id, env_kwargs, PROG)
    for path in (args.html, args.video):
        if path:
            make_out_dir(str(Path(path).parent), PROG)

    from baselines.evaluation.replay import VideoRecorder, check_installed, meshcat_replay_html, progress_policy

    try:
        check_installed(html=bool(args.html), video=bool(args.video))
    except ImportError as error:
        fail(PROG, str(error))

    env = gym.make(args.env_id, **env_kwargs)
    if args.model:
        agent = load_agent_or_fail(args.model, PROG)
        try:
            policy = agent.bind(env)
        except ValueError as error:
            fail(PROG, str(error))
    else:
        policy = make_policy(args.policy, env)
    if args.video:
        env = VideoRecorder(env, args.video, fps=args.fps)
    base = env.unwrapped
    shown = progress_policy(policy, base.max_episode_steps, label=policy.name)
    start = time.perf_counter()
    try:
        result = run_episode(env, shown, seed=args.seed, record=bool(args.html), name=policy.name)
    except ValueError as error:
        fail(PROG, str(error))
    finally:
        shown.close()
        env.close()
    episode_s = time.perf_counter() - start
    errors = ", ".join(f"{1e3 * e:.3f}" for e in result.deadline_errors_m)
    print(f"{result.policy}, seed {args.seed}: deadline errors {errors} mm, success {result.success}")
    if args.video:
        size_mb = Path(args.video).stat().st_size / 2**20
        print(
            f"wrote {args.video}: {env.frames_written} frames at {args.fps:g} fps, {size_mb:.2f} MiB, {episode_s:.1f} s"
        )
    if args.html:
        start = time.perf_counter()
        page = meshcat_replay_html(base.spec_robot, result.trace, fps=args.fps)
        Path(args.html).write_text(page)
        size_mb = Path(args.html).stat().st_size / 2**20
        print(f"wrote {args.html}: {size_mb:.1f} MiB in {time.perf_counter() - start:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
