"""Scores of one controlled episode and their summary over seeds.

Every metric is taken over the same fixed window, the whole episode of ``steps`` steps: an
episode that ends early (the plate reaches the ground) keeps its last pitch and plunge for the
rest of the window and earns no more reward, so ending early never lowers an RMS. The metrics
keep apart what a single "reduction" number mixes up: the oscillation about the mean and the
static offset, settling about the rest point and returning to zero pitch.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["episode_metrics", "summarize", "cycles_below", "SUPPRESSED_PITCH", "TAIL_SEMICHORDS", "SATURATED"]

# |theta| below this counts as suppressed: 0.57 degrees, 4 % of the 0.23 rad near-ground LCO and
# 5 times the realistic tier's pitch-sensor noise, so a well-held noisy plate still counts.
SUPPRESSED_PITCH = 0.01
# The tail where the offset and the remaining oscillation are measured: two flutter periods near
# the ground (one is about 15 semichords).
TAIL_SEMICHORDS = 30.0
# A command at this fraction of full authority or more counts as saturated.
SATURATED = 0.999


def episode_metrics(run: dict, steps: int, period: float) -> dict:
    """Metrics of one episode.

    Parameters
    ----------
    run
        ``theta``, ``h``: (k + 1,) pitch (rad) and plunge (chords) from the start, ``k <= steps``
        steps run; ``moment``: (k,) delivered moment coefficients; ``command``: (k,) actions in
        [-1, 1]; ``rewards``: (k,); ``termination``: the env's cause or ``None``; ``n_elements``.
    steps
        Length of the fixed window in steps.
    period
        Open-loop flutter period in semichords (cycles are counted in it).
    """
    ds = 2.0 / run["n_elements"]
    theta, plunge = _hold(run["theta"], steps + 1), _hold(run["h"], steps + 1)
    moment = np.zeros(steps)
    moment[: len(run["moment"])] = run["moment"]
    tail = max(int(round(TAIL_SEMICHORDS / ds)), 2)
    offset = float(np.mean(theta[-tail:]))
    struck = run["termination"] is not None
    command = np.asarray(run["command"])
    settle = None if struck else cycles_below(theta - offset, SUPPRESSED_PITCH, tail, ds, period)
    suppress = None if struck else cycles_below(theta, SUPPRESSED_PITCH, tail, ds, period)
    return {
        "return": float(np.sum(run["rewards"])),
        "rms_pitch": _rms(theta),
        "rms_plunge": _rms(plunge),
        "pitch_oscillation": 0.5 * float(np.ptp(theta[-tail:])),
        "pitch_offset": offset,
        "plunge_oscillation": 0.5 * float(np.ptp(plunge[-tail:])),
        "plunge_offset": float(np.mean(plunge[-tail:])),
        "cycles_to_settle": settle,
        "cycles_to_suppress": suppress,
        "rms_moment": _rms(moment),
        "peak_moment": float(np.max(np.abs(moment))) if moment.size else 0.0,
        "saturation": float(np.mean(np.abs(command) >= SATURATED)) if command.size else 0.0,
        "ground_strike": run["termination"] == "ground",
        "terminated": struck,
        "termination": run["termination"],
        "suppressed": suppress is not None,
    }


def _hold(x: np.ndarray, size: int) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return np.concatenate([x, np.full(size - len(x), x[-1])]) if len(x) < size else x[:size]


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else 0.0


def cycles_below(x: np.ndarray, threshold: float, hold: int, step: float, period: float) -> float | None:
    """Periods until ``|x|`` stays below ``threshold`` (samples ``step`` apart, ``period`` in the
    same unit); ``None`` unless it stays there through the last ``hold`` samples."""
    above = np.nonzero(np.abs(x) >= threshold)[0]
    if above.size == 0:
        return 0.0
    if above[-1] >= len(x) - hold:
        return None
    return (above[-1] + 1) * step / period


def summarize(episodes: list[dict]) -> dict:
    """Mean, standard deviation, minimum and maximum of each metric over episodes (seeds).

    Cycle counts are summarised over the episodes where they exist, with ``never`` counting the
    others; booleans become counts (``ground_strikes``, ``terminated``, ``suppressed``).
    """
    summary: dict = {"episodes": len(episodes)}
    for key in episodes[0]:
        values = [e[key] for e in episodes]
        if key == "termination":
            continue
        if isinstance(values[0], bool):
            summary["ground_strikes" if key == "ground_strike" else key] = int(sum(values))
            continue
        found = [float(v) for v in values if v is not None]
        stats = (
            {"mean": math.fsum(found) / len(found), "std": float(np.std(found)), "min": min(found), "max": max(found)}
            if found
            else {"mean": None, "std": None, "min": None, "max": None}
        )
        if key.startswith("cycles"):
            stats["never"] = len(values) - len(found)
        summary[key] = stats
    return summary
