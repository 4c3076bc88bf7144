"""Argument checks shared by the environment's parameter types (their one definition)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["is_real", "real_pair"]


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number (a bool is not, though Python counts it as an int)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))


def real_pair(label: str, value: object, positive: bool = False) -> tuple[float, float]:
    """``value`` as a ``(low, high)`` pair of finite real numbers with ``low <= high`` (and
    ``low > 0`` where ``positive``); a ``ValueError`` naming ``label`` otherwise."""
    if not (isinstance(value, (tuple, list)) and len(value) == 2 and all(is_real(v) for v in value)):
        raise ValueError(f"{label} must be a finite (low, high) pair of numbers, got {value!r}")
    low, high = float(value[0]), float(value[1])
    if not (math.isfinite(low) and math.isfinite(high) and low <= high and (low > 0 or not positive)):
        order = "0 < low <= high" if positive else "low <= high"
        raise ValueError(f"{label} must be a finite (low, high) pair with {order}, got {value!r}")
    return low, high
