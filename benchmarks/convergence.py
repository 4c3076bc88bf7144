"""Convergence of the time-domain flutter results in N_el and free-wake length (prints a table).

    python benchmarks/convergence.py            # 34 s on the 2-core development machine (2026-12-15)

For each height: V_c from the small-amplitude damping (zero crossing of the growth rate over
four speeds) and the LCO pitch amplitude at a fixed distance above it, against N_el and the
free-wake length; Theodorsen's V_c beside the far-field results.
"""

from __future__ import annotations

import argparse

from joblib import delayed

from flutter_env import Plate, WakeSettings
from flutter_env.cli import signed_percent
from flutter_env.clusters import run_all
from flutter_env.stability import critical_speed_from_damping, limit_cycle
from flutter_env.theodorsen import flutter_solution

SPEEDS = {None: [2.06, 2.08, 2.10, 2.12], 0.5: [1.88, 1.90, 1.92, 1.94]}


def case(height: float | None, n: int, free: float) -> tuple:
    wake = WakeSettings(free_length=free)
    fit, _ = critical_speed_from_damping(SPEEDS[height], height, n_elements=n, wake=wake)
    lco = limit_cycle(fit.V_c + 0.05, height, n_elements=n, wake=wake, theta0=0.2)
    return height, n, free, fit.V_c, fit.uncertainty, lco.pitch_amplitude, lco.plunge_amplitude, lco.steady


def rows() -> list[tuple]:
    """Every case of the study, sorted: far from the ground first, then by free length and N_el."""
    grid = [(h, n, 4.0) for h in SPEEDS for n in (10, 20, 40)] + [(h, 20, f) for h in SPEEDS for f in (2.0, 8.0)]
    found = run_all([delayed(case)(*g) for g in grid], desc="convergence cases", unit="case")
    return sorted(found, key=lambda r: (r[0] is not None, r[2] != 4.0, r[1], r[2]))


def table(found: list[tuple]) -> str:
    """Markdown: V_c and the LCO amplitudes against N_el and the free-wake length, with the
    Richardson (first order, from 20 and 40) and Aitken (10, 20, 40) extrapolations of V_c."""
    v_t = flutter_solution(Plate()).V_c
    lines = [
        "| H | N_el | free wake | V_c | vs Theodorsen | LCO pitch | LCO plunge (c) |",
        "|---|---|---|---|---|---|---|",
    ]
    for h, n, free, v_c, _, pitch, plunge, steady in found:
        rel = signed_percent(v_c / v_t - 1) if h is None else ""
        flag = "" if steady else " (not steady)"
        height = "∞" if h is None else f"{h:g}"
        lines.append(f"| {height} | {n} | {free:g} c | {v_c:.4f} | {rel} | {pitch:.4f}{flag} | {plunge:.4f} |")
    lines.append("")
    for h in SPEEDS:
        v = {n: r[3] for r in found if r[0] == h and r[2] == 4.0 for n in [r[1]]}
        richardson = 2 * v[40] - v[20]
        aitken = v[40] - (v[40] - v[20]) ** 2 / ((v[40] - v[20]) - (v[20] - v[10]))
        where = "far from the ground" if h is None else f"at H = {h:g}"
        lines.append(f"- V_c extrapolated {where}: {richardson:.3f} (Richardson) / {aitken:.3f} (Aitken).")
    lines.append(f"- Theodorsen: {v_t:.4f}.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args(argv)
    print(table(rows()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
