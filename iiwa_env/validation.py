"""Argument checks shared by the env's parts: one `ValueError` that names the argument and what it must be."""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any


def real(name: str, value: Any, requirement: str, ok: Any = None) -> float:
    """`value` as a float: a finite real number (not a bool, not a string) for which `ok(value)` holds."""
    if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(float(value)):
        raise ValueError(f"{name} must be {requirement}, got {value!r}")
    number = float(value)
    if ok is not None and not ok(number):
        raise ValueError(f"{name} must be {requirement}, got {value!r}")
    return number


def integer(name: str, value: Any, requirement: str, ok: Any = None) -> int:
    """`value` as an int: an integer (not a bool, float or string) for which `ok(value)` holds."""
    if isinstance(value, bool) or not isinstance(value, Integral) or (ok is not None and not ok(int(value))):
        raise ValueError(f"{name} must be {requirement}, got {value!r}")
    return int(value)


def flag(name: str, value: Any) -> bool:
    """`value` as a bool: True or False only."""
    if not isinstance(value, bool) and type(value).__name__ != "bool_":
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    """`value`, one of the strings `options`."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value
