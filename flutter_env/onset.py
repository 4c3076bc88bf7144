"""Open-loop flutter onset at several heights: the CLI ``python -m flutter_env.onset``.

The computations live in :mod:`flutter_env.stability`; this module runs the sweep, writes JSON,
CSV and (with ``--plots``) the figures, and prints the table.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import sys
import time
from pathlib import Path

from flutter_env import cli
from flutter_env.clusters import BACKENDS, EngineMissing, EngineUnreachable, parallel_backend
from flutter_env.onset_results import OnsetSweep
from flutter_env.params import Flow, Plate
from flutter_env.stability import (
    MAP_PARAMETERS,
    SweepSettings,
    boundary_map,
    extrapolated_critical_speeds,
    onset_sweep,
)

__all__ = ["main", "BACKENDS"]

# What onset.json's nulls mean (standard JSON has no Infinity).
CONVENTIONS = {
    "H": "height of the elastic axis in chords; null: no ground (H = infinity)",
    "rate": "growth rate per semichord; null: the response grew out of the fit window (strongly unstable)",
    "V_c_damping": "null: no damping crossing in the speed range (see note)",
    "V_c_extrapolated": "null: a level had no bracketed crossing, or (3 levels) no monotone convergence",
}


def main(argv: list[str] | None = None) -> int:
    defaults, sweep = Plate(), SweepSettings()
    parser = argparse.ArgumentParser(
        prog="python -m flutter_env.onset",
        description="Open-loop flutter onset of a plunge-pitch plate at several heights above the ground.",
        epilog="Runs are dispatched through joblib: --backend loky (default, local processes), threading, "
        "multiprocessing, dask (--scheduler ADDRESS, or a local Dask cluster of this machine's cores) or ray "
        "(--ray-address ADDRESS, or a local Ray cluster); dask and ray need pip install -e '.[distributed]'. "
        "Results: onset.json (standard JSON: null for H = infinity, see its "
        "'conventions') and onset.csv in --out.",
    )
    for name in ("mu", "sigma", "r2", "a", "x0"):
        parser.add_argument(f"--{name}", type=float, default=getattr(defaults, name), help=f"plate {name}")
    parser.add_argument(
        "--heights",
        type=cli.height,
        nargs="+",
        default=[None, 1.0, 0.5, 0.25],
        help="heights H of the elastic axis in chords; inf for no ground (default: inf 1 0.5 0.25)",
    )
    parser.add_argument("--n-elements", type=cli.positive_int, default=sweep.n_elements)
    parser.add_argument(
        "--speed-range",
        type=cli.speed,
        nargs=2,
        metavar=("V_MIN", "V_MAX"),
        help="where to bracket the flutter speed (default: 0.75 to 1.15 x Theodorsen)",
    )
    parser.add_argument(
        "--skip", type=cli.non_negative_float, default=sweep.skip, help="semichords discarded before the damping fit"
    )
    parser.add_argument(
        "--window", type=cli.positive_float, default=sweep.window, help="semichords fitted for the damping"
    )
    parser.add_argument(
        "--lco-offsets",
        type=cli.positive_float,
        nargs=2,
        default=sweep.lco_offsets,
        help="LCO speeds above V_c used for Eq. (12)",
    )
    parser.add_argument(
        "--lco-max-length",
        type=cli.positive_float,
        default=sweep.lco_max_length,
        help="semichords an LCO run may take to become steady",
    )
    parser.add_argument(
        "--extrapolate",
        type=int,
        nargs="?",
        const=2,
        choices=(2, 3),
        help="also V_c at 2 N_el (and 4 N_el with 3), Richardson-extrapolated with an error estimate",
    )
    parser.add_argument(
        "--map",
        nargs="+",
        metavar=("PARAMETER", "VALUE"),
        help="instead of the sweep, the flutter boundary V_c(H, PARAMETER) at the --heights for each VALUE of "
        f"one plate parameter ({', '.join(MAP_PARAMETERS)}): boundary_map.json and (with --plots) boundary_map.png",
    )
    parser.add_argument("--jobs", type=cli.n_jobs, default=-1, help="parallel processes (default: all cores)")
    parser.add_argument("--backend", choices=BACKENDS, help="joblib backend (default: loky, or the address's engine)")
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="run on the Dask cluster of this scheduler (tcp://host:8786)"
    )
    parser.add_argument(
        "--ray-address",
        metavar="ADDRESS",
        help="run on this Ray cluster (ray://host:10001, or auto: one on this machine)",
    )
    parser.add_argument("--out", type=Path, default=Path("runs/onset"), help="output folder (default runs/onset)")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument(
        "--plots",
        action="store_true",
        help="also write the figures (PNG, PDF) and the simulations they are drawn from (onset_figures.npz) to --out",
    )
    args = parser.parse_args(argv)
    try:
        plate = Plate(mu=args.mu, sigma=args.sigma, r2=args.r2, a=args.a, x0=args.x0)
        settings = SweepSettings(
            n_elements=args.n_elements,
            speed_range=cli.ordered_pair(parser, "--speed-range", args.speed_range),
            skip=args.skip,
            window=args.window,
            lco_offsets=tuple(args.lco_offsets),
            lco_max_length=args.lco_max_length,
        )
        Flow(n_elements=args.n_elements)
    except (TypeError, ValueError) as err:
        parser.error(str(err))
    map_values = _map_values(parser, args, plate)
    backend, address = _engine(parser, args)
    cli.output_folder(parser, args.out)
    log = sys.stderr if args.json else sys.stdout  # stdout carries only the JSON object then
    begin = time.perf_counter()
    with contextlib.ExitStack() as stack:
        try:  # the engine is checked (installed, answering at the address) before any work
            where = stack.enter_context(parallel_backend(backend, address, None if args.jobs < 0 else args.jobs))
        except (EngineMissing, EngineUnreachable) as err:
            parser.error(str(err))
        print(f"running on {where}", file=log, flush=True)
        start = time.perf_counter()
        if map_values is not None:
            return _run_map(args, plate, settings, map_values, log, begin)
        onset = onset_sweep(plate, args.heights, settings, n_jobs=args.jobs)
        if args.extrapolate:
            extrapolation = extrapolated_critical_speeds(
                plate, args.heights, settings, levels=args.extrapolate, n_jobs=args.jobs
            )
            onset = dataclasses.replace(onset, extrapolation=tuple(extrapolation))
        elapsed = time.perf_counter() - start
        saved = {**onset.to_dict(), "conventions": CONVENTIONS, "elapsed_s": elapsed}
        (args.out / "onset.json").write_text(cli.to_json(saved, indent=2))
        _write_csv(onset, args.out / "onset.csv")
        written = [args.out / "onset.json", args.out / "onset.csv"]
        if args.json:
            print(cli.to_json(saved))
        else:
            _print_table(onset)
        if args.plots:
            from flutter_env.onset_figures import onset_figure_data
            from flutter_env.plots import onset_figures

            print(f"figures into {args.out} ...", file=log, flush=True)
            data = onset_figure_data(onset, n_jobs=args.jobs)
            data.save(args.out / "onset_figures.npz")
            paths = onset_figures(onset, data, args.out)
            written += [args.out / "onset_figures.npz", *paths]
            figures_s = time.perf_counter() - start - elapsed
            print(f"{len(paths)} figures (PNG and PDF) in {figures_s:.0f} s", file=log)
    print(f"wrote {', '.join(str(p) for p in written)}", file=log)
    if not args.json:
        print(f"total {time.perf_counter() - begin:.0f} s (sweep {elapsed:.0f} s)")
    return 0


def _map_values(parser: argparse.ArgumentParser, args: argparse.Namespace, plate: Plate) -> list[float] | None:
    """The --map values, checked before any work: a known parameter, numbers, valid plates."""
    if args.map is None:
        return None
    name, *texts = args.map
    if name not in MAP_PARAMETERS:
        parser.error(f"--map: the parameter must be one of {', '.join(MAP_PARAMETERS)}, got {name!r}")
    if len(texts) < 2:
        parser.error(f"--map {name}: give at least two values")
    values = []
    for text in texts:
        try:
            value = float(text)
            dataclasses.replace(plate, **{name: value})
        except (TypeError, ValueError) as err:
            parser.error(f"--map {name} {text}: {err}")
        values.append(value)
    return values


def _run_map(args, plate: Plate, settings: SweepSettings, values: list[float], log, begin: float) -> int:
    result = boundary_map(plate, args.map[0], values, args.heights, settings, n_jobs=args.jobs)
    saved = {**result.to_dict(), "conventions": CONVENTIONS}
    (args.out / "boundary_map.json").write_text(cli.to_json(saved, indent=2))
    if args.json:
        print(cli.to_json(saved))
    else:
        heights = ["inf" if h is None else f"{h:g}" for h in result.heights]
        print(f"{result.parameter:>8s} " + " ".join(f"{'H = ' + h:>10s}" for h in heights) + "  Theodorsen")
        for value, row, v_t in zip(result.values, result.critical_speeds, result.theodorsen):
            cells = " ".join(f"{'-' if v is None else f'{v:.4f}':>10s}" for v in row)
            print(f"{value:8g} {cells}  {'-' if v_t is None else f'{v_t:.4f}'}")
    if args.plots:
        from flutter_env.plots import boundary_map_figure

        path = boundary_map_figure(result, args.out / "boundary_map.png")
        print(f"figure {path} (and PDF)", file=log)
    print(f"total {time.perf_counter() - begin:.0f} s", file=log)
    return 0


def _engine(parser: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[str, str | None]:
    """The backend and cluster address the arguments ask for; contradictions are usage errors."""
    if args.scheduler and args.ray_address:
        parser.error("--scheduler (Dask) and --ray-address (Ray) exclude each other")
    implied = "dask" if args.scheduler else "ray" if args.ray_address else None
    if implied and args.backend not in (None, implied):
        parser.error(f"--backend {args.backend} does not run on a {implied} cluster address")
    return args.backend or implied or "loky", args.scheduler or args.ray_address


def _write_csv(sweep: OnsetSweep, path: Path) -> None:
    import csv

    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(
            [
                "H",
                "V_c_damping",
                "V_c_damping_uncertainty",
                "V_c_eq12",
                "bifurcation",
                "V_lco1",
                "pitch_amplitude1",
                "plunge_amplitude1",
                "V_lco2",
                "pitch_amplitude2",
                "plunge_amplitude2",
            ]
        )
        for r in sweep.heights:
            lco = [x for c in r.lco for x in (c.reduced_speed, c.pitch_amplitude, c.plunge_amplitude)]
            writer.writerow(
                [
                    "inf" if r.height is None else r.height,
                    r.critical_speed,
                    r.critical_speed_uncertainty,
                    r.critical_speed_eq12,
                    r.bifurcation,
                    *lco,
                ]
            )


def _print_table(sweep: OnsetSweep) -> None:
    t = sweep.theodorsen
    print(f"Theodorsen (no ground): V_c = {t.V_c:.4f}  k = {t.k:.4f}  omega_theta/omega_f = {t.omega_ratio:.4f}")
    print(f"{'H':>6s} {'V_c (damping)':>18s} {'V_c (Eq. 12)':>13s} {'bifurcation':>13s}   LCOs (V: pitch, plunge)")
    for r in sweep.heights:
        h = "inf" if r.height is None else f"{r.height:g}"
        if r.critical_speed is None or r.critical_speed_uncertainty is None:
            print(f"{h:>6s}   {r.note}")
            continue
        eq12 = f"{r.critical_speed_eq12:.4f}" if r.critical_speed_eq12 is not None else "-"
        lcos = "  ".join(
            f"{c.reduced_speed:.3f}: {c.pitch_amplitude:.3f}, {c.plunge_amplitude:.3f}"
            + (" (ground)" if c.ground_strike else "")
            for c in r.lco
        )
        print(
            f"{h:>6s} {r.critical_speed:>10.4f} +- {r.critical_speed_uncertainty:.4f} {eq12:>13s} "
            f"{r.bifurcation:>13s}   {lcos}"
        )
    for e in sweep.extrapolation or ():
        h = "inf" if e.height is None else f"{e.height:g}"
        levels = ", ".join(
            f"{lv.n_elements}: " + ("-" if lv.critical_speed is None else f"{lv.critical_speed:.4f}") for lv in e.levels
        )
        if e.extrapolated is None or e.error_estimate is None or e.order is None:
            print(f"{h:>6s} extrapolation failed (V_c at N_el {levels})")
            continue
        kind = "observed" if e.order_observed else "assumed"
        print(
            f"{h:>6s} V_c extrapolated {e.extrapolated:.4f} +- {e.error_estimate:.4f} "
            f"(order {e.order:.2f} {kind}; N_el {levels})"
        )


if __name__ == "__main__":
    raise SystemExit(main())
