"""Signal analysis for flutter: modal damping fits, LCO amplitudes, critical speeds.

Pure functions on arrays; they know nothing of the simulation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "ModalFit",
    "matrix_pencil",
    "growth_rate",
    "oscillation_amplitudes",
    "lco_amplitude",
    "critical_speed_eq12",
    "CrossingFit",
    "zero_crossing",
    "WorkPerCycle",
    "upward_crossings",
    "period_in_samples",
    "last_cycle",
    "work_per_cycle",
]


@dataclass(frozen=True)
class ModalFit:
    """Modes ``x(t) = sum_j Re(c_j exp((rate_j + i omega_j) t))`` fitted to a sampled signal."""

    rate: np.ndarray  # growth rates (negative: decaying), per unit time
    omega: np.ndarray  # angular frequencies, per unit time, >= 0
    amplitude: np.ndarray  # |c_j| at t = 0 of the fitted window
    residual: float  # RMS misfit relative to the signal's RMS


def matrix_pencil(
    signal: np.ndarray, dt: float, n_modes: int = 4, pencil: float = 1.0 / 3.0, max_samples: int = 500
) -> ModalFit:
    """Fit ``n_modes`` damped complex exponentials (``2 n_modes`` real poles) by the matrix pencil
    method (Hua & Sarkar 1990).

    Parameters
    ----------
    signal : ndarray
        Uniformly sampled real signal.
    dt : float
        Sampling interval.
    n_modes : int
        Number of oscillatory modes sought (each a complex-conjugate pole pair).
    pencil : float
        Pencil parameter as a fraction of the signal length.
    max_samples : int
        Longer signals are decimated to at most this many samples (the SVD costs the cube); the
        caller must sample well above the frequencies of interest, as any time-step history does.
    """
    x = np.asarray(signal, dtype=float)
    stride = -(-x.size // max_samples)
    x, dt = x[::stride], dt * stride
    n = x.size
    order = 2 * n_modes
    rows = int(n * pencil)
    if rows <= order or n - rows <= order:
        raise ValueError(f"matrix_pencil: {n} samples are too few for {n_modes} modes")
    hankel = np.lib.stride_tricks.sliding_window_view(x, rows + 1)
    _, sv, vt = np.linalg.svd(hankel, full_matrices=False)
    v = vt[:order].T
    v1, v2 = v[:-1], v[1:]
    poles = np.linalg.eigvals(np.linalg.pinv(v1) @ v2)
    logs = np.log(poles.astype(complex)) / dt
    basis = np.exp(np.outer(np.arange(n) * dt, logs))
    coeffs, *_ = np.linalg.lstsq(basis, x.astype(complex), rcond=None)
    fit = (basis @ coeffs).real
    residual = float(np.sqrt(np.mean((fit - x) ** 2)) / max(np.sqrt(np.mean(x**2)), 1e-300))
    keep = logs.imag >= 0  # one of each conjugate pair (real poles kept as they are)
    amplitude = np.abs(coeffs[keep]) * np.where(logs.imag[keep] > 0, 2.0, 1.0)
    return ModalFit(rate=logs.real[keep], omega=logs.imag[keep], amplitude=amplitude, residual=residual)


def growth_rate(signal: np.ndarray, dt: float, n_modes: int = 2, min_share: float = 0.05) -> float:
    """Growth rate of the least-damped oscillatory mode carrying at least ``min_share`` of the amplitude."""
    fit = matrix_pencil(signal, dt, n_modes)
    oscillatory = fit.omega > 1e-9
    if not np.any(oscillatory):
        raise ValueError("growth_rate: no oscillatory mode found in the signal")
    share = fit.amplitude / fit.amplitude[oscillatory].sum()
    usable = oscillatory & (share >= min_share)
    return float(fit.rate[usable].max())


def oscillation_amplitudes(signal: np.ndarray) -> np.ndarray:
    """Half the peak-to-peak height of each oscillation between successive maxima."""
    x = np.asarray(signal, dtype=float)
    interior = x[1:-1]
    maxima = np.nonzero((interior > x[:-2]) & (interior >= x[2:]))[0] + 1
    amplitudes = []
    for a, b in zip(maxima[:-1], maxima[1:]):
        lo = x[a:b].min()
        amplitudes.append(0.5 * (0.5 * (x[a] + x[b]) - lo))
    return np.asarray(amplitudes)


def lco_amplitude(signal: np.ndarray, cycles: int = 10, tolerance: float = 2e-3) -> tuple[float, bool]:
    """Amplitude of a limit cycle from the last ``cycles`` oscillations, and whether it is steady.

    Steady means the mean amplitude of the last ``cycles`` oscillations differs from that of the
    ``cycles`` before by less than ``tolerance`` (relative).
    """
    amps = oscillation_amplitudes(signal)
    if amps.size < 2 * cycles:
        return (float(amps.mean()) if amps.size else 0.0), False
    last = amps[-cycles:].mean()
    before = amps[-2 * cycles : -cycles].mean()
    return float(last), bool(abs(last - before) <= tolerance * abs(last))


def critical_speed_eq12(v1: float, amplitude1: float, v2: float, amplitude2: float) -> float:
    """Eq. (12): onset speed of a supercritical Hopf bifurcation from two LCOs (amplitude^2 ~ V - V_c)."""
    a1, a2 = amplitude1**2, amplitude2**2
    if a1 == a2:
        raise ValueError("critical_speed_eq12: the two LCO amplitudes must differ")
    return (a2 * v1 - a1 * v2) / (a2 - a1)


@dataclass(frozen=True)
class CrossingFit:
    """Zero of a straight line fitted to (speed, growth rate), with its standard error."""

    V_c: float
    uncertainty: float
    slope: float


def zero_crossing(speeds: np.ndarray, rates: np.ndarray) -> CrossingFit:
    """Least-squares line through the growth rates and its zero, with a delta-method error."""
    v = np.asarray(speeds, dtype=float)
    r = np.asarray(rates, dtype=float)
    if v.size < 2:
        raise ValueError("zero_crossing: need at least two speeds")
    design = np.column_stack([np.ones_like(v), v - v.mean()])
    coef, res, *_ = np.linalg.lstsq(design, r, rcond=None)
    b0, b1 = coef
    if b1 == 0:
        raise ValueError("zero_crossing: the growth rate does not change with speed")
    v_c = v.mean() - b0 / b1
    dof = v.size - 2
    if dof > 0:
        s2 = float(np.sum((design @ coef - r) ** 2)) / dof
        cov = s2 * np.linalg.inv(design.T @ design)
        grad = np.array([-1.0 / b1, b0 / b1**2])
        err = float(np.sqrt(grad @ cov @ grad))
    else:
        err = float("nan")
    return CrossingFit(V_c=float(v_c), uncertainty=err, slope=float(b1))


@dataclass(frozen=True)
class WorkPerCycle:
    """Work done on the plate by the air over one cycle, per ``rho U^2 c^2 / 2`` (h in chords).

    ``lift``: the normal force on the plunge, ``-closed integral C_n cos(theta) dh`` (h down);
    ``moment``: ``closed integral C_m d(theta)``. Positive work feeds the motion.
    """

    lift: float
    moment: float

    @property
    def net(self) -> float:
        return self.lift + self.moment


def upward_crossings(signal: np.ndarray) -> np.ndarray:
    """Indices ``i`` where the signal crosses its mean upward between samples ``i`` and ``i + 1``
    (the mean, not zero: near the ground a limit cycle oscillates about a nose-up offset)."""
    x = np.asarray(signal, dtype=float)
    x = x - x.mean()
    return np.nonzero((x[:-1] < 0) & (x[1:] >= 0))[0]


def period_in_samples(signal: np.ndarray) -> float:
    """Mean spacing of the upward mean crossings."""
    up = upward_crossings(signal)
    if up.size < 2:
        raise ValueError("period_in_samples: fewer than two oscillations")
    return float(np.mean(np.diff(up)))


def last_cycle(theta: np.ndarray) -> slice:
    """Samples of the last complete oscillation of ``theta`` (between upward mean crossings)."""
    up = upward_crossings(theta)
    if up.size < 2:
        raise ValueError("last_cycle: fewer than two oscillations")
    return slice(int(up[-2]) + 1, int(up[-1]) + 2)


def work_per_cycle(h: np.ndarray, theta: np.ndarray, cn: np.ndarray, cm: np.ndarray) -> WorkPerCycle:
    """Trapezoidal work integrals over the samples given (one closed cycle)."""
    h, theta, cn, cm = (np.asarray(a, dtype=float) for a in (h, theta, cn, cm))
    force = cn * np.cos(theta)
    lift = -float(np.sum(0.5 * (force[1:] + force[:-1]) * np.diff(h)))
    moment = float(np.sum(0.5 * (cm[1:] + cm[:-1]) * np.diff(theta)))
    return WorkPerCycle(lift, moment)
