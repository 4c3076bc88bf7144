"""Gust and turbulence fields: frozen vertical gusts convected with the stream, in free air and
near the ground (numba where hot).

A gust is frozen (Taylor): its velocity at a point ``X`` at time ``t`` depends on ``X - U t``
only, and the plate and its wake do not deform it (the linear gust model of Kussner and Sears).
In the paper's units (length one element, ``U = 1``) the field is tabulated once per run against
``eta``, the distance behind the gust's front (for a sinusoid: behind the crest of its phase
reference at the mid-chord), ``eta = front - X + t``, and read by bilinear interpolation.

Free air: ``w = w_g(eta)``, ``u = 0``, the same at every height.

Near the ground a uniform updraft would flow through the ground. The gust is then the frozen
vorticity of the free-air gust (``omega = dw_g/dX`` filling the half-plane above the ground)
together with its mirror image below, the same image construction that makes the ground a
streamline for the plate's vortices. For one Fourier component ``w_g = Re(W exp(i kappa X))``
the image adds the irrotational field whose potential decays upward and cancels the normal
velocity at Z = 0 (derivation in docs/validation.md)::

    w = Re(W exp(i kappa X)) (1 - exp(-|kappa| Z))
    u = Re(i sign(kappa) W exp(i kappa X)) exp(-|kappa| Z)

so ``w = 0`` on the ground exactly, the field is divergence-free, and it tends to the free-air
gust far above (for every gust of finite length). Long gusts are blocked by the ground: at
height ``Z`` only wavelengths shorter than about ``2 pi Z`` reach the plate as vertical
velocity, the rest turns into a horizontal gust. The tables hold this field on a grid in
``(eta, Z)``, computed by FFT of the free-air shape.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from flutter_env.params import (
    Gust,
    OneMinusCosineGust,
    SharpEdgedGust,
    SinusoidalGust,
    Turbulence,
)

__all__ = ["GustField", "no_gust", "gust_field", "gust_at", "add_gust", "turbulence_psd", "VON_KARMAN_A", "AHEAD"]

# Spacing of the tables along the stream, in element lengths: fine against the chord (N_el
# elements) so that interpolation costs well below the lattice's own error, and a sharp front
# is resolved within a quarter element.
TABLE_SPACING = 0.25
# Turbulence carries little energy at the element scale: half an element suffices and halves
# the table.
TURBULENCE_SPACING = 0.5
# Vertical spacing of the near-ground tables, in element lengths, up to this many chords above
# the elastic axis's rest height (the plate and its free wake stay well inside).
HEIGHT_SPACING = 0.5
HEIGHT_MARGIN = 1.0
# Chords of the near-ground field tabulated ahead of a gust's front and behind its end: the
# image's influence decays as 1/distance there, so a few heights suffice.
AHEAD = 4.0
# The lattice resolves disturbances no shorter than a few elements (its Nyquist wavelength is 2):
# turbulence is synthesised down to this wavelength, in element lengths, and no finer. At the
# default N_el = 20 that is a fifth of a chord; finer lattices resolve more of the spectrum.
SHORTEST_WAVELENGTH = 20.0
# von Karman's constant of the vertical spectrum (1.339 = sqrt(pi) Gamma(5/6) / Gamma(1/3))
VON_KARMAN_A = 1.339


class GustField(NamedTuple):
    """A tabulated gust (paper units). ``w[j, i]``, ``u[j, i]`` at ``eta_i = eta0 + i d_eta`` and
    height ``Z_j = j d_z`` (one row, ``d_z = 0``, in free air)."""

    on: bool
    periodic: bool  # eta wraps with the period (sinusoid, turbulence); else zero ahead, last value far behind
    front: float  # X of the front at t = 0 (eta = front - X + t)
    eta0: float
    d_eta: float
    d_z: float
    period: float
    w: np.ndarray  # (n_z, n_eta) vertical velocity per U
    u: np.ndarray  # (n_z, n_eta) horizontal velocity per U


def no_gust() -> GustField:
    """The field of still air (``on=False``; the kernels skip it)."""
    zero = np.zeros((1, 2))
    return GustField(False, False, 0.0, 0.0, 1.0, 0.0, 0.0, zero, zero.copy())


def turbulence_psd(omega: np.ndarray, turbulence: Turbulence) -> np.ndarray:
    """One-sided vertical-velocity spectrum ``Phi_w(Omega)`` (per rad/chord, in units of ``U^2``),
    ``Omega`` the spatial frequency in rad per chord; ``integral_0^inf Phi_w dOmega = intensity^2``."""
    omega = np.asarray(omega, dtype=float)
    sigma2, scale = turbulence.intensity**2, turbulence.scale_length
    x = scale * omega
    if turbulence.spectrum == "dryden":
        return sigma2 * scale / math.pi * (1.0 + 3.0 * x**2) / (1.0 + x**2) ** 2
    y = (VON_KARMAN_A * x) ** 2
    return sigma2 * scale / math.pi * (1.0 + 8.0 / 3.0 * y) / (1.0 + y) ** (11.0 / 6.0)


def _free_air(gust: Gust, n_elements: int) -> tuple[np.ndarray, float, bool]:
    """Samples of the free-air ``w_g / U`` from the front (``eta = 0``) on: ``(w, d_eta, periodic)``.

    Periodic samples hold one period and its first sample repeated at the end.
    """
    n = n_elements
    if isinstance(gust, SinusoidalGust):
        kappa = 2.0 * gust.reduced_frequency / n  # per element length
        period = 2.0 * math.pi / kappa
        count = math.ceil(period / TABLE_SPACING)
        eta = np.arange(count + 1) * (period / count)
        return gust.angle * np.sin(kappa * eta + gust.phase), period / count, True
    if isinstance(gust, Turbulence):
        period = gust.length * n
        count = 2 * math.ceil(period / TURBULENCE_SPACING / 2)
        j = np.arange(1, count // 2)
        omega = 2.0 * math.pi * j / period  # rad per element
        d_omega_chord = 2.0 * math.pi / period * n
        amplitude = np.sqrt(2.0 * turbulence_psd(omega * n, gust) * d_omega_chord)
        amplitude[omega > 2.0 * math.pi / SHORTEST_WAVELENGTH] = 0.0
        phases = np.random.default_rng(gust.seed).uniform(0.0, 2.0 * math.pi, j.size)
        spectrum = np.zeros(count // 2 + 1, dtype=complex)
        spectrum[1 : count // 2] = 0.5 * count * amplitude * np.exp(1j * phases)
        w = np.fft.irfft(spectrum, n=count)
        return np.append(w, w[0]), period / count, True
    if isinstance(gust, (SharpEdgedGust, OneMinusCosineGust)):
        eta = np.arange(math.ceil(_length(gust, n) / TABLE_SPACING) + 1) * TABLE_SPACING
        return _shape(gust, n, eta), TABLE_SPACING, False
    raise TypeError(f"unknown gust {gust!r}")


def _length(gust: SharpEdgedGust | OneMinusCosineGust, n_elements: int) -> float:
    """Length of a finite gust behind its front, in element lengths."""
    if isinstance(gust, SharpEdgedGust):
        return gust.length * n_elements
    return 2.0 * gust.gradient_length * n_elements


def _shape(gust: SharpEdgedGust | OneMinusCosineGust, n_elements: int, eta: np.ndarray) -> np.ndarray:
    """Free-air ``w_g / U`` of a finite gust at ``eta`` elements behind its front (0 ahead)."""
    inside = (eta >= 0.0) & (eta <= _length(gust, n_elements))
    if isinstance(gust, SharpEdgedGust):
        return np.where(inside, gust.angle, 0.0)
    ramp = 0.5 * gust.angle * (1.0 - np.cos(math.pi * eta / (gust.gradient_length * n_elements)))
    return np.where(inside, ramp, 0.0)


def _front(gust: Gust, n_elements: int, s_elastic_axis: float) -> float:
    """``X`` at t = 0 of the point from which ``eta`` is counted (paper units)."""
    mid_chord = 0.5 * n_elements - s_elastic_axis
    if isinstance(gust, (SinusoidalGust, Turbulence)):
        return mid_chord  # the phase is referred to the mid-chord
    leading_edge = -s_elastic_axis
    return leading_edge - gust.start * n_elements / 2.0  # the front reaches the leading edge at s = start


def gust_field(gust: Gust | None, n_elements: int, s_elastic_axis: float, height: float | None) -> GustField:
    """Tabulate ``gust`` for a plate of ``n_elements`` whose elastic axis lies ``s_elastic_axis``
    elements behind the leading edge, ``height`` chords above the ground (``None``: free air)."""
    if gust is None:
        return no_gust()
    w, d_eta, periodic = _free_air(gust, n_elements)
    front = _front(gust, n_elements, s_elastic_axis)
    if height is None:
        period = _period(w, d_eta, periodic)
        return GustField(True, periodic, front, 0.0, d_eta, 0.0, period, w[None, :], np.zeros((1, w.size)))
    n_z = int(math.ceil((height + HEIGHT_MARGIN) * n_elements / HEIGHT_SPACING)) + 1
    z = np.arange(n_z) * HEIGHT_SPACING
    if periodic:  # zero-mean and periodic: the Fourier factors apply exactly on the period
        w_table, u_table = _periodic_ground_field(w[:-1], d_eta, z)
        w_table = np.concatenate([w_table, w_table[:, :1]], axis=1)
        u_table = np.concatenate([u_table, u_table[:, :1]], axis=1)
        return GustField(True, True, front, 0.0, d_eta, HEIGHT_SPACING, _period(w, d_eta, True), w_table, u_table)
    assert isinstance(gust, (SharpEdgedGust, OneMinusCosineGust))  # the periodic gusts returned above
    pad = int(math.ceil(AHEAD * n_elements / d_eta))
    # tabulate as far behind the gust's end as ahead of its front: the image's field trails it
    nodes = (np.arange(w.size + 2 * pad) - pad) * d_eta
    w_table, u_table = _finite_ground_field(
        _shape(gust, n_elements, nodes), _shape(gust, n_elements, nodes + 0.5 * d_eta), d_eta, z
    )
    start = -pad * d_eta
    return GustField(True, False, front, start, d_eta, HEIGHT_SPACING, 0.0, w_table, u_table)


def _periodic_ground_field(samples: np.ndarray, d_eta: float, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Near-ground ``(w, u)`` of one period of a periodic free-air gust, by its Fourier series."""
    kappa = 2.0 * math.pi * np.fft.rfftfreq(samples.size, d=d_eta)  # wavenumber along eta = -X + const
    spectrum = np.fft.rfft(samples)
    decay = np.exp(-np.outer(z, kappa))
    w = np.fft.irfft(spectrum[None, :] * (1.0 - decay), n=samples.size, axis=1)
    # u = Re(i sign(kappa_X) W e^{i kappa_X X}) e^{-|kappa| Z}, and kappa_X = -kappa_eta
    u = np.fft.irfft(spectrum[None, :] * (-1j) * decay, n=samples.size, axis=1)
    w[0] = 0.0  # exactly impermeable (1 - e^0 = 0; this removes the FFT's round-off)
    return w, u


def _finite_ground_field(
    nodes: np.ndarray, cells: np.ndarray, d_eta: float, z: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Near-ground ``(w, u)`` of a gust of finite length at table nodes ``eta_i = eta_0 + i d_eta``
    (``nodes``: the free-air gust there), from the cells ``[eta_i, eta_i + d_eta]`` (``cells``:
    the free-air gust at their midpoints).

    In physical space the Fourier factors are the Poisson kernels of the half-plane: the image
    removes ``P_z * w_g`` from the vertical velocity, ``P_z(x) = z / (pi (x^2 + z^2))``, and adds
    the conjugate kernel's ``Q_z * w_g`` horizontally, ``Q_z(x) = x / (pi (x^2 + z^2))``. Both
    kernels are integrated exactly over each cell, and the convolution is linear (no periodic
    images), so a gust with a mean is exact too, and a front on a node stays sharp.
    """
    size = nodes.size
    offsets = np.arange(-size + 1, size) * d_eta  # eta_node - eta_cell_start
    upper, lower = offsets, offsets - d_eta
    w = np.empty((z.size, size))
    u = np.empty((z.size, size))
    for j, zj in enumerate(z):
        horizontal = (
            np.log((upper**2 + zj**2) / (lower**2 + zj**2)) / (2.0 * math.pi) if zj > 0 else _log_cells(upper, lower)
        )
        # along eta = -X the conjugate kernel changes sign with the axis, and so does u's formula
        u[j] = _convolve(cells, horizontal)
        if j == 0:
            w[j] = 0.0  # the ground: P_z tends to a delta, and the image cancels w_g exactly
        else:
            vertical = (np.arctan(upper / zj) - np.arctan(lower / zj)) / math.pi
            w[j] = nodes - _convolve(cells, vertical)
    return w, u


def _log_cells(upper: np.ndarray, lower: np.ndarray) -> np.ndarray:
    """The conjugate kernel's cell integrals on the ground, ``ln|upper/lower| / pi``; the two cells
    that touch the node (a zero end) carry the principal value's finite part, zero."""
    with np.errstate(divide="ignore"):
        value = np.log(np.abs(upper) / np.abs(lower)) / math.pi
    value[~np.isfinite(value)] = 0.0
    return value


def _convolve(samples: np.ndarray, kernel: np.ndarray) -> np.ndarray:
    """``out[i] = sum_k samples[k] kernel[i - k + n - 1]`` for ``i < n`` (linear, by FFT)."""
    from scipy.signal import fftconvolve

    n = samples.size
    return fftconvolve(samples, kernel, mode="full")[n - 1 : 2 * n - 1]


def _period(w: np.ndarray, d_eta: float, periodic: bool) -> float:
    return (w.size - 1) * d_eta if periodic else 0.0


@njit(cache=True)
def gust_at(field: GustField, x: float, z: float, t: float) -> tuple[float, float]:
    """Gust velocity ``(u, w)`` per U at ``(x, z)`` and time ``t`` (paper units)."""
    eta = field.front - x + t
    n_eta = field.w.shape[1]
    if field.periodic:
        eta -= field.period * math.floor((eta - field.eta0) / field.period)
    elif eta < field.eta0:
        return 0.0, 0.0  # ahead of the front
    position = (eta - field.eta0) / field.d_eta
    i = int(position)
    if i >= n_eta - 1:
        i, a = n_eta - 2, 1.0  # far behind the front: the last value
    else:
        a = position - i
    if field.w.shape[0] == 1:
        row = field.w[0]
        return 0.0, row[i] + a * (row[i + 1] - row[i])
    height = max(z, 0.0) / field.d_z
    j = int(height)
    if j >= field.w.shape[0] - 1:
        j, b = field.w.shape[0] - 2, 1.0
    else:
        b = height - j
    w0 = field.w[j, i] + a * (field.w[j, i + 1] - field.w[j, i])
    w1 = field.w[j + 1, i] + a * (field.w[j + 1, i + 1] - field.w[j + 1, i])
    u0 = field.u[j, i] + a * (field.u[j, i + 1] - field.u[j, i])
    u1 = field.u[j + 1, i] + a * (field.u[j + 1, i + 1] - field.u[j + 1, i])
    return u0 + b * (u1 - u0), w0 + b * (w1 - w0)


@njit(cache=True)
def add_gust(field: GustField, x: np.ndarray, z: np.ndarray, t: float, u: np.ndarray, w: np.ndarray) -> None:
    """Add the gust velocity at the points ``(x, z)`` (shape ``(n,)``, paper units) at time ``t`` to ``(u, w)``."""
    for i in range(x.shape[0]):
        du, dw = gust_at(field, x[i], z[i], t)
        u[i] += du
        w[i] += dw
