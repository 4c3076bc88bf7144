"""Matplotlib frames of the plate, its wake and the ground (used by the environment's render)."""

from __future__ import annotations

import math

import numpy as np

from flutter_env.simulation import Simulation

__all__ = ["draw_frame"]

VIEW = (-1.0, 8.0)  # chords shown behind the elastic axis
# Gust arrows: an arrow one chord long stands for this velocity over U (a 0.05 rad gust is half a
# chord), on rows at these fractions of the height below and above the elastic axis (free air:
# these heights in chords).
GUST_ARROW_SCALE = 0.1
GUST_ROWS = (-0.5, 0.8)
GUST_ROWS_FREE = (-0.6, 0.6)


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
    if sim.config.gust.on:  # the gust on two rows of arrows, under and over the plate
        x, z = np.meshgrid(np.linspace(VIEW[0] + 0.25, VIEW[1] - 0.25, 18), z_ref + np.array(GUST_ROWS) * z_ref)
        if not ground:
            z = np.broadcast_to(np.array(GUST_ROWS_FREE)[:, None], x.shape)
        u, w = sim.gust_velocity(x, z)
        ax.quiver(x, z, u, w, color="tab:green", angles="xy", scale_units="xy", scale=GUST_ARROW_SCALE, width=0.003)
        ax.text(
            VIEW[0] + 0.1, z.max() + 0.1, f"gust (arrow of 1 c = {GUST_ARROW_SCALE:g} U)", color="tab:green", fontsize=7
        )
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
