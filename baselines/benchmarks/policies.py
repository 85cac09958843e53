"""The laws' and agents' cost per step: each law against the env step it drives, an agent's action through SB3
and through its actor's layers, and a commit against this tree in alternation (git worktree)."""

from __future__ import annotations

import contextlib
import json
import os
import shlex
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import iiwa_env  # noqa: F401  (registers the env ids)
from baselines import POLICIES, make_policy
from baselines.benchmarks.timing import policy_and_step_seconds
from baselines.evaluation.episode import run_episode
from baselines.evaluation.tables import markdown_table

ROOT = Path(__file__).resolve().parents[2]
"""The repository this package runs from."""


def policy_figures(repeats: int) -> dict[str, dict[str, float]]:
    """Per scripted policy: median compute time per step and wall time of a whole 10 s episode."""
    out = {}
    for name in POLICIES:
        env = gym.make("IiwaReach-v0")
        policy = make_policy(name, env)
        results = [run_episode(env, policy, seed=0) for _ in range(repeats)]
        env.close()
        wall = statistics.median(r.wall_time_s for r in results)
        out[name] = {
            "compute_us": statistics.median(r.median_compute_us for r in results),
            "episode_wall_s": wall,
            "real_time_factor": statistics.median(r.sim_time_s for r in results) / wall,
        }
    return out


def agent_action_figures(calls: int, name: str = "iiwa14-reach-precise") -> dict[str, float]:
    """Cost of one deterministic action of a shipped PPO agent [us], median and p99: SB3's `predict`, the actor's
    torch layers alone (`agents.deterministic_action`) and its numpy copy (`actor.ActorLayers`), timed in turn
    on each of `calls` normalised observations (the cost does not depend on their values), with the ratios."""
    from baselines.learning.agents import deterministic_action, load_agent

    agent = load_agent(name)
    model, actor = agent.model, agent.actor
    observations = np.random.default_rng(0).normal(size=(calls, model.observation_space.shape[0]))
    timed = {"predict": [], "layers": [], "numpy": []}
    calls_by_name = {
        "predict": lambda obs: model.predict(obs, deterministic=True),
        "layers": lambda obs: deterministic_action(model, obs),
        "numpy": actor,
    }
    for obs in observations.astype(np.float32):
        for key, call in calls_by_name.items():
            t0 = time.perf_counter()
            call(obs)
            timed[key].append(time.perf_counter() - t0)
    fig: dict[str, Any] = {"agent": name}
    for key, seconds in timed.items():
        fig[f"{key}_us"] = 1e6 * float(np.median(seconds))
        fig[f"{key}_p99_us"] = 1e6 * float(np.percentile(seconds, 99))
    fig["ratio"] = fig["predict_us"] / fig["layers_us"]
    fig["numpy_ratio"] = fig["layers_us"] / fig["numpy_us"]
    return fig


def bound_agent_figures(steps: int, name: str = "iiwa14-reach-robust") -> dict[str, float]:
    """A shipped agent scored at 1 kHz on IiwaReach-v0 (random goals, seed 1000): its whole action per step
    (feature, normaliser, actor, actuation; `BoundAgent.__call__`) against the env step it drives, both timed
    at every one of `steps` steps [us]: medians, p99s and the ratios of the agent's to the step's median."""
    from baselines.learning.agents import load_agent

    env = gym.make("IiwaReach-v0", goal_sampling="random")
    action_s, step_s = policy_and_step_seconds(env, load_agent(name).bind(env), seed=1000, steps=steps)
    env.close()
    action_us, step_us = 1e6 * np.asarray(action_s), 1e6 * np.asarray(step_s)
    fig = {
        "agent": name,
        "action_us": float(np.median(action_us)),
        "action_p99_us": float(np.percentile(action_us, 99)),
    }
    fig.update(step_us=float(np.median(step_us)), step_p99_us=float(np.percentile(step_us, 99)))
    fig.update(ratio=fig["action_us"] / fig["step_us"], p99_ratio=fig["action_p99_us"] / fig["step_us"])
    return fig


POLICY_STEP_PROBE = Path(__file__).with_name("policy_step_probe.py")
"""The program that times each law and its env step in the tree on its PYTHONPATH (run by path, so that another
commit's tree is measured by the same code)."""


def policy_step_figures(tree: Path, seeds: list[int], steps: int) -> dict[str, dict[str, float]]:
    """`POLICY_STEP_PROBE` run on the code of `tree` (a checkout of this repository)."""
    done = subprocess.run(
        [sys.executable, str(POLICY_STEP_PROBE), json.dumps(seeds), str(steps)],
        cwd=tree,
        env={**os.environ, "PYTHONPATH": str(tree)},
        capture_output=True,
        text=True,
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


TIME_COLUMNS = ("compute us/step", "real-time factor")
"""The main job's table columns that are times (they change with the machine's load)."""


MAIN_JOB_COMMAND = "python scripts/evaluate.py"
"""What a README's main command runs after its install (`readme_main_args` reads the arguments that follow)."""


def readme_main_args(tree: Path) -> tuple[str, ...]:
    """The arguments of the main command in `tree`'s README.md, as written: the first line that installs and runs
    `MAIN_JOB_COMMAND` (this tree's `--num-envs 16`; an older commit's none)."""
    for line in (tree / "README.md").read_text().splitlines():
        if "pip install" in line and MAIN_JOB_COMMAND in line:
            return tuple(shlex.split(line.split(MAIN_JOB_COMMAND, 1)[1]))
    raise ValueError(f"{tree / 'README.md'} has no main command (a line installing and running {MAIN_JOB_COMMAND})")


def evaluate_run(tree: Path, args: tuple[str, ...] = ()) -> tuple[float, list[list[str]]]:
    """Wall time [s] of the main job, `python scripts/evaluate.py` with `args`, in the code of `tree`, and the
    rows of the tables it printed without their time columns."""
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "scripts/evaluate.py", *args, "--out", out],
            cwd=tree,
            env={**os.environ, "PYTHONPATH": str(tree)},
            capture_output=True,
            text=True,
            check=True,
        )
        return time.perf_counter() - start, table_rows_without_times(done.stdout)


def table_rows_without_times(text: str) -> list[list[str]]:
    """The cells of every Markdown table row in `text`, the `TIME_COLUMNS` left out."""
    rows, keep = [], None
    for line in text.splitlines():
        if not line.startswith("|"):
            keep = None
            continue
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if keep is None:  # a header row
            keep = [i for i, cell in enumerate(cells) if cell not in TIME_COLUMNS]
        rows.append([cells[i] for i in keep if i < len(cells)])
    return rows


@contextlib.contextmanager
def checkout(rev: str) -> Iterator[Path]:
    """A temporary git worktree of `rev` of this repository."""
    with tempfile.TemporaryDirectory() as parent:
        tree = Path(parent) / "tree"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(tree), rev], cwd=ROOT, capture_output=True, check=True
        )
        try:
            yield tree
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True)


def against_figures(rev: str, repeats: int, *, evaluate: bool, steps: int) -> dict[str, object]:
    """Policy and env-step costs, and with `evaluate` the main job's wall time, of `rev` and of this
    tree, run alternately `repeats` times; medians and new / old ratios."""
    runs: dict[str, list] = {"old": [], "new": []}
    walls: dict[str, list[float]] = {"old": [], "new": []}
    tables: dict[str, list] = {}
    with checkout(rev) as old_tree:
        commands = {"old": readme_main_args(old_tree), "new": readme_main_args(ROOT)}
        for _ in range(repeats):
            for label, tree in (("old", old_tree), ("new", ROOT)):
                runs[label].append(policy_step_figures(tree, [1000, 1001], steps))
                if evaluate:  # each tree's README main command
                    wall_s, tables[label] = evaluate_run(tree, commands[label])
                    walls[label].append(wall_s)
    figures: dict[str, object] = {"rev": rev, "repeats": repeats, "commands": commands}
    if evaluate:
        figures["tables_equal_but_times"] = tables["old"] == tables["new"]
    for label, samples in runs.items():
        figures[label] = {
            name: {key: statistics.median(run[name][key] for run in samples) for key in samples[0][name]}
            for name in samples[0]
        }
        if evaluate:
            figures[f"{label}_evaluate_wall_s"] = statistics.median(walls[label])
    return figures


def step_lines(figures: dict[str, dict[str, float]]) -> list[str]:
    """One line per law: its policy and env-step costs [us] and their ratio."""
    return [
        f"{name}: policy {fig['policy_us']:.1f} us, env.step {fig['env_step_us']:.1f} us, "
        f"ratio {fig['policy_us'] / fig['env_step_us']:.2f}"
        for name, fig in figures.items()
    ]


def against_markdown(fig: dict) -> list[str]:
    """The policy costs of both commits and their ratios to the env step, and the main job's wall times."""
    headers = [
        "law",
        f"policy us/step, {fig['rev']}",
        "env.step us",
        "policy / env.step",
        "policy us/step, this tree",
        "env.step us",
        "policy / env.step",
        "new / old policy",
    ]
    rows = []
    for name, new in fig["new"].items():
        old = fig["old"][name]
        cells = [
            cell
            for f in (old, new)
            for cell in (f"{f['policy_us']:.1f}", f"{f['env_step_us']:.1f}", f"{f['policy_us'] / f['env_step_us']:.2f}")
        ]
        rows.append([name, *cells, f"{new['policy_us'] / old['policy_us']:.2f}"])
    lines = markdown_table(headers, rows)
    if "new_evaluate_wall_s" in fig:
        old_s, new_s = fig["old_evaluate_wall_s"], fig["new_evaluate_wall_s"]
        old_command, new_command = (" ".join((MAIN_JOB_COMMAND, *fig["commands"][k])) for k in ("old", "new"))
        lines += [
            "",
            f"the main job: `{old_command}` {old_s:.0f} s on {fig['rev']}, `{new_command}` {new_s:.0f} s on this tree "
            f"({new_s / old_s:.2f} of the old wall time; medians of {fig['repeats']} alternating runs); its tables "
            + ("equal" if fig["tables_equal_but_times"] else "DIFFER")
            + f" in every column but {' and '.join(TIME_COLUMNS)}.",
        ]
    return lines
