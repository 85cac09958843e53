"""What the command-line scripts share: one-line errors and the --env-kwargs JSON argument."""

from __future__ import annotations

import json
import sys
from typing import NoReturn


def fail(prog: str, message: str) -> NoReturn:
    """One clear line on stderr and exit status 2, instead of a traceback."""
    print(f"{prog}: error: {message}", file=sys.stderr)
    sys.exit(2)


def parse_env_kwargs(text: str, prog: str) -> dict:
    """The --env-kwargs JSON object, or a one-line error naming what is wrong with it."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        fail(prog, f"--env-kwargs is not valid JSON: {error}")
    if not isinstance(value, dict):
        fail(prog, "--env-kwargs must be a JSON object, e.g. '{\"control_freq\": 1000}'")
    return value
