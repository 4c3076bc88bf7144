"""Argument checks shared by the environment's parameter types (their one definition)."""

from __future__ import annotations

import numpy as np

__all__ = ["is_real"]


def is_real(value: object) -> bool:
    """Whether ``value`` is a real number (a bool is not, though Python counts it as an int)."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_))
