"""The paper's figures, regenerated (matplotlib, PNG, off-screen).

``onset_figures`` draws what an onset sweep found and the saved results of the figures' extra
simulations (:mod:`flutter_env.onset_figures`): response histories, phase planes, LCO amplitude
against speed, V_c against height and x0, loads and work over one near-ground LCO cycle against
the same motion imposed far from the ground, wake shapes and disturbance-velocity fields. Nothing
here simulates.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Literal

import matplotlib
import numpy as np

from flutter_env.analysis import last_cycle
from flutter_env.onset_figures import HEIGHT_STUDY_SPEED, OnsetFigureData
from flutter_env.onset_results import BoundaryMap, OnsetSweep

__all__ = [
    "onset_figures",
    "boundary_map_figure",
    "figure",
    "save",
    "figure_legend",
    "panel_handles",
    "styled",
    "missing_labels",
    "layout_problems",
    "COLUMN_WIDTH",
    "PAGE_WIDTH",
    "STYLE",
]

COLUMN_WIDTH = 3.5  # inches: one column of a two-column journal page (figures are drawn at print size)
PAGE_WIDTH = 7.2  # inches: the full text width of such a page
# One style for every figure: 8-point text is what journals ask for at print size; PNGs at 200 dpi
# are sharp on screen, and the PDFs beside them are vector with embedded (Type 42) fonts.
STYLE = {
    "font.size": 8,
    "axes.titlesize": 8,
    "axes.labelsize": 8,
    "legend.fontsize": 7,
    "xtick.labelsize": 7,
    "ytick.labelsize": 7,
    "lines.linewidth": 1.0,
    "lines.markersize": 3.5,
    "axes.grid": True,
    "grid.linewidth": 0.4,
    "grid.alpha": 0.4,
    "legend.frameon": False,
    "savefig.dpi": 200,
    "pdf.fonttype": 42,
}

# How the figures show what was simulated (flutter_env.onset_figures says what that is).
DECAY_VIEW = 600.0  # semichords of the decaying response shown: it has died out by then
PLUNGE_ROOM = 1.8  # the plunge axis spans this times its largest value, so both curves show
WAKE_VIEW = (-0.5, 6.0)  # chords of the wake shown behind the elastic axis (Fig. 15)
WAKE_PANELS = 4  # instants of the cycle drawn: a quarter period apart


def figure(
    width: float = COLUMN_WIDTH,
    height: float = 2.6,
    rows: int = 1,
    cols: int = 1,
    sharex: bool | Literal["none", "all", "row", "col"] = False,
    sharey: bool | Literal["none", "all", "row", "col"] = False,
):
    """An off-screen figure in the project's style (no pyplot state) and its ``(rows, cols)`` axes.

    ``width`` and ``height`` are in inches: :data:`COLUMN_WIDTH` for one journal column,
    :data:`PAGE_WIDTH` for a whole page. The layout is constrained (labels and colour bars never
    overlap a neighbouring panel).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    with matplotlib.rc_context(STYLE):
        fig = Figure(figsize=(width, height), layout="constrained")
        FigureCanvasAgg(fig)
        axes = fig.subplots(rows, cols, squeeze=False, sharex=sharex, sharey=sharey)
    return fig, axes


def styled(function):
    """Decorator: draw inside the project's style (font sizes, line widths, resolution)."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with matplotlib.rc_context(STYLE):
            return function(*args, **kwargs)

    return wrapper


def panel_handles(axes) -> tuple[list, list[str]]:
    """The legend handles and labels of every panel in ``axes`` (any shape), one per label, in the
    order they first appear: a figure legend for panels that each show some of the lines."""
    handles: dict[str, object] = {}
    for ax in np.ravel(axes):
        for handle, text in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(text, handle)
    return list(handles.values()), list(handles)


def figure_legend(fig, handles: list, labels: list[str], loc: str = "outside upper center", most: int = 4):
    """One legend for the whole ``fig``, in as many columns (up to ``most``) as its width holds:
    long labels (``"residual PPO, randomised hardware"``) take fewer columns, more rows."""
    with matplotlib.rc_context(STYLE):
        for ncols in range(min(len(labels), most), 1, -1):
            legend = fig.legend(handles, labels, loc=loc, ncols=ncols)
            fig.canvas.draw()
            box = legend.get_window_extent(fig.canvas.get_renderer())
            if not _off_canvas(box, fig.bbox):  # what save() accepts
                return legend
            legend.remove()
        return fig.legend(handles, labels, loc=loc, ncols=1)


def missing_labels(fig) -> list[str]:
    """What a reader could not read off ``fig``: axes with data but no x or y label (a label on an
    axes sharing that axis, or the figure's ``supxlabel``/``supylabel``, counts), and colour bars
    without a label."""
    missing = []
    for index, ax in enumerate(fig.axes):
        name = f"axes {index} ({ax.get_title() or 'untitled'})"
        colorbar = getattr(ax, "_colorbar", None)
        if colorbar is not None:
            if not (ax.get_ylabel() or ax.get_xlabel()):
                missing.append(f"{name}: colour bar without a label")
            continue
        if not (ax.lines or ax.collections or ax.images or ax.patches):
            continue
        for axis, shared, figure_label in (
            ("x", ax.get_shared_x_axes(), getattr(fig, "_supxlabel", None)),
            ("y", ax.get_shared_y_axes(), getattr(fig, "_supylabel", None)),
        ):
            label = getattr(ax, f"get_{axis}label")
            siblings = shared.get_siblings(ax)
            if not (label() or any(getattr(o, f"get_{axis}label")() for o in siblings) or figure_label):
                missing.append(f"{name}: no {axis} label")
    return missing


def _off_canvas(box, canvas) -> bool:
    """Whether the window extent ``box`` reaches past ``canvas`` by more than a pixel's rounding."""
    return box.x0 < canvas.x0 - 1 or box.x1 > canvas.x1 + 1 or box.y0 < canvas.y0 - 1 or box.y1 > canvas.y1 + 1


def layout_problems(fig) -> list[str]:
    """What would spoil ``fig`` in print, where code can tell: a legend over the data (a share
    of a line's points under its box), text outside the canvas, or the same quantity in two unit
    systems (degrees beside radians)."""
    with matplotlib.rc_context(STYLE):
        fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    problems = []
    texts = [t for ax in fig.axes for t in (ax.title, ax.xaxis.label, ax.yaxis.label)]
    texts += [t for t in (getattr(fig, "_suptitle", None), getattr(fig, "_supxlabel", None)) if t is not None]
    for text in texts:
        if not text.get_text() or not text.get_visible():
            continue
        box = text.get_window_extent(renderer)
        if _off_canvas(box, canvas):
            problems.append(f"text {text.get_text()[:40]!r} runs off the canvas")
    for legend in fig.legends:
        box = legend.get_window_extent(renderer)
        if _off_canvas(box, canvas):
            problems.append("a figure legend runs off the canvas (fewer columns)")
    for index, ax in enumerate(fig.axes):
        legend = ax.get_legend()
        if legend is None or not legend.get_visible():
            continue
        box = legend.get_window_extent(renderer)
        for line in ax.lines:
            points = line.get_transform().transform(np.column_stack(line.get_data()).astype(float))
            if len(points) and box.count_contains(points) / len(points) > LEGEND_OVERLAP:
                problems.append(f"axes {index} ({ax.get_title() or 'untitled'}): its legend covers the data")
                break
    labels = " ".join(t.get_text() for ax in fig.axes for t in (ax.xaxis.label, ax.yaxis.label, ax.title))
    if ("(deg" in labels or "°" in labels) and "(rad" in labels:
        problems.append("angles in degrees and in radians in one figure")
    return problems


# A legend may cover this share of a line's points (a corner of a curve), no more.
LEGEND_OVERLAP = 0.02


def save(fig, path: Path) -> None:
    """Write ``path`` (PNG, or the suffix given) and a vector PDF beside it.

    Raises ``ValueError`` naming what is unlabelled (see :func:`missing_labels`) or badly laid
    out (:func:`layout_problems`): a figure that cannot be read is not written.
    """
    problems = missing_labels(fig) or layout_problems(fig)
    if problems:
        raise ValueError(f"figure {Path(path).name} is not ready to publish: " + "; ".join(problems))
    path = Path(path)
    with matplotlib.rc_context(STYLE):
        fig.savefig(path.with_suffix(path.suffix or ".png"))
        fig.savefig(path.with_suffix(".pdf"), metadata={"CreationDate": None})  # the same figure, the same bytes


def _label(h: float | None) -> str:
    return "no ground" if h is None else f"H = {h:g} c"


SPEED_LABEL = r"reduced speed $V = U/(b\omega_\theta)$"
TIME_LABEL = "reduced time $s$ (semichords)"
CYCLE_LABEL = "$s$ over one cycle (semichords)"
PITCH_LABEL = r"pitch $\theta$ (rad)"
PLUNGE_LABEL = "plunge $h$ (chords)"
# Disturbance-velocity arrows longer than this (over U) are drawn at this length: next to a wake
# vortex the velocity grows without bound and would hide the rest of the field.
ARROW_CAP = 0.3
ARROW_SCALE = 1.2  # velocity over U per chord of arrow: a capped arrow (0.25 c) is about the grid's spacing


def _peaks(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of ``x``."""
    from scipy.signal import find_peaks

    return find_peaks(x)[0]


def _wake_legend(fig) -> None:
    from matplotlib.lines import Line2D

    handles = [
        Line2D([], [], ls="", marker="o", color="tab:blue", label=r"wake vortex, $\Gamma \geq 0$ (clockwise)"),
        Line2D([], [], ls="", marker="o", color="tab:red", label=r"wake vortex, $\Gamma < 0$"),
        Line2D([], [], color="black", lw=2, label="plate"),
        Line2D([], [], color="saddlebrown", lw=1.5, label="ground"),
    ]
    fig.legend(handles=handles, loc="outside upper center", ncols=4)


@styled
def onset_figures(sweep: OnsetSweep, data: OnsetFigureData, out: Path) -> list[Path]:
    """Write the figures of an onset ``sweep`` and its figure ``data``
    (:func:`flutter_env.onset_figures.onset_figure_data`) into ``out``; return their paths."""
    out = Path(out)
    paths: list[Path] = []
    found = sweep.fluttering

    def write(fig, name: str) -> None:
        save(fig, out / f"{name}.png")
        paths.append(out / f"{name}.png")

    # damping against speed, with the fitted crossings
    fig, ax = figure(COLUMN_WIDTH, 2.6)
    for r in sweep.heights:
        pts = sorted((p.reduced_speed, p.rate) for p in (*r.coarse, *r.growth_rates) if p.rate is not None)
        ax[0, 0].plot(*zip(*pts), "o-", label=_label(r.height))
    ax[0, 0].axhline(0.0, color="black", lw=0.8)
    ax[0, 0].axvline(sweep.theodorsen.V_c, color="gray", ls="--", label="Theodorsen $V_c$")
    ax[0, 0].set(xlabel=SPEED_LABEL, ylabel="growth rate (1/semichord)", title="Small-amplitude damping")
    ax[0, 0].legend()
    write(fig, "damping")

    # response histories below and above onset (Figs. 5, 6, 9, 10)
    fig, axes = figure(PAGE_WIDTH, 1.5 * len(data.histories) + 0.6, len(data.histories), 2, sharex="col")
    for i, pair in enumerate(data.histories):
        for j, hist in enumerate(pair):
            a = axes[i, j]
            plunge = a.twinx()  # plunge on its own axis and unit, in its own colour
            if j == 0:  # decaying: the oscillation itself, over the time it takes to die out
                keep = hist.s <= DECAY_VIEW
                a.plot(hist.s[keep], hist.theta[keep], lw=0.6, color="tab:blue")
                plunge.plot(hist.s[keep], hist.h[keep], lw=0.6, color="tab:orange")
            else:  # growing into the LCO: its envelope (one line per peak), which a print cannot resolve otherwise
                for x, colour, ax in ((hist.theta, "tab:blue", a), (hist.h, "tab:orange", plunge)):
                    for sign in (1.0, -1.0):
                        peaks = _peaks(sign * x)
                        ax.plot(hist.s[peaks], x[peaks], lw=0.9, color=colour)
            what = "decays" if j == 0 else "grows into the LCO: envelope"
            a.set_title(f"{_label(hist.height)}, V = {hist.reduced_speed:.3f} ({what})")
            a.set_ylabel(PITCH_LABEL, color="tab:blue")
            plunge.set_ylabel(PLUNGE_LABEL, color="tab:orange")
            plunge.grid(False)
            reach = float(np.max(np.abs(hist.h)))  # plunge drawn inside the pitch, not on top of it
            plunge.set_ylim(-PLUNGE_ROOM * reach, PLUNGE_ROOM * reach)
    for a in axes[-1]:
        a.set_xlabel(TIME_LABEL)
    write(fig, "histories")

    # phase planes from inside and outside the LCO, all reaching it (Fig. 7)
    cycle = data.phase_cycle
    fig, axes = figure(PAGE_WIDTH, 2.2, 1, len(data.phase_planes), sharex=True, sharey=True)
    for a, hist in zip(axes[0], data.phase_planes):
        t0 = float(hist.theta[0])
        settled = last_cycle(hist.theta)
        a.plot(hist.theta, hist.theta_rate, lw=0.3, color="tab:blue", label="approach")
        a.plot(hist.theta[settled], hist.theta_rate[settled], lw=1.2, color="black", label="last cycle")
        a.plot([t0], [0.0], "o", color="tab:red", label="start")
        where = "inside" if t0 < cycle.pitch_amplitude else "outside"
        a.set(title=rf"$\theta_0$ = {t0:g} rad ({where})", xlabel=PITCH_LABEL)
    axes[0, 0].set_ylabel(r"pitch rate $d\theta/ds$ (rad/semichord)")
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=3)
    first = data.phase_planes[0]
    fig.suptitle(
        f"Phase planes, {_label(first.height)}, V = {first.reduced_speed:.3f} "
        f"(LCO pitch amplitude {cycle.pitch_amplitude:.3f} rad)"
    )
    write(fig, "phase_planes")

    # LCO amplitude against speed (Fig. 8) with the supercritical parabola through V_c
    fig, ax = figure(COLUMN_WIDTH, 2.8)
    for r in found:
        assert r.critical_speed is not None  # found: the heights with a crossing
        pts = [
            (c.reduced_speed, c.pitch_amplitude)
            for h, c in zip(data.amplitude_heights, data.amplitude_cycles)
            if h == r.height and not c.ground_strike
        ]
        line = ax[0, 0].plot(*zip(*pts), "o", label=_label(r.height))[0] if pts else None
        if line is not None and r.critical_speed_eq12 is not None:
            v_fit = np.linspace(r.critical_speed, max(p[0] for p in pts), 50)
            a2 = np.polyfit([p[0] - r.critical_speed for p in pts[:2]], [p[1] ** 2 for p in pts[:2]], 1)[0]
            ax[0, 0].plot(
                v_fit, np.sqrt(np.maximum(a2 * (v_fit - r.critical_speed), 0)), "--", color=line.get_color(), lw=0.8
            )
    ax[0, 0].set(
        xlabel=SPEED_LABEL,
        ylabel="LCO pitch amplitude (rad)",
        title=r"Limit-cycle amplitude (dashed: $a^2 \propto V - V_c$)",
    )
    ax[0, 0].legend()
    write(fig, "lco_amplitude")

    # V_c and the LCO pitch amplitude at V = 2.1 against height (Fig. 11)
    grounded = [r for r in found if r.height is not None]
    if grounded:
        fig, axes = figure(PAGE_WIDTH, 2.6, 1, 2)
        hs = [r.height for r in grounded]
        axes[0, 0].plot(hs, [r.critical_speed for r in grounded], "o-", label="time domain")
        far = [r for r in found if r.height is None]
        if far:
            axes[0, 0].axhline(far[0].critical_speed, color="gray", ls="--", label="no ground")
        axes[0, 0].set(
            xlabel="height $H$ of the elastic axis (chords)", ylabel="critical speed $V_c$", title="Critical speed"
        )
        axes[0, 0].legend()
        held = [(hh, c.pitch_amplitude) for hh, c in zip(hs, data.height_study) if not c.ground_strike]
        struck = [(hh, c.pitch_amplitude) for hh, c in zip(hs, data.height_study) if c.ground_strike]
        if held:
            axes[0, 1].plot(*zip(*held), "o-", label="LCO")
        if struck:
            axes[0, 1].plot(*zip(*struck), "x", color="tab:red", ms=6, label="strikes the ground (amplitude then)")
        axes[0, 1].legend()
        axes[0, 1].set(
            xlabel="height $H$ of the elastic axis (chords)",
            ylabel="LCO pitch amplitude (rad)",
            title=f"LCO at V = {HEIGHT_STUDY_SPEED:g}",
        )
        write(fig, "height")

    # loads over one cycle near the ground and imposed far from it; work per cycle (Figs. 13, 14)
    if data.loads is not None and data.work_speed is not None:
        near_h, v_w = data.work_height, data.work_speed
        fig, axes = figure(PAGE_WIDTH, 6.0, 3, 2, sharey="row")
        names = (f"near the ground (LCO, H = {near_h:g} c)", "far, same motion imposed")
        for col, (load, name) in enumerate(zip(data.loads, names)):
            w = load.work
            axes[0, col].plot(load.s, load.cn, label="$C_n$")
            axes[0, col].plot(load.s, load.cm, label="$C_m$")
            axes[0, col].set(title=f"{name}\nnet work per cycle $W$ = {w.net:+.4f}", xlabel=CYCLE_LABEL)
            axes[1, col].plot(load.h, load.cn * np.cos(load.theta))
            axes[1, col].set(xlabel=PLUNGE_LABEL, title=f"lift: $W_h = -\\oint C_n\\cos\\theta\\,dh$ = {w.lift:+.4f}")
            axes[2, col].plot(load.theta, load.cm, color="tab:orange")
            axes[2, col].set(xlabel=PITCH_LABEL, title=f"moment: $W_\\theta = \\oint C_m\\,d\\theta$ = {w.moment:+.4f}")
        fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=2)
        fig.suptitle(
            "Work per cycle done by the air on the plate, in units of $\\frac{1}{2}\\rho U^2 c^2$ per unit span\n"
            "(positive: energy into the structure)"
        )
        axes[0, 0].set_ylabel("load coefficient")
        axes[1, 0].set_ylabel(r"$C_n \cos\theta$")
        axes[2, 0].set_ylabel("$C_m$ (about the elastic axis)")
        write(fig, "work_per_cycle")

        # wake shapes over one cycle (Fig. 15) and disturbance velocity (Fig. 17)
        shots = data.wake
        shown_phases = range(0, len(shots), len(shots) // WAKE_PANELS)  # every other eighth of the cycle
        fig, axes = figure(PAGE_WIDTH, 1.25 * WAKE_PANELS + 0.9, WAKE_PANELS, 2, sharex=True, sharey="col")
        names = (f"near the ground (H = {near_h:g} c, V = {v_w:.3f}, LCO)", "the same motion, far from the ground")
        for row, k in enumerate(shown_phases):
            for col, shot in enumerate(shots[k]):
                a = axes[row, col]
                a.grid(False)
                colours = np.where(shot.circulation >= 0, "tab:blue", "tab:red")
                a.scatter(shot.wake[:, 0], shot.wake[:, 1], s=2, c=colours, linewidths=0)
                a.plot(shot.plate[:, 0], shot.plate[:, 1], "k", lw=2)
                if col == 0:
                    a.axhline(0.0, color="saddlebrown", lw=1.5)
                a.set_aspect("equal", adjustable="box")
                a.set(title=f"{names[col]}, t/T = {k}/{len(shots)}", ylabel="Z / c")
        for col in range(2):  # each column's vertical extent: all that its wakes and plates reach in view
            inside = []
            for k in shown_phases:
                shot = shots[k][col]
                seen = (shot.wake[:, 0] >= WAKE_VIEW[0]) & (shot.wake[:, 0] <= WAKE_VIEW[1])
                inside.append(np.vstack([shot.plate, shot.wake[seen]]))
            z = np.concatenate([xy[:, 1] for xy in inside])
            bottom = -0.05 if col == 0 else z.min() - 0.05
            axes[0, col].set(xlim=WAKE_VIEW, ylim=(bottom, z.max() + 0.05))
        for a in axes[-1]:
            a.set_xlabel("X / c (from the elastic axis at rest)")
        _wake_legend(fig)
        write(fig, "wake_shapes")

        fig, axes = figure(PAGE_WIDTH, 3.0, 2, 2, sharex=True)
        for row, k in enumerate((len(shots) // 4, 3 * len(shots) // 4)):
            for col, shot in enumerate(shots[k]):
                a = axes[row, col]
                a.grid(False)
                speed = np.hypot(shot.u, shot.w)
                shrink = np.minimum(1.0, ARROW_CAP / np.maximum(speed, 1e-300))
                arrows = a.quiver(
                    shot.x,
                    shot.z,
                    shot.u * shrink,
                    shot.w * shrink,
                    np.minimum(speed, ARROW_CAP),
                    cmap="viridis",
                    angles="xy",
                    scale_units="xy",
                    scale=ARROW_SCALE,
                    width=0.005,
                    clim=(0.0, ARROW_CAP),
                )
                a.plot(shot.plate[:, 0], shot.plate[:, 1], "k", lw=2)
                if col == 0:
                    a.axhline(0.0, color="saddlebrown", lw=1.5)
                a.set_aspect("equal")
                a.set(
                    title=("near the ground" if col == 0 else "far, same motion") + f", t/T = {k}/{len(shots)}",
                    ylabel="Z / c",
                )
                if row == 1:
                    a.set_xlabel("X / c (from the elastic axis at rest)")
        fig.suptitle(f"Disturbance velocity (plate and wake), H = {near_h:g} c, V = {v_w:.3f}")
        colorbar = fig.colorbar(arrows, ax=axes, shrink=0.8)
        colorbar.set_label(
            f"disturbance speed / U\n(an arrow of 0.1 U is {0.1 / ARROW_SCALE:.2f} c long; capped at {ARROW_CAP:g} U)"
        )
        write(fig, "velocity_field")

    # V_c against x0, time domain beside Theodorsen (Fig. 12)
    x0_map = data.x0_map
    fig, ax = figure(COLUMN_WIDTH, 2.6)
    for j, h in enumerate(x0_map.heights):
        ax[0, 0].plot(
            x0_map.values,
            _speeds(x0_map.critical_speeds)[:, j],
            "o-",
            label=f"time domain, {_label(h)}",
        )
    ax[0, 0].plot(x0_map.values, _speeds(x0_map.theodorsen), "k--", label="Theodorsen")
    ax[0, 0].set(
        xlabel=PARAMETER_LABELS["x0"],
        ylabel="critical speed $V_c$",
        title="Critical speed against the centre of mass",
    )
    ax[0, 0].legend()
    write(fig, "x0")
    return paths


def _speeds(values: tuple) -> np.ndarray:
    """A boundary map's critical speeds (nested tuples, ``None`` where none was found) as floats,
    NaN for the gaps (matplotlib leaves them out)."""
    return np.array(values, dtype=float)


PARAMETER_LABELS = {
    "mu": r"mass ratio $\mu$",
    "sigma": r"frequency ratio $\sigma = \omega_h/\omega_\theta$",
    "r2": r"radius of gyration $r^2$ (semichords$^2$)",
    "a": "elastic axis $a$ (semichords aft of the mid-chord)",
    "x0": "centre of mass $x_0$ (semichords aft of the elastic axis)",
}
PARAMETER_SYMBOLS = {"mu": r"\mu", "sigma": r"\sigma", "r2": "r^2", "a": "a", "x0": "x_0"}


@styled
def boundary_map_figure(result: BoundaryMap, path: Path) -> Path:
    """The flutter boundary V_c(H, parameter) of :func:`flutter_env.stability.boundary_map`: V_c
    against the parameter at each height beside Theodorsen's far-field line, and (with three or
    more finite heights and values) its contours over (parameter, H)."""
    values, heights = result.values, result.heights
    speeds = _speeds(result.critical_speeds)
    label = PARAMETER_LABELS[result.parameter]
    finite = {j: h for j, h in enumerate(heights) if h is not None}
    contour = len(finite) >= 3 and len(values) >= 3
    fig, axes = figure(PAGE_WIDTH if contour else COLUMN_WIDTH, 2.8, 1, 2 if contour else 1)
    ax = axes[0, 0]
    for j, h in enumerate(heights):
        ax.plot(values, speeds[:, j], "o-", label=f"time domain, {_label(h)}")
    ax.plot(values, _speeds(result.theodorsen), "k--", label="Theodorsen (no ground)")
    ax.set(xlabel=label, ylabel="critical speed $V_c$", title="Flutter boundary")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncols=3)
    if contour:
        ax = axes[0, 1]
        ax.grid(False)
        order = sorted(finite, key=finite.__getitem__)
        grid_h = [finite[j] for j in order]
        levels = ax.contourf(values, grid_h, speeds[:, order].T, levels=12, cmap="viridis")
        ax.contour(values, grid_h, speeds[:, order].T, levels=levels.levels, colors="white", linewidths=0.4)
        ax.plot(*np.meshgrid(np.array(values), np.array(grid_h)), "o", color="black", mfc="white", ms=3)
        symbol = PARAMETER_SYMBOLS[result.parameter]
        ax.set(xlabel=label, ylabel="height $H$ of the elastic axis (chords)",
               title=f"$V_c(H, {symbol})$ (dots: computed)")  # fmt: skip
        colorbar = fig.colorbar(levels, ax=ax)
        colorbar.set_label("critical speed $V_c$")
    save(fig, path)
    return Path(path)
