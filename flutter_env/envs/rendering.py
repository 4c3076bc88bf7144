"""Frames of the plate, its wake and the ground (used by the environment's render).

The figure, the axes, the ground and the legend are drawn once into a background; each frame
restores it and redraws only the moving artists (Matplotlib's blitting), which keeps a 640x240
frame at a few milliseconds instead of a full redraw of the figure.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from flutter_env.simulation import Simulation

__all__ = ["PlateRenderer"]

VIEW = (-1.0, 8.0)  # chords shown behind the elastic axis
# 640 x 240 pixels: the aspect of the 9-chord view over a ground strip and twice the height.
SIZE_INCHES = (8.0, 3.0)
DPI = 80
AXES = (0.075, 0.17, 0.9, 0.72)  # left, bottom, width, height in figure fractions: room for labels only
GROUND_SHOWN = 0.3  # chords of ground drawn below Z = 0 while the plate stays within the view
# Gust arrows: an arrow one chord long stands for this velocity over U (a 0.05 rad gust is half a
# chord), on rows at these fractions of the height below and above the elastic axis (free air:
# these heights in chords).
GUST_ARROW_SCALE = 0.1
GUST_ROWS = (-0.5, 0.8)
GUST_ROWS_FREE = (-0.6, 0.6)
GUST_COLUMNS = 18
# Wake vortices are drawn with an area growing as sqrt(|Gamma|) relative to the strongest shown,
# so the rolled-up cores stand out without hiding the weak sheet.
MARKER_AREA = (4.0, 26.0)
CLOCKWISE, COUNTER_CLOCKWISE = "tab:blue", "tab:red"  # Gamma >= 0 and Gamma < 0


# Matplotlib's backends that draw into no window: a human render_mode shows nothing with them.
NON_INTERACTIVE = {"agg", "pdf", "ps", "svg", "pgf", "cairo", "template"}


class PlateRenderer:
    """Draws a :class:`Simulation` into RGB frames of 640 x 240 pixels.

    Parameters
    ----------
    sim
        The simulation whose plate, wake and (if any) ground and gust are drawn; its flow fixes
        the view (the ground and the height do not change within an episode).
    interactive
        ``True`` opens a pyplot window (``render_mode="human"``: needs a GUI backend and a
        display); ``False`` draws off-screen with Agg and no pyplot state.
    """

    def __init__(self, sim: Simulation, interactive: bool = False) -> None:
        try:
            import matplotlib
        except ImportError:
            raise ImportError('rendering needs matplotlib: pip install -e ".[plots]"') from None
        if interactive:
            import matplotlib.pyplot as plt

            if matplotlib.get_backend().lower() in NON_INTERACTIVE:
                warnings.warn(
                    f"render_mode='human' draws nothing with Matplotlib's {matplotlib.get_backend()!r} backend (no "
                    "display or no GUI toolkit): run under a display (xvfb-run on a headless machine) with Tk "
                    "(python3-tk) or `pip install pyqt6`, or use render_mode='rgb_array'",
                    RuntimeWarning,
                    stacklevel=4,
                )
            self.figure = plt.figure(figsize=SIZE_INCHES, dpi=DPI)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg
            from matplotlib.figure import Figure

            self.figure = Figure(figsize=SIZE_INCHES, dpi=DPI)
            FigureCanvasAgg(self.figure)
        self.interactive = interactive
        self.flow = sim.flow
        self._gust = bool(sim.config.gust.on)
        ax = self.figure.add_axes(AXES)
        self.ax = ax
        height = sim.flow.height
        ground = height is not None
        z_ref = height if height is not None else 0.0
        # equal scales in X and Z, so that the pitch angle is seen as it is
        span = (VIEW[1] - VIEW[0]) * (AXES[3] * SIZE_INCHES[1]) / (AXES[2] * SIZE_INCHES[0])
        bottom = -GROUND_SHOWN if ground and z_ref + GROUND_SHOWN < span / 2 else z_ref - span / 2
        if ground:
            ax.axhline(0.0, color="saddlebrown", lw=2)
            ax.fill_between(VIEW, min(bottom, 0.0), 0.0, color="burlywood", alpha=0.5)
        ax.set_ylim(bottom, bottom + span)
        ax.set_xlim(*VIEW)
        ax.set_xlabel("X / c (from the elastic axis at rest)", fontsize=8, labelpad=1)
        ax.set_ylabel("Z / c", fontsize=8, labelpad=1)
        ax.tick_params(labelsize=7, pad=1)
        for colour, name in ((CLOCKWISE, "wake, clockwise"), (COUNTER_CLOCKWISE, "wake, counter-clockwise")):
            ax.scatter([], [], s=12, c=colour, linewidths=0, label=name)
        ax.plot([], [], color="black", lw=3, label="plate")
        if self._gust:
            ax.plot([], [], color="tab:green", lw=1, label=f"gust (1 c = {GUST_ARROW_SCALE:g} U)")
        ax.legend(loc="upper right", fontsize=6, ncols=4 if self._gust else 3, frameon=False, handlelength=1.2)
        self._wake = ax.scatter([], [], linewidths=0, animated=True)
        (self._plate,) = ax.plot([], [], color="black", lw=3, animated=True)
        self._title = self.figure.text(0.5, 0.955, "", ha="center", va="center", fontsize=8, animated=True)
        self._arrows = None
        if self._gust:
            x, z = np.meshgrid(
                np.linspace(VIEW[0] + 0.25, VIEW[1] - 0.25, GUST_COLUMNS), z_ref + np.array(GUST_ROWS) * z_ref
            )
            if not ground:
                z = np.broadcast_to(np.array(GUST_ROWS_FREE)[:, None], x.shape)
            self._arrow_points = (x, z)
            self._arrows = ax.quiver(
                x,
                z,
                np.zeros_like(x),
                np.zeros_like(x),
                color="tab:green",
                angles="xy",
                scale_units="xy",
                scale=GUST_ARROW_SCALE,
                width=0.003,
                animated=True,
            )
        self.figure.canvas.draw()
        self._background = self.figure.canvas.copy_from_bbox(self.figure.bbox)

    def draw(self, sim: Simulation) -> np.ndarray:
        """The present state of ``sim`` as an RGB array of shape ``(240, 640, 3)``, ``uint8``."""
        if sim.flow != self.flow:
            raise ValueError("PlateRenderer: the simulation's flow changed; make a new renderer for it")
        canvas = self.figure.canvas
        canvas.restore_region(self._background)
        wake = sim.wake_positions
        gamma = sim.wake_circulation
        shown = (wake[:, 0] > VIEW[0]) & (wake[:, 0] < VIEW[1])
        wake, gamma = wake[shown], gamma[shown]
        strength = np.abs(gamma) / max(np.abs(gamma).max(initial=0.0), 1e-300)
        self._wake.set_offsets(wake)
        self._wake.set_sizes(MARKER_AREA[0] + MARKER_AREA[1] * np.sqrt(strength))
        self._wake.set_facecolors(np.where(gamma >= 0, CLOCKWISE, COUNTER_CLOCKWISE))
        plate = sim.plate_points(2)
        self._plate.set_data(plate[:, 0], plate[:, 1])
        h, _, theta, _ = sim.state
        height = "inf" if self.flow.height is None else f"{self.flow.height:g}"
        self._title.set_text(
            f"s = {sim.reduced_time:7.1f}   h = {h:+.3f} c   theta = {math.degrees(theta):+6.2f} deg   "
            f"V = {self.flow.reduced_speed:.3f}   H = {height} c"
        )
        artists = [self._wake, self._plate, self._title]
        if self._arrows is not None:
            u, w = sim.gust_velocity(*self._arrow_points)
            self._arrows.set_UVC(u, w)
            artists.append(self._arrows)
        for artist in artists:
            self.figure.draw_artist(artist)
        if self.interactive:
            canvas.blit(self.figure.bbox)
            canvas.flush_events()
        return np.asarray(canvas.buffer_rgba())[..., :3].copy()

    def close(self) -> None:
        if self.interactive:
            import matplotlib.pyplot as plt

            plt.close(self.figure)
