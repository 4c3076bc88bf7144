"""Open-loop flutter onset at several heights: the CLI ``python -m flutter_env.onset``.

The computations live in :mod:`flutter_env.stability`; this module runs the sweep, writes JSON,
CSV and (with ``--plots``) the figures, and prints the table.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from flutter_env import cli
from flutter_env.params import Flow, Plate
from flutter_env.stability import SweepSettings, onset_sweep

__all__ = ["main", "BACKENDS"]

# joblib backends: local processes (loky, multiprocessing), threads, or a cluster whose joblib
# backend is installed and whose client is up (dask, ray)
BACKENDS = ("loky", "threading", "multiprocessing", "dask", "ray")


def main(argv: list[str] | None = None) -> int:
    defaults, sweep = Plate(), SweepSettings()
    parser = argparse.ArgumentParser(
        prog="python -m flutter_env.onset",
        description="Open-loop flutter onset of a plunge-pitch plate at several heights above the ground.",
        epilog="Runs are dispatched through joblib: --backend loky (default, local processes), threading, "
        "multiprocessing, or dask / ray once their joblib backends are installed and a cluster is up "
        "(joblib.parallel_config). Results: onset.json and onset.csv in --out.",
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
    parser.add_argument("--jobs", type=cli.n_jobs, default=-1, help="parallel processes (default: all cores)")
    parser.add_argument("--backend", default="loky", choices=BACKENDS, help="joblib backend (default: loky)")
    parser.add_argument("--out", type=Path, default=Path("onset-results"), help="output folder")
    parser.add_argument("--json", action="store_true", help="print the results as one JSON object")
    parser.add_argument("--plots", action="store_true", help="also write the figures (PNG) to --out")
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
    from joblib import parallel_config

    start = time.perf_counter()
    with parallel_config(backend=args.backend):
        result = onset_sweep(plate, args.heights, settings, n_jobs=args.jobs)
    result["elapsed_s"] = time.perf_counter() - start
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "onset.json").write_text(json.dumps(result, indent=2))
    _write_csv(result, args.out / "onset.csv")
    if args.plots:
        from flutter_env.plots import onset_figures

        onset_figures(result, plate, args.out)
    if args.json:
        print(json.dumps(result))
    else:
        _print_table(result)
    return 0


def _write_csv(result: dict, path: Path) -> None:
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
        for r in result["results"]:
            lco = [x for c in r["lco"] for x in (c["V"], c["pitch_amplitude"], c["plunge_amplitude"])]
            writer.writerow(
                [
                    "inf" if r["H"] is None else r["H"],
                    r["V_c_damping"],
                    r["V_c_damping_uncertainty"],
                    r["V_c_eq12"],
                    r["bifurcation"],
                    *lco,
                ]
            )


def _print_table(result: dict) -> None:
    t = result["theodorsen"]
    print(
        f"Theodorsen (no ground): V_c = {t['V_c']:.4f}  k = {t['k']:.4f}  omega_theta/omega_f = {t['omega_ratio']:.4f}"
    )
    print(f"{'H':>6s} {'V_c (damping)':>18s} {'V_c (Eq. 12)':>13s} {'bifurcation':>13s}   LCOs (V: pitch, plunge)")
    for r in result["results"]:
        h = "inf" if r["H"] is None else f"{r['H']:g}"
        if r["V_c_damping"] is None:
            print(f"{h:>6s}   {r['note']}")
            continue
        eq12 = f"{r['V_c_eq12']:.4f}" if r["V_c_eq12"] is not None else "-"
        lcos = "  ".join(
            f"{c['V']:.3f}: {c['pitch_amplitude']:.3f}, {c['plunge_amplitude']:.3f}"
            + (" (ground)" if c["ground_strike"] else "")
            for c in r["lco"]
        )
        print(
            f"{h:>6s} {r['V_c_damping']:>10.4f} +- {r['V_c_damping_uncertainty']:.4f} {eq12:>13s} "
            f"{r['bifurcation']:>13s}   {lcos}"
        )
    print(f"({result['elapsed_s']:.0f} s)")


if __name__ == "__main__":
    raise SystemExit(main())
