"""Shared pieces of the command-line drivers: argument types and standard JSON.

Each argument type is an ``argparse`` ``type=``: it converts the text or raises
``argparse.ArgumentTypeError`` with a message naming what is wrong, before any work starts.
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
from pathlib import Path

__all__ = [
    "positive_float",
    "non_negative_float",
    "positive_int",
    "non_negative_int",
    "height",
    "speed",
    "n_jobs",
    "ordered_pair",
    "output_folder",
    "to_json",
    "signed_percent",
]


def _number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    return value


def positive_float(text: str) -> float:
    value = _number(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive finite number")
    return value


def non_negative_float(text: str) -> float:
    value = _number(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"{text!r} must be a non-negative finite number")
    return value


def _integer(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None


def positive_int(text: str) -> int:
    value = _integer(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive integer")
    return value


def non_negative_int(text: str) -> int:
    """An integer >= 0 (a seed, say)."""
    value = _integer(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a non-negative integer")
    return value


def speed(text: str) -> float:
    """A reduced speed V > 0."""
    return positive_float(text)


def height(text: str) -> float | None:
    """A height H > 0 in chords, or ``inf`` (no ground, returned as ``None``)."""
    value = _number(text)
    if math.isinf(value) and value > 0:
        return None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"height {text!r} must be positive (or inf for no ground)")
    return value


def n_jobs(text: str) -> int:
    """joblib's ``n_jobs``: a positive count, or -1 (all cores), -2 (all but one), ..."""
    value = _integer(text)
    if value == 0:
        raise argparse.ArgumentTypeError("0 jobs: give a positive count, or -1 for all cores")
    return value


def ordered_pair(parser: argparse.ArgumentParser, name: str, pair: list[float] | None) -> tuple[float, float] | None:
    """``(low, high)`` from two parsed values; a usage error if ``low >= high``."""
    if pair is None:
        return None
    low, high = pair
    if not low < high:
        parser.error(f"{name}: the first value must be below the second, got {low:g} {high:g}")
    return low, high


def output_folder(parser: argparse.ArgumentParser, path: Path, option: str = "--out") -> Path:
    """Create the folder ``path`` and write a scratch file in it, or stop with a usage error
    naming ``option``: done before any work, so that a long run does not fail at its end."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as err:
        parser.error(f"{option} {path}: cannot write there ({err.strerror or err})")
    return path


def _finite(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: _finite(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(item) for item in value]
    return value


def to_json(value, **kwargs) -> str:
    """``value`` as standard JSON (RFC 8259 has no ``Infinity`` or ``NaN``): a non-finite float is
    written as ``null``. The drivers use ``null`` for a height of infinity (no ground) and for a
    growth rate too large to fit; their JSON says so under ``"conventions"``."""
    return json.dumps(_finite(value), allow_nan=False, **kwargs)


def signed_percent(x: float, digits: int = 2) -> str:
    """A relative difference as the tables print it: ``"+0.57 %"``, ``"−0.26 %"`` (a true minus)."""
    return f"{x:+.{digits}%}".replace("-", "−").replace("%", " %")
