"""Matplotlib frames of the plate, its wake and the ground (used by the environment's render)."""

from __future__ import annotations

import math

import numpy as np

from flutter_env.simulation import Simulation

__all__ = ["draw_frame"]

VIEW = (-1.0, 8.0)  # chords shown behind the elastic axis


def draw_frame(figure, sim: Simulation, interactive: bool = False):
    """Draw the present state into ``figure`` (created when ``None``); return it and an RGB array."""
    if figure is None:
        if interactive:
            import matplotlib.pyplot as plt

            figure = plt.figure(figsize=(8, 3), dpi=80)
        else:  # off-screen: no pyplot, no global state
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            figure = Figure(figsize=(8, 3), dpi=80)
            FigureCanvasAgg(figure)
    figure.clear()
    ax = figure.add_subplot(1, 1, 1)
    plate = sim.plate_points(2)
    wake = sim.wake_positions
    gamma = sim.wake_circulation
    shown = (wake[:, 0] > VIEW[0]) & (wake[:, 0] < VIEW[1])
    wake, gamma = wake[shown], gamma[shown]
    colours = np.where(gamma >= 0, "tab:blue", "tab:red")  # clockwise blue, counter-clockwise red
    strength = np.abs(gamma) / max(np.abs(gamma).max(initial=0.0), 1e-300)
    ax.scatter(wake[:, 0], wake[:, 1], s=4 + 26 * np.sqrt(strength), c=colours, linewidths=0)
    ax.plot(plate[:, 0], plate[:, 1], color="black", lw=3)
    ground = sim.flow.height is not None
    z_ref = sim.flow.height if ground else 0.0
    if ground:
        ax.axhline(0.0, color="saddlebrown", lw=2)
        ax.fill_between(VIEW, -0.3, 0.0, color="burlywood", alpha=0.5)
        ax.set_ylim(-0.3, 2 * z_ref + 0.4)
    else:
        ax.set_ylim(-1.0, 1.0)
    ax.set_xlim(*VIEW)
    ax.set_aspect("equal")
    h, _, theta, _ = sim.state
    ax.set_title(
        f"s = {sim.reduced_time:7.1f}   h = {h:+.3f} c   theta = {math.degrees(theta):+6.2f} deg   "
        f"V = {sim.flow.reduced_speed:.3f}   H = {sim.flow.height if ground else 'inf'}",
        fontsize=9,
    )
    ax.set_xlabel("X / c")
    ax.set_ylabel("Z / c")
    figure.tight_layout()
    if interactive:
        import matplotlib.pyplot as plt

        plt.pause(0.001)
    figure.canvas.draw()
    image = np.asarray(figure.canvas.buffer_rgba())[..., :3].copy()
    return figure, image
