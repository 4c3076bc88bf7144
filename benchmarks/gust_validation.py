"""Gust validation tables and the 1 - cos response figure for docs/validation.md (prints Markdown).

    python benchmarks/gust_validation.py [--out docs/figures]

Kussner: lift of a level plate entering a sharp-edged gust against the exact Kussner function
(flutter_env.theodorsen.kussner_function), N_el = 10, 20, 40. Sears: lift amplitude and phase in
a sinusoidal gust (phase referred to the mid-chord) against Sears' function, N_el = 20, 40.
Ground: lift at H = 0.5 per unit free-air gust and per unit local vertical gust, against free
air. Figure: the open-loop plate (V = 1.8, below the flutter speed at both heights) in a 1 - cos
gust of 0.02 rad and gradient length 2 chords, far from and 0.5 chord above the ground (about 30 s).
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from flutter_env import Flow, InitialState, Simulation, cli
from flutter_env.params import OneMinusCosineGust, SharpEdgedGust
from flutter_env.plots import COLUMN_WIDTH, figure, save, styled
from flutter_env.stability import sinusoidal_gust_lift
from flutter_env.theodorsen import kussner_function, sears_function


def held(gust, n_elements: int, height: float | None = None) -> Simulation:
    flow = Flow(n_elements=n_elements, height=height, initial=InitialState(theta=0.0), gust=gust)
    return Simulation(flow=flow, motion=lambda s: (0.0, 0.0, 0.0, 0.0))


def kussner_table() -> str:
    """Markdown: the lift entering a sharp-edged gust against Kussner's function."""
    points = (1.0, 2.0, 2.2, 3.0, 4.0, 10.0, 20.0)
    runs = {}
    for n in (10, 20, 40):
        history = held(SharpEdgedGust(0.01), n).run(int(21 * n / 2))
        runs[n] = (history.s, history.cn / (2 * math.pi * 0.01))
    lines = ["| s | Kussner psi(s) | UVLM N_el = 10 | N_el = 20 | N_el = 40 |", "|---|---|---|---|---|"]
    for s in points:
        exact = kussner_function(s)
        cells = []
        for n in (10, 20, 40):
            times, lift = runs[n]
            cells.append(f"{np.interp(s, times, lift) / exact - 1:+.2%}")
        lines.append(f"| {s:g} | {exact:.4f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def sears_row(k: float, n: int) -> tuple[float, float]:
    ratio = sinusoidal_gust_lift(k, n_elements=n) / (2 * math.pi * sears_function(k))
    return abs(ratio) - 1, math.degrees(np.angle(ratio))


def sears_table() -> str:
    """Markdown: the lift in a sinusoidal gust against Sears' function."""
    lines = [
        "| k | abs(S) | arg S (deg) | amplitude N_el = 20 | phase N_el = 20 | amplitude N_el = 40 | phase N_el = 40 |",
        "|---|---|---|---|---|---|---|",
    ]
    for k in (0.1, 0.5, 1.0):
        sears = sears_function(k)
        cells = []
        for n in (20, 40):
            amplitude, phase = sears_row(k, n)
            cells += [f"{amplitude:+.2%}", f"{phase:+.2f} deg"]
        lines.append(f"| {k:g} | {abs(sears):.4f} | {math.degrees(np.angle(sears)):+.2f} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def lift_amplitude(k: float, height: float | None) -> float:
    return abs(sinusoidal_gust_lift(k, angle=0.001, height=height, periods=6.0, settle=3.0))


def ground_table() -> str:
    """Markdown: the lift at H = 0.5 in a sinusoidal gust against free air's."""
    lines = [
        "| k | vertical gust left at H = 0.5 | lift at H = 0.5 / free air, per free-air gust | per local gust |",
        "|---|---|---|---|",
    ]
    for k in (0.05, 0.1, 0.2, 0.5):
        local = 1.0 - math.exp(-2 * k * 0.5)
        ratio = lift_amplitude(k, 0.5) / lift_amplitude(k, None)
        lines.append(f"| {k:g} | {local:.3f} | {ratio:.3f} | {ratio / local:.3f} |")
    return "\n".join(lines)


RESPONSE_VIEW = 200.0  # semichords shown: the response has died out by then


@styled
def response_figure(out: Path) -> None:
    gust = OneMinusCosineGust(0.02, 2.0, start=2.0)
    fig, grid = figure(COLUMN_WIDTH, 4.2, 3, 1, sharex=True)
    axes = grid[:, 0]
    for height, label in ((None, "no ground"), (0.5, "H = 0.5 c")):
        flow = Flow(reduced_speed=1.8, height=height, initial=InitialState(theta=0.0), gust=gust)
        sim = Simulation(flow=flow)
        axis_height = 0.0 if height is None else height
        w = []
        for _ in range(3000):
            sim.step()
            w.append(sim.gust_velocity(np.zeros(1), np.array([axis_height - sim.state[0]]))[1][0])
        history = sim.history
        axes[0].plot(history.s[1:], w, label=label)
        axes[1].plot(history.s, history.theta, label=label)
        axes[2].plot(history.s, history.h, label=label)
    axes[0].set(ylabel="gust angle $w_g/U$\nat the axis (rad)")
    axes[1].set(ylabel=r"pitch $\theta$ (rad)")
    axes[2].set(ylabel="plunge $h$ (chords)", xlabel="reduced time $s$ (semichords)", xlim=(0, RESPONSE_VIEW))
    axes[0].legend(loc="upper right")
    axes[0].set_title("Open loop, V = 1.8: a 1 $-$ cos gust of 0.02 rad\nand gradient length $\\ell_g$ = 2 chords")
    save(fig, out / "gust_response")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("docs/figures"), help="folder for gust_response.png/.pdf")
    args = parser.parse_args(argv)
    cli.output_folder(parser, args.out)
    start = time.perf_counter()
    print("**Kussner** (sharp-edged gust, front at the leading edge at s = 0), C_l / (2 pi w_g/U) - psi:\n")
    print(kussner_table())
    print("\n**Sears** (sinusoidal gust, phase at the mid-chord), lift against 2 pi (w_g/U) S(k):\n")
    print(sears_table())
    print("\n**Near the ground** (sinusoidal gust, level plate), lift amplitude over free air's at the same k:\n")
    print(ground_table())
    response_figure(args.out)
    print(f"\n(figure {args.out / 'gust_response.png'}; {time.perf_counter() - start:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
