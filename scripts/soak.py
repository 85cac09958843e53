"""Soak test: long runs watched for non-finite values and for file descriptors and memory that grow.

    python scripts/soak.py                          # one env: 1,000,000 steps, 10,000 resets
    python scripts/soak.py --target vector          # IiwaReachVectorEnv, 16 arms, 1,000,000 arm-steps
    python scripts/soak.py --target ray             # a 500-episode evaluation as Ray tasks (2 workers)
    python scripts/soak.py --steps 100000 --resets 1000

Random actions in the envs (the harshest input: full torques in every direction); the Ray target runs
`impedance` on seeded random goals through `baselines.evaluation.episode.evaluate`, as evaluate.py does.
Open file descriptors and resident memory are read from /proc at the start (after a warm-up), every
tenth of the run and at the end: of this process, and for Ray also of every process it started
(Ray's GCS, raylet and workers). Prints what it measured; exits 1 if a value was not finite, the body
count changed, or memory or descriptors grew past --max-growth-mb / --max-fd-growth.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium as gym
import numpy as np
from cli_common import fail

import iiwa_env  # noqa: F401  (registers the env ids)

PROG = "soak.py"


def process_tree(root: int) -> list[int]:
    """`root` and every process descended from it (Linux /proc)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue  # the process ended while being read
            children.setdefault(ppid, []).append(int(entry.name))
    tree, todo = [], [root]
    while todo:
        pid = todo.pop()
        tree.append(pid)
        todo.extend(children.get(pid, []))
    return tree


def role(pid: int) -> str:
    """What a process is, from its command line: "this process", Ray's worker, raylet, GCS, ... ."""
    if pid == os.getpid():
        return "this process"
    try:
        words = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        title = Path(f"/proc/{pid}/comm").read_text().strip()
    except OSError:
        return "ended"
    name = words[0].decode(errors="replace").split()[0] if words and words[0] else title
    if name.startswith("ray::") and not name.endswith("Agent"):
        return "ray workers"  # a worker's title follows its task (ray::IDLE, ray::episode_job)
    if name.startswith("ray::"):
        return name
    scripts = [w.decode(errors="replace") for w in words if w.endswith(b".py")]
    return Path(scripts[0] if scripts else name).name  # a Python helper by its script (log_monitor.py)


def usage(pids: list[int]) -> dict[str, tuple[float, int]]:
    """Resident memory [MiB] and open file descriptors of `pids`, summed by `role`."""
    out: dict[str, tuple[float, int]] = {}
    for pid in pids:
        try:
            memory_mb = int(Path(f"/proc/{pid}/statm").read_text().split()[1]) * 4096 / 2**20
            fds = len(os.listdir(f"/proc/{pid}/fd"))
        except OSError:
            continue
        name = role(pid)
        total_mb, total_fds = out.get(name, (0.0, 0))
        out[name] = (total_mb + memory_mb, total_fds + fds)
    return out


class Watch:
    """Samples of (memory [MiB], descriptors) of this process (and its descendants with `tree`)."""

    def __init__(self, tree: bool = False) -> None:
        self.tree = tree
        self.samples: list[tuple[float, int]] = []
        self.by_role: list[dict[str, tuple[float, int]]] = []

    def sample(self) -> None:
        roles = usage(process_tree(os.getpid()) if self.tree else [os.getpid()])
        self.by_role.append(roles)
        self.samples.append((sum(m for m, _ in roles.values()), sum(f for _, f in roles.values())))

    def report(self, what: str, max_growth_mb: float, max_fd_growth: int) -> bool:
        """Print the first, largest and last samples (and, with `tree`, each role's growth); True when the
        growth stays within the limits."""
        memory = [m for m, _ in self.samples]
        fds = [f for _, f in self.samples]
        if self.tree:
            first, last = self.by_role[0], self.by_role[-1]
            for name in sorted({*first, *last}):
                (m0, f0), (m1, f1) = first.get(name, (0.0, 0)), last.get(name, (0.0, 0))
                print(f"  {name}: {m0:.1f} -> {m1:.1f} MiB, {f0} -> {f1} descriptors")
        growth_mb, fd_growth = memory[-1] - memory[0], fds[-1] - fds[0]
        print(
            f"{what}: resident memory {memory[0]:.1f} -> {memory[-1]:.1f} MiB (largest {max(memory):.1f}, "
            f"growth {growth_mb:+.1f}, limit {max_growth_mb}); file descriptors {fds[0]} -> {fds[-1]} "
            f"(largest {max(fds)}, growth {fd_growth:+d}, limit {max_fd_growth}); {len(self.samples)} samples"
        )
        print("  memory samples [MiB]: " + " ".join(f"{m:.0f}" for m in memory))
        return growth_mb <= max_growth_mb and fd_growth <= max_fd_growth


def soak_single(args: argparse.Namespace, watch: Watch) -> bool:
    """One IiwaReach-v0: --steps random-action steps in episodes of --episode-steps, then --resets."""
    rng = np.random.default_rng(args.seed)
    env = gym.make("IiwaReach-v0", goal_sampling="random", init_qpos_noise=0.1).unwrapped
    env.reset(seed=args.seed)
    n_joints, layout = env.model.n_joints, env.obs_layout
    for _ in range(2000):  # warm up allocators before the baseline is read
        env.step(rng.uniform(-1, 1, n_joints).astype(np.float32))
    watch.sample()
    bodies_start = env.sim.count_bodies()
    bad, episodes, max_speed = 0, 0, 0.0
    start = time.perf_counter()
    for step in range(args.steps):
        if step % args.episode_steps == 0:
            env.reset(seed=int(rng.integers(2**31)))
            episodes += 1
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, n_joints).astype(np.float32))
        bad += not (np.all(np.isfinite(obs)) and np.isfinite(reward))
        max_speed = max(max_speed, float(np.max(np.abs(layout.unpack(obs).dq))))
        if terminated or truncated:
            env.reset()
        if (step + 1) % max(args.steps // 10, 1) == 0:
            watch.sample()
    steps_s = time.perf_counter() - start
    start = time.perf_counter()
    for k in range(args.resets):
        env.reset(seed=k)
    resets_s = time.perf_counter() - start
    watch.sample()
    bodies_end = env.sim.count_bodies()
    env.close()
    print(
        f"steps: {args.steps:,} random-action steps in {episodes:,} episodes, {steps_s:.0f} s "
        f"({args.steps / steps_s:,.0f} steps/s); non-finite observations or rewards: {bad}"
    )
    print(f"largest joint speed seen: {max_speed:.1f} rad/s (PyBullet clamp: 100)")
    print(f"resets: {args.resets:,} in {resets_s:.1f} s; PyBullet bodies {bodies_start} -> {bodies_end}")
    return bad == 0 and bodies_end == bodies_start


def soak_vector(args: argparse.Namespace, watch: Watch) -> bool:
    """IiwaReachVectorEnv of --arms arms: --steps arm-steps of random actions, arms resetting as their
    episodes end (Gymnasium's next-step autoreset), episodes of --episode-steps steps."""
    from iiwa_env.vector_env import IiwaReachVectorEnv

    rng = np.random.default_rng(args.seed)
    deadlines = [0.5 * args.episode_steps / 1000.0, args.episode_steps / 1000.0]
    env = IiwaReachVectorEnv(args.arms, goal_sampling="random", init_qpos_noise=0.1, deadlines=deadlines)
    env.reset(seed=args.seed)
    shape = env.action_space.shape
    for _ in range(200):
        env.step(rng.uniform(-1, 1, shape).astype(np.float32))
    watch.sample()
    vector_steps = max(args.steps // args.arms, 1)
    bad, episodes = 0, 0
    start = time.perf_counter()
    for step in range(vector_steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, shape).astype(np.float32))
        bad += int(np.sum(~np.isfinite(obs).all(axis=1) | ~np.isfinite(reward)))
        episodes += int(np.sum(terminated | truncated))
        if (step + 1) % max(vector_steps // 10, 1) == 0:
            watch.sample()
    wall_s = time.perf_counter() - start
    watch.sample()
    env.close()
    arm_steps = vector_steps * args.arms
    print(
        f"vector env: {arm_steps:,} arm-steps ({args.arms} arms x {vector_steps:,}) in {episodes:,} finished "
        f"episodes, {wall_s:.0f} s ({arm_steps / wall_s:,.0f} arm-steps/s); arms with a non-finite "
        f"observation or reward: {bad}"
    )
    return bad == 0


def soak_ray(args: argparse.Namespace, watch: Watch) -> bool:
    """--episodes seeded random-goal episodes of impedance as Ray tasks on --workers workers."""
    from baselines.evaluation.episode import evaluate
    from baselines.evaluation.parallel import import_ray
    from baselines.policies.scripted import make_policy

    ray = import_ray()
    ray.init(address="local", num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
    try:
        make_env = lambda: gym.make("IiwaReach-v0", goal_sampling="random")  # noqa: E731
        policies = {"impedance": lambda env: make_policy("impedance", env)}
        # Warm up: each worker imports the env and the laws and fills its allocators (about 150 MiB each)
        # on whole episodes of seeds outside the run's, before the baseline is read.
        evaluate(make_env, policies, seeds=range(10**6, 10**6 + 2 * args.workers), workers=args.workers)
        watch.sample()
        every = max(args.episodes // 10, 1)
        finished = [0]

        def on_result(_result) -> None:
            finished[0] += 1
            if finished[0] % every == 0:
                watch.sample()

        start = time.perf_counter()
        results = evaluate(
            make_env,
            policies,
            seeds=range(args.seed, args.seed + args.episodes),
            workers=args.workers,
            on_result=on_result,
        )
        wall_s = time.perf_counter() - start
        watch.sample()
    finally:
        ray.shutdown()
    bad = sum(not np.all(np.isfinite(r.deadline_errors_m)) or not np.isfinite(r.torque_sq_integral) for r in results)
    print(
        f"ray: {len(results)} episodes in {wall_s:.0f} s on {args.workers} workers, "
        f"{sum(r.success for r in results)} successes; episodes with a non-finite score: {bad}"
    )
    return bad == 0 and len(results) == args.episodes


TARGETS: dict[str, tuple[Callable[[argparse.Namespace, Watch], bool], bool]] = {
    "single": (soak_single, False),
    "vector": (soak_vector, False),
    "ray": (soak_ray, True),
}
"""target -> (the soak, whether to watch this process's descendants too)."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--target", choices=tuple(TARGETS), default="single")
    parser.add_argument("--steps", type=int, default=1_000_000, help="env steps (vector: arm-steps)")
    parser.add_argument("--resets", type=int, default=10_000, help="resets after the steps (single)")
    parser.add_argument("--episode-steps", type=int, default=1000, help="random-action steps per episode")
    parser.add_argument("--arms", type=int, default=16, help="arms of the vector env")
    parser.add_argument("--episodes", type=int, default=500, help="episodes of the Ray evaluation")
    parser.add_argument("--workers", type=int, default=2, help="Ray workers")
    parser.add_argument("--max-growth-mb", type=float, default=20.0)
    parser.add_argument("--max-fd-growth", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if min(args.steps, args.resets, args.episode_steps, args.arms, args.episodes, args.workers) < 1:
        fail(PROG, "--steps, --resets, --episode-steps, --arms, --episodes and --workers must be >= 1")
    return args


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    soak, tree = TARGETS[args.target]
    if args.target == "ray":
        try:
            from baselines.evaluation.parallel import import_ray

            import_ray()
        except ImportError as error:
            fail(PROG, str(error))
    watch = Watch(tree=tree)
    clean = soak(args, watch)
    bounded = watch.report(
        "this process and its children" if tree else "this process", args.max_growth_mb, args.max_fd_growth
    )
    ok = clean and bounded
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
