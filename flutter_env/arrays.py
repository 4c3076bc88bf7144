"""Array copies for the compiled physics, written as loops.

numba compiles ``a[...] = b`` (and ``a += b``) between arrays with a check that the shapes
broadcast, whose error message formats them: string concatenation and integer printing, about
4,000 lines of LLVM IR in every kernel that copies an array, optimised again in every kernel
that calls it. The kernels' arrays have the shapes :mod:`flutter_env.state` gives them, so a
loop over the destination does the same copy (and the compiled step shrank from 43,000 to
25,000 lines of optimised IR with these and the integrator's formulas written as loops).
"""

from __future__ import annotations

import numpy as np
from numba import njit

__all__ = ["copy_into", "add_into"]


@njit(cache=True, inline="always")
def copy_into(out: np.ndarray, values: np.ndarray) -> None:
    """``out[k] = values[k]`` for every ``k`` of ``out`` (1-D; ``values`` at least as long)."""
    for k in range(out.shape[0]):
        out[k] = values[k]


@njit(cache=True, inline="always")
def add_into(out: np.ndarray, values: np.ndarray) -> None:
    """``out[k] += values[k]`` for every ``k`` of ``out`` (1-D; ``values`` at least as long)."""
    for k in range(out.shape[0]):
        out[k] += values[k]
