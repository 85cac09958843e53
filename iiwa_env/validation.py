"""Argument checks shared by the env's parts: one `ValueError` that names the argument and what it must be."""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

import numpy as np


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
    """`value` as a bool: True or False only (numpy's bool too)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    """`value`, one of the strings `options`."""
    if not isinstance(value, str) or value not in options:
        raise ValueError(f"{name} must be one of {options}, got {value!r}")
    return value


def real_array(name: str, value: Any, requirement: str) -> np.ndarray:
    """`value` as a float64 array of real numbers: rejects strings, booleans, complex numbers,
    None and ragged nesting with a ValueError naming the argument (not numpy's own message)."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {requirement}, got {value!r}") from None
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be {requirement} (real numbers), got {value!r}")
    array = raw.astype(np.float64)
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name} must be {requirement} (finite numbers), got {value!r}")
    return array


def per_joint(name: str, value: Any, n_joints: int, requirement: str, ok: Any = None) -> np.ndarray:
    """A scalar or (n_joints,) argument as a read-only (n_joints,) float64 array, for which `ok`
    (elementwise) holds."""
    array = real_array(name, value, f"{requirement}, a scalar or {n_joints} numbers")
    if array.shape not in ((), (n_joints,)) or (ok is not None and not np.all(ok(array))):
        raise ValueError(f"{name} must be {requirement}, a scalar or {n_joints} numbers; got {value!r}")
    out = np.broadcast_to(array, (n_joints,)).copy()
    out.setflags(write=False)
    return out
