"""Convergence of the time-domain flutter results in N_el and free-wake length (prints a table).

    python benchmarks/convergence.py            # about 15 minutes on 2 cores

For each height: V_c from the small-amplitude damping (zero crossing of the growth rate over
four speeds) and the LCO pitch amplitude at a fixed distance above it, against N_el and the
free-wake length; Theodorsen's V_c beside the far-field results.
"""

from __future__ import annotations

from joblib import Parallel, delayed

from flutter_env import Plate, WakeSettings
from flutter_env.stability import critical_speed_from_damping, limit_cycle
from flutter_env.theodorsen import flutter_solution

SPEEDS = {None: [2.06, 2.08, 2.10, 2.12], 0.5: [1.88, 1.90, 1.92, 1.94]}


def case(height: float | None, n: int, free: float) -> tuple:
    wake = WakeSettings(free_length=free)
    fit, _ = critical_speed_from_damping(SPEEDS[height], height, n_elements=n, wake=wake)
    lco = limit_cycle(fit.V_c + 0.05, height, n_elements=n, wake=wake, theta0=0.2)
    return height, n, free, fit.V_c, fit.uncertainty, lco.pitch_amplitude, lco.plunge_amplitude, lco.steady


def main() -> None:
    grid = [(h, n, 4.0) for h in SPEEDS for n in (10, 20, 40)] + [(h, 20, f) for h in SPEEDS for f in (2.0, 8.0)]
    rows = Parallel(n_jobs=-1, verbose=5)(delayed(case)(*g) for g in grid)
    v_t = flutter_solution(Plate()).V_c
    print(f"Theodorsen V_c = {v_t:.4f}")
    print(
        f"{'H':>5s} {'N_el':>5s} {'free c':>7s} {'V_c':>9s} {'+-':>8s} {'vs Theod.':>10s} "
        f"{'LCO pitch':>10s} {'plunge':>8s}"
    )
    for h, n, free, v_c, err, pitch, plunge, steady in sorted(rows, key=lambda r: (r[0] is not None, r[2], r[1])):
        rel = f"{v_c / v_t - 1:+.2%}" if h is None else ""
        flag = "" if steady else " (not steady)"
        print(
            f"{'inf' if h is None else h:>5} {n:5d} {free:7.1f} {v_c:9.4f} {err:8.1e} {rel:>10s} "
            f"{pitch:10.4f} {plunge:8.4f}{flag}"
        )


if __name__ == "__main__":
    main()
