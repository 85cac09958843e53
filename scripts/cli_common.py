"""What the command-line scripts share: one-line errors, the --env-kwargs JSON argument, and the checks
of an env's kwargs and of an output folder that turn their failures into that one line."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, NoReturn


def fail(prog: str, message: str) -> NoReturn:
    """One clear line on stderr and exit status 2, instead of a traceback."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(2)


def load_agent_or_fail(path: str, prog: str, algo: str | None = None) -> Any:
    """`baselines.learning.agents.load_agent(path, algo)`, or one line naming the missing `rl` extra or what
    is wrong with the run, and exit 2."""
    try:
        from baselines.learning.agents import load_agent

        return load_agent(path, algo)
    except ImportError:
        fail(prog, '--model needs stable-baselines3: pip install torch==2.13.0 && pip install -e ".[rl]"')
    except (FileNotFoundError, ValueError) as error:
        fail(prog, str(error))


def interrupted(prog: str, saved: str, path: Path) -> NoReturn:
    """After a Ctrl-C: one line saying what is saved (`saved`, e.g. "12 episodes") and how to finish, and
    exit status 130 (SIGINT's)."""
    print(f"{prog}: interrupted: {saved} saved in {path}; rerun with --resume to run only the rest", file=sys.stderr)
    sys.exit(130)


def add_resume_argument(parser: argparse.ArgumentParser) -> None:
    """--resume: keep what an interrupted run with the same settings saved in --out (`journal.Journal`)."""
    parser.add_argument(
        "--resume",
        action="store_true",
        help="keep the finished jobs an interrupted run with the same settings saved in --out; run only the rest",
    )


def parse_env_kwargs(text: str, prog: str) -> dict:
    """The --env-kwargs JSON object, or a one-line error naming what is wrong with it."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        fail(prog, f"--env-kwargs is not valid JSON: {error}")
    if not isinstance(value, dict):
        fail(prog, "--env-kwargs must be a JSON object, e.g. '{\"control_freq\": 1000}'")
    return value


def check_env_kwargs(env_id: str, env_kwargs: dict, prog: str) -> None:
    """Make and close `env_id` with `env_kwargs` once, or fail with one line saying why (a bad
    argument, an unknown id, a GUI without a display, or an arm whose extra is not installed)."""
    import gymnasium as gym

    import iiwa_env  # noqa: F401  (registers the env ids)

    try:
        gym.make(env_id, **env_kwargs).close()
    except (ValueError, TypeError, RuntimeError, gym.error.Error) as error:
        fail(prog, f"cannot make {env_id} with {env_kwargs}: {error}")
    except ImportError as error:  # the message names the extra (e.g. the arms of example-robot-data)
        fail(prog, str(error))


def make_out_dir(path: str, prog: str) -> Path:
    """The output folder `path`, created if needed, or one line saying why it cannot be."""
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        fail(prog, f"cannot create the output folder {path}: {error.strerror or error}")
    return out


def add_scale_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers and --ray-address, for the scripts whose jobs run as Ray tasks (baselines.evaluation.parallel)."""
    parser.add_argument("--workers", type=int, default=1, help="parallel Ray workers (1: serial, no Ray)")
    parser.add_argument(
        "--ray-address", default=None, help='join this Ray cluster ("auto" or host:port) instead of a local one'
    )


def check_scale_arguments(args: argparse.Namespace, prog: str) -> None:
    """One line when --workers is below 1, or when Ray is asked for and not installed."""
    from baselines.evaluation.parallel import validate_workers

    try:
        validate_workers(args.workers, args.ray_address)
    except ValueError:
        fail(prog, f"--workers must be >= 1, got {args.workers}")
    except ImportError as error:
        fail(prog, str(error))
