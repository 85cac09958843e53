"""Training runs over seeds and a small hyperparameter grid as Ray Tune trials, each agent then scored on
IiwaReach-v0 as `evaluate.py --model` scores it, and one summary table.

    python scripts/sweep.py --algo tqc --seeds 0 1 2 --max-wall-minutes 56 --workers 2 --out runs/sweep
    python scripts/sweep.py --grid '{"learning_rate": [7.3e-4, 3e-4]}' --timesteps 100000 --out runs/lr
    python scripts/sweep.py --ray-address auto ...          # on a running cluster (ray start --head)

Each trial is one scripts/train.py run (its own output folder <out>/<trial>, its own wall-time budget,
one CPU), then --episodes seeded random-goal and --fixed-episodes report-goal episodes of the trained
agent on IiwaReach-v0 at 1 kHz. Needs the rl and scale extras.
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from cli_common import (
    add_resume_argument,
    add_scale_arguments,
    check_scale_arguments,
    fail,
    interrupted,
    make_out_dir,
    parse_env_kwargs,
)

from baselines.evaluation.tables import markdown_table

ROOT = Path(__file__).resolve().parents[1]
PROG = "sweep.py"


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--algo", default="tqc")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--grid", default="{}", help="JSON: hyperparameter name -> list of values to try")
    parser.add_argument("--timesteps", type=int, default=2_000_000)
    parser.add_argument("--max-wall-minutes", type=float, default=None, help="each trial's training budget")
    parser.add_argument("--env-kwargs", default="{}", help="JSON dict added to the training env's kwargs")
    parser.add_argument("--eval-env-kwargs", default="{}", help="JSON dict for the IiwaReach-v0 scoring env")
    parser.add_argument("--episodes", type=int, default=20, help="random-goal scoring episodes per trial")
    parser.add_argument("--fixed-episodes", type=int, default=5, help="report-goal scoring episodes per trial")
    parser.add_argument("--train-args", default="", help="more scripts/train.py arguments, as one string")
    parser.add_argument("--out", default="runs/sweep")
    add_resume_argument(parser)
    add_scale_arguments(parser)
    return parser.parse_args(argv)


def trial_configs(args: argparse.Namespace, grid: dict[str, list]) -> list[dict[str, Any]]:
    """One config per (seed, grid point), in a fixed order."""
    names = sorted(grid)
    points = [dict(zip(names, values, strict=True)) for values in itertools.product(*(grid[n] for n in names))]
    return [{"seed": seed, "hyperparams": point} for seed in args.seeds for point in points]


def trial_name(config: dict[str, Any]) -> str:
    parts = [f"seed{config['seed']}", *(f"{k}={v}" for k, v in sorted(config["hyperparams"].items()))]
    return "_".join(parts)


def run_trial(config: dict[str, Any], settings: dict[str, Any]) -> dict[str, Any]:
    """Train one agent with scripts/train.py in its own folder, then score it on IiwaReach-v0."""
    import gymnasium as gym
    import numpy as np
    import yaml

    import iiwa_env  # noqa: F401
    from baselines.evaluation.episode import evaluate
    from baselines.learning.agents import load_agent
    from baselines.learning.run_folder import RunFolder

    out = Path(settings["out"]) / trial_name(config)
    out.mkdir(parents=True, exist_ok=True)
    base = yaml.safe_load((ROOT / "hyperparams" / f"{settings['algo']}.yml").read_text())
    entry = {**base["IiwaReachRL-v0"], **config["hyperparams"]}
    (out / "hyperparams.yml").write_text(yaml.safe_dump({"IiwaReachRL-v0": entry}))
    command = [
        sys.executable,
        str(ROOT / "scripts" / "train.py"),
        "--algo",
        settings["algo"],
        "--seed",
        str(config["seed"]),
        "--timesteps",
        str(settings["timesteps"]),
        "--hyperparams",
        str(out / "hyperparams.yml"),
        "--env-kwargs",
        json.dumps(settings["env_kwargs"]),
        "--out",
        str(out / "run"),
        "--no-progress",
        *settings["train_args"],
    ]
    if settings["max_wall_minutes"]:
        command += ["--max-wall-minutes", str(settings["max_wall_minutes"])]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        row = {"trial": trial_name(config), "seed": config["seed"], "error": done.stderr.strip().splitlines()[-1:]}
        write_atomically(out / "scores.json", row)
        return row
    trained = RunFolder(out / "run").read_config()
    agent = load_agent(out / "run")
    row: dict[str, Any] = {
        "trial": trial_name(config),
        "seed": config["seed"],
        **config["hyperparams"],
        "steps": trained["timesteps"],
        "wall_min": trained["wall_time_s"] / 60.0,
    }
    for key, sampling, episodes in (
        ("report", "fixed", settings["fixed_episodes"]),
        ("random", "random", settings["episodes"]),
    ):
        if not episodes:
            continue
        kwargs = {**settings["eval_env_kwargs"], "goal_sampling": sampling, "obs_mode": agent.obs_mode}
        results = evaluate(
            lambda kwargs=kwargs: gym.make("IiwaReach-v0", **kwargs), {"agent": agent.bind}, range(episodes)
        )
        errors_mm = np.array([r.deadline_errors_m for r in results]) * 1e3
        row[f"{key}_success"] = float(np.mean([r.success for r in results]))
        row[f"{key}_mean_error_mm"] = float(errors_mm.mean())
        row[f"{key}_peak_speed"] = float(np.max([r.peak_speed_fraction for r in results]))
    write_atomically(out / "scores.json", row)
    return row


def write_atomically(path: Path, value: Any) -> None:
    """`value` as JSON at `path`, through a renamed temporary file: a killed trial leaves no half a file."""
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(json.dumps(value, indent=1))
    os.replace(temporary, path)


def finished_trials(out: Path, settings: dict[str, Any], configs: list[dict], resume: bool) -> set[str]:
    """Names of the trials of `configs` an earlier run with the same `settings` finished (their
    scores.json, written last, holds no error); writes the settings for the next --resume. A trial cut
    short reruns from its start: an SB3 checkpoint holds neither the replay buffer nor the random state,
    so continuing it would not give the uninterrupted run's agent."""
    saved_path = out / "settings.json"
    if resume and saved_path.is_file():
        saved = json.loads(saved_path.read_text())
        if saved != settings:
            changed = sorted(k for k in {*saved, *settings} if saved.get(k) != settings.get(k))
            fail(PROG, f"--resume: {out} was swept with other settings ({', '.join(changed)}); rerun without --resume")
    write_atomically(saved_path, settings)
    if not resume:
        return set()
    names = set()
    for config in configs:
        scores = out / trial_name(config) / "scores.json"
        if scores.is_file() and "error" not in json.loads(scores.read_text()):
            names.add(trial_name(config))
    return names


def markdown(rows: list[dict[str, Any]]) -> str:
    columns = [c for c in dict.fromkeys(k for r in rows for k in r) if c != "error"]
    cells = [
        [f"{r[c]:.3g}" if isinstance(r.get(c), float) else str(r.get(c, r.get("error", ""))) for c in columns]
        for r in rows
    ]
    return "\n".join(markdown_table(columns, cells))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    check_scale_arguments(args, PROG)
    if args.timesteps < 1 or args.episodes < 0 or args.fixed_episodes < 0:
        fail(PROG, "--timesteps must be >= 1, --episodes and --fixed-episodes >= 0")
    if args.max_wall_minutes is not None and not args.max_wall_minutes > 0:
        fail(PROG, f"--max-wall-minutes must be > 0, got {args.max_wall_minutes}")
    grid = parse_env_kwargs(args.grid, PROG)
    if not all(isinstance(values, list) and values for values in grid.values()):
        fail(PROG, "--grid must map hyperparameter names to non-empty lists, e.g. '{\"learning_rate\": [3e-4]}'")
    try:
        from ray import tune  # noqa: F401
    except ImportError:
        fail(PROG, 'Ray Tune is not installed: pip install -e ".[scale]"')
    out = make_out_dir(args.out, PROG).resolve()
    settings = {
        "algo": args.algo,
        "timesteps": args.timesteps,
        "max_wall_minutes": args.max_wall_minutes,
        "env_kwargs": parse_env_kwargs(args.env_kwargs, PROG),
        "eval_env_kwargs": parse_env_kwargs(args.eval_env_kwargs, PROG),
        "episodes": args.episodes,
        "fixed_episodes": args.fixed_episodes,
        "train_args": args.train_args.split(),
        "out": str(out),
    }
    configs = trial_configs(args, grid)
    finished = finished_trials(out, settings, configs, args.resume)
    todo = [c for c in configs if trial_name(c) not in finished]
    for config in todo:  # a row of an earlier run with other settings must not stand in for this one's
        (out / trial_name(config) / "scores.json").unlink(missing_ok=True)
    try:
        errors = run_tuner(args, settings, todo, out) if todo else []
    except KeyboardInterrupt:
        errors = []
    rows = [
        json.loads(path.read_text())
        for path in (out / trial_name(c) / "scores.json" for c in configs)
        if path.is_file()
    ]
    if len(rows) < len(configs):
        interrupted(PROG, f"{len(rows)} of {len(configs)} trials", out)
    if errors:
        fail(PROG, f"{len(errors)} trial(s) failed inside Ray Tune: {errors[0].splitlines()[-1]}")
    table = markdown(rows)
    print(table)
    (out / "summary.md").write_text(table + "\n")
    (out / "summary.json").write_text(json.dumps(rows, indent=1))
    print(f"wrote {out / 'summary.md'} and summary.json ({len(rows)} trials, {len(finished)} kept from the saved run)")
    return 0 if all("error" not in r for r in rows) else 1


def run_tuner(args: argparse.Namespace, settings: dict[str, Any], configs: list[dict], out: Path) -> list[str]:
    """Run `configs` as Ray Tune trials (one CPU each); each trial writes its own scores.json as it
    finishes. Returns the errors of trials that failed inside Tune."""
    import ray
    from ray import tune

    if args.ray_address:
        ray.init(address=args.ray_address, log_to_driver=False)
    else:
        ray.init(address="local", num_cpus=args.workers, include_dashboard=False, log_to_driver=False)

    def trainable(config: dict[str, Any]) -> None:
        tune.report(run_trial(config["trial"], settings))

    tuner = tune.Tuner(
        tune.with_resources(trainable, {"cpu": 1}),
        param_space={"trial": tune.grid_search(configs)},
        tune_config=tune.TuneConfig(max_concurrent_trials=args.workers if not args.ray_address else None),
        run_config=tune.RunConfig(storage_path=str(out / "tune"), name="sweep", verbose=0),
    )
    try:
        results = tuner.fit()
    finally:
        ray.shutdown()
    return [str(r.error) for r in results if r.error is not None]


if __name__ == "__main__":
    sys.exit(main())
