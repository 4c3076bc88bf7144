"""Theodorsen's frequency-domain theory: C(k), harmonic loads and the flutter solution.

This is the independent linear reference for the time-domain model, with the paper's Eqs. (5)-(6)
written as in Theodorsen & Garrick (1940) and Hodges & Pierce (2002, Sec. 5.4): h positive down in
semichords, theta nose up, reduced frequency ``k = b omega / U``.

Run ``python -m flutter_env.theodorsen --json`` for the flutter point of a plate.
"""

from __future__ import annotations

import argparse
import json
import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import hankel2, jv

from flutter_env.params import Plate

__all__ = [
    "theodorsen_function",
    "harmonic_loads",
    "FlutterSolution",
    "VgData",
    "vg_analysis",
    "flutter_solution",
]


def theodorsen_function(k: np.ndarray | float) -> np.ndarray | complex:
    """Theodorsen's function ``C(k) = H1(k) / (H1(k) + i H0(k))`` (Hankel functions of the 2nd kind)."""
    k = np.asarray(k, dtype=float)
    if np.any(k <= 0):
        raise ValueError("theodorsen_function: the reduced frequency k must be positive")
    h1 = hankel2(1, k)
    h0 = hankel2(0, k)
    c = h1 / (h1 + 1j * h0)
    return c if c.ndim else complex(c)


def sears_function(k: np.ndarray | float) -> np.ndarray | complex:
    """Sears' function ``S(k) = [J0(k) - i J1(k)] C(k) + i J1(k)``: the lift of a flat plate in a
    sinusoidal vertical gust, ``C_l = 2 pi (w_g / U) S(k)``, with the gust's phase referred to the
    mid-chord (``w_g = w0 e^{i k s}`` there)."""
    k = np.asarray(k, dtype=float)
    c = np.asarray(theodorsen_function(k))
    s = (jv(0, k) - 1j * jv(1, k)) * c + 1j * jv(1, k)
    return s if s.ndim else complex(s)


def kussner_function(s: np.ndarray | float) -> np.ndarray | float:
    """Kussner's function ``psi(s)``, exactly: the lift of a flat plate entering a sharp-edged gust
    whose front reaches the leading edge at ``s = 0``, ``C_l = 2 pi (w_g / U) psi(s)``.

    The indicial response of the causal transfer function ``S(k) e^{-i k}`` (Sears' function with
    the phase moved from the mid-chord to the leading edge):
    ``psi(s) = (2/pi) int_0^inf Re(S(k) e^{-ik}) sin(k s) / k dk``, evaluated with QUADPACK's
    Fourier-integral rule (QAWF) on ``[1e-8, inf)``.
    """
    values = np.atleast_1d(np.asarray(s, dtype=float))
    out = np.zeros_like(values)

    def real_part(k: float) -> float:
        return float(np.real(sears_function(k) * np.exp(-1j * k))) / k

    for i, si in enumerate(values):
        if si > 0:
            value, _ = quad(real_part, KUSSNER_LOWER, np.inf, weight="sin", wvar=si, limlst=200)
            # the part below KUSSNER_LOWER: Re(...)/k ~ 1/k there, so it adds s * KUSSNER_LOWER
            out[i] = 2.0 / math.pi * (value + si * KUSSNER_LOWER)
    return out if np.ndim(s) else float(out[0])


def harmonic_loads(k: float, a: float, plunge: complex = 0.0, pitch: complex = 0.0) -> tuple[complex, complex]:
    """Complex amplitudes of ``C_l`` and ``C_m`` (about the elastic axis) for harmonic motion.

    Parameters
    ----------
    k : float
        Reduced frequency ``b omega / U``.
    a : float
        Elastic-axis position aft of mid-chord in semichords (the pitch axis and moment reference).
    plunge : complex
        Plunge amplitude ``h/b`` (positive down), motion ``Re(plunge e^{i omega t})``.
    pitch : complex
        Pitch amplitude in radians (nose up).

    Returns
    -------
    (complex, complex)
        ``C_l = L/(rho U^2 b)`` (positive up) and ``C_m = M/(2 rho U^2 b^2)`` (nose up).
    """
    ck = theodorsen_function(k)
    ik = 1j * k
    # time derivative per reduced time s = U t / b is multiplication by ik
    h1, h2 = ik * plunge, ik * ik * plunge
    a1, a2 = ik * pitch, ik * ik * pitch
    downwash = h1 + pitch + (0.5 - a) * a1  # at the three-quarter chord
    lift = np.pi * (h2 + a1 - a * a2) + 2 * np.pi * ck * downwash
    moment = 0.5 * np.pi * (a * h2 - (0.5 - a) * a1 - (0.125 + a * a) * a2) + np.pi * (a + 0.5) * ck * downwash
    return complex(lift), complex(moment)


def _flutter_matrix_coefficients(plate: Plate, k: float) -> tuple[complex, complex, complex]:
    """Coefficients of the quadratic in ``X = (omega_theta/omega)^2 (1 + i g)`` from Eqs. (5)-(6)."""
    ck = cast(complex, theodorsen_function(k))  # a scalar for a scalar k
    l_h = 1.0 - 2j * ck / k
    l_theta = 0.5 - 1j * (1.0 + 2.0 * ck) / k - 2.0 * ck / k**2
    m_h = 0.5
    m_theta = 0.375 - 1j / k
    mu, s2, r2, a, x0 = plate.mu, plate.sigma**2, plate.r2, plate.a, plate.x0
    ea = 0.5 + a
    # A11 = mu (1 - s2 X) + l_h ; A22 = mu r2 (1 - X) + rest22 ; off-diagonal constants
    a11_0, a11_1 = mu + l_h, -mu * s2
    a22_0, a22_1 = mu * r2 + m_theta - (l_theta + m_h) * ea + l_h * ea**2, -mu * r2
    a12 = mu * x0 + l_theta - l_h * ea
    a21 = mu * x0 + m_h - l_h * ea
    # (a11_0 + a11_1 X)(a22_0 + a22_1 X) - a12 a21 = 0
    return a11_1 * a22_1, a11_0 * a22_1 + a11_1 * a22_0, a11_0 * a22_0 - a12 * a21


@dataclass(frozen=True)
class VgData:
    """V-g data: for each reduced frequency, the two branches' speed, frequency ratio and damping."""

    k: np.ndarray
    reduced_speed: np.ndarray  # (n_k, 2)
    omega_ratio: np.ndarray  # omega_theta / omega, (n_k, 2)
    damping: np.ndarray  # required structural damping g, (n_k, 2); flutter where it crosses 0 upward


# Kussner's integral starts here: below, S(k) e^{-ik} = 1 + O(k log k) and the integrand is s
KUSSNER_LOWER = 1e-8
# |g| below which a bracketed sign change is a zero of the damping (brentq's zeros reach 1e-12;
# the poles it also brackets have |g| of order 1 or more)
ZERO_DAMPING = 1e-8


@dataclass(frozen=True)
class FlutterSolution:
    """Theodorsen's flutter point: critical reduced speed, reduced frequency, frequency ratio."""

    V_c: float
    k: float
    omega_ratio: float

    @property
    def frequency_ratio(self) -> float:
        """``omega_f / omega_theta``."""
        return 1.0 / self.omega_ratio


def _branches(plate: Plate, k: float) -> tuple[np.ndarray, np.ndarray]:
    c2, c1, c0 = _flutter_matrix_coefficients(plate, k)
    roots = np.roots([c2, c1, c0])
    roots = roots[np.argsort(roots.real)]
    ratio = np.sqrt(np.abs(roots.real))
    damping = roots.imag / roots.real
    return ratio, damping


def vg_analysis(plate: Plate, k: np.ndarray | None = None) -> VgData:
    """Solve the flutter determinant on a grid of reduced frequencies (the V-g method)."""
    k = np.geomspace(0.05, 2.0, 400) if k is None else np.asarray(k, dtype=float)
    ratios = np.empty((k.size, 2))
    damping = np.empty((k.size, 2))
    for i, ki in enumerate(k):
        ratios[i], damping[i] = _branches(plate, float(ki))
    speed = 1.0 / (k[:, None] * ratios)
    return VgData(k=k, reduced_speed=speed, omega_ratio=ratios, damping=damping)


def flutter_solution(plate: Plate | None = None) -> FlutterSolution:
    """Lowest flutter speed: the zero crossing of ``g`` on either branch with the largest ``k``.

    Raises
    ------
    ValueError
        If no branch becomes unstable for ``0.02 < k < 5``.
    """
    plate = plate or Plate()
    data = vg_analysis(plate, np.geomspace(0.02, 5.0, 800))
    best: FlutterSolution | None = None
    for branch in range(2):
        g = data.damping[:, branch]
        # decreasing k is increasing speed: flutter where g turns positive as k falls
        crossings = np.nonzero((g[1:] <= 0) & (g[:-1] > 0) | (g[1:] > 0) & (g[:-1] <= 0))[0]
        for i in crossings:

            def g_of(k: float, b: int = branch) -> float:
                return float(_branches(plate, k)[1][b])

            kc = brentq(g_of, data.k[i], data.k[i + 1], xtol=1e-13)
            ratio = float(_branches(plate, kc)[0][branch])
            # g = Im/Re also changes sign through a pole where a root's real part passes zero
            # (the speed 1/(k ratio) then diverges): that is no flutter point
            if not abs(g_of(kc)) < ZERO_DAMPING or not ratio > 0:
                continue
            candidate = FlutterSolution(V_c=1.0 / (kc * ratio), k=kc, omega_ratio=ratio)
            if best is None or candidate.V_c < best.V_c:
                best = candidate
    if best is None:
        raise ValueError(f"no flutter found for {plate} with 0.02 < k < 5")
    return best


def main(argv: list[str] | None = None) -> int:
    defaults = Plate()
    parser = argparse.ArgumentParser(
        prog="python -m flutter_env.theodorsen",
        description="Theodorsen's flutter solution of a plunge-pitch flat plate (no ground).",
    )
    for name in ("mu", "sigma", "r2", "a", "x0"):
        parser.add_argument(f"--{name}", type=float, default=getattr(defaults, name))
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    try:
        plate = Plate(mu=args.mu, sigma=args.sigma, r2=args.r2, a=args.a, x0=args.x0)
        sol = flutter_solution(plate)
    except ValueError as err:
        parser.error(str(err))
    if args.json:
        print(json.dumps({"V_c": sol.V_c, "k": sol.k, "omega_ratio": sol.omega_ratio}))
    else:
        print(f"V_c = {sol.V_c:.4f}   k = {sol.k:.4f}   omega_theta/omega_f = {sol.omega_ratio:.4f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
