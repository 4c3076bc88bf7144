"""Flutter onset in the time domain against Theodorsen, and the analysis helpers on synthetic data."""

import math
import sys

import numpy as np
import pytest
from conftest import assert_usage_error, closed_port

from flutter_env import Plate
from flutter_env.analysis import (
    critical_speed_eq12,
    growth_rate,
    lco_amplitude,
    matrix_pencil,
    oscillation_amplitudes,
    zero_crossing,
)
from flutter_env.stability import (
    SettleCriteria,
    critical_speed_from_damping,
    critical_speed_from_lcos,
    growth_rate_at,
    limit_cycle,
)
from flutter_env.theodorsen import flutter_solution

THEODORSEN = flutter_solution(Plate()).V_c
# a sweep of the onset CLI small enough for a test: far and H = 0.5, a coarse lattice, short runs
SMALL_SWEEP = [sys.executable, "-m", "flutter_env.onset", "--heights", "inf", "0.5", "--n-elements", "10",
               "--window", "200", "--lco-max-length", "4000"]  # fmt: skip


def test_matrix_pencil_recovers_a_known_damped_sinusoid():
    t = np.arange(3000) * 0.1
    x = 0.3 * np.exp(-0.013 * t) * np.cos(0.39 * t + 0.4) + 0.05 * np.exp(-0.2 * t) * np.cos(0.6 * t)
    fit = matrix_pencil(x, 0.1, n_modes=2)
    slow = np.argmax(fit.amplitude)
    assert fit.rate[slow] == pytest.approx(-0.013, rel=1e-6)
    assert fit.omega[slow] == pytest.approx(0.39, rel=1e-7)
    assert growth_rate(x, 0.1) == pytest.approx(-0.013, rel=1e-6)


def test_eq12_is_exact_for_a_hopf_normal_form():
    # supercritical Hopf: a^2 = (V - V_c) / c3
    v_c, c3 = 2.07, 0.4
    amplitude = lambda v: math.sqrt((v - v_c) / c3)  # noqa: E731
    assert critical_speed_eq12(2.10, amplitude(2.10), 2.11, amplitude(2.11)) == pytest.approx(v_c, rel=1e-12)


def test_lco_amplitude_and_steadiness():
    t = np.linspace(0, 400, 20001)
    steady = 0.23 * np.sin(0.39 * t)
    growing = 0.23 * np.exp(0.002 * t) * np.sin(0.39 * t)
    assert lco_amplitude(steady) == pytest.approx((0.23, True), rel=1e-4)
    assert lco_amplitude(growing)[1] is False
    assert oscillation_amplitudes(steady).size > 20


def test_zero_crossing_of_a_line_with_its_uncertainty():
    v = np.array([2.0, 2.05, 2.1, 2.15])
    fit = zero_crossing(v, 0.2 * (v - 2.09))
    assert fit.V_c == pytest.approx(2.09, rel=1e-12) and fit.uncertainty < 1e-12
    noisy = zero_crossing(v, 0.2 * (v - 2.09) + np.array([1e-4, -1e-4, 1e-4, -1e-4]))
    assert 0 < noisy.uncertainty < 0.01


def test_decays_below_and_grows_above_the_flutter_speed():
    assert growth_rate_at(2.02, window=200.0) < -0.005
    assert growth_rate_at(2.16, window=200.0) > 0.005


@pytest.mark.slow
def test_time_domain_critical_speed_converges_to_theodorsen():
    speeds = [2.06, 2.08, 2.10, 2.12]
    results = {n: critical_speed_from_damping(speeds, n_elements=n)[0].V_c for n in (10, 20, 40)}
    errors = {n: v / THEODORSEN - 1 for n, v in results.items()}
    assert abs(errors[20]) < 0.01 and abs(errors[40]) < 0.01
    assert abs(errors[40]) < abs(errors[20]) < abs(errors[10])


@pytest.mark.slow
def test_paper_speeds_decay_and_grow_once_the_lattice_is_fine_enough():
    # V = 2.02 decays at any N_el; V = 2.10 lies 0.1 % below V_c at N_el = 20 (2.1026) but above it
    # at N_el = 40 (2.0974), where it grows as in the paper
    assert growth_rate_at(2.02, n_elements=20) < 0
    assert growth_rate_at(2.10, n_elements=20) < 0
    assert growth_rate_at(2.10, n_elements=40) > 0


@pytest.mark.slow
def test_far_from_ground_decay_then_limit_cycle():
    assert limit_cycle(2.02, theta0=0.05, criteria=SettleCriteria(max_length=2000.0)).pitch_amplitude == 0.0
    lco = limit_cycle(2.15, theta0=0.05)
    assert lco.steady and 0.15 < lco.pitch_amplitude < 0.4
    # the same limit cycle from a larger initial pitch (paper, Fig. 7)
    other = limit_cycle(2.15, theta0=0.25)
    assert other.pitch_amplitude == pytest.approx(lco.pitch_amplitude, rel=2e-3)


@pytest.mark.slow
def test_eq12_agrees_with_the_damping_crossing():
    damping, _ = critical_speed_from_damping([2.08, 2.10, 2.12])
    eq12 = critical_speed_from_lcos(limit_cycle(2.13, theta0=0.1), limit_cycle(2.15, theta0=0.2))
    assert eq12 == pytest.approx(damping.V_c, rel=2e-3)
    assert abs(eq12 / THEODORSEN - 1) < 0.01


@pytest.mark.slow
def test_ground_lowers_the_critical_speed():
    far, _ = critical_speed_from_damping([2.08, 2.10, 2.12])
    near, _ = critical_speed_from_damping([1.88, 1.90, 1.92], height=0.5)
    assert near.V_c < 0.95 * far.V_c
    # the near-ground LCOs of the paper's Fig. 10 exist below the far-field flutter speed
    assert limit_cycle(1.95, height=0.5, theta0=0.05).pitch_amplitude > 0.1


@pytest.mark.slow
def test_work_per_cycle_vanishes_on_a_closed_lco_and_is_negative_for_imposed_motion_far_away():
    from flutter_env.stability import imposed_motion_comparison

    near, far, cycle, (w_near, w_far) = imposed_motion_comparison(Plate(), 1.95, 0.5, n_elements=20, steps=10000)
    assert w_near.lift > 0 > w_near.moment
    assert abs(w_near.net) < 0.03 * w_near.lift  # a steady LCO takes no net energy from the air
    assert w_far.net < -0.2 * w_near.lift  # the same motion far from the ground is damped (paper, Sec. V.C)
    np.testing.assert_allclose(far.theta, near.theta, atol=1e-12)  # the imposed motion is the recorded one


@pytest.mark.slow
def test_onset_cli_json_schema_trend_and_figures(tmp_path, monkeypatch):
    """One run of the CLI (a sweep is minutes): its JSON, its trend, and every figure, which
    are drawn again from the saved results alone."""
    import json
    import subprocess

    out = subprocess.run(
        [
            *SMALL_SWEEP,
            "--jobs",
            "2",
            "--out",
            str(tmp_path),
            "--json",
            "--extrapolate",
            "--plots",
        ],
        capture_output=True,
        text=True,
        check=True,
    )
    data = json.loads(out.stdout)
    for entry in data["extrapolation"]:
        assert [level["n_elements"] for level in entry["V_c_levels"]] == [10, 20]
        assert entry["order"] == 1.0 and not entry["order_observed"] and entry["error_estimate"] > 0
    assert set(data["theodorsen"]) == {"V_c", "k", "omega_ratio"}
    far, near = data["results"]
    assert far["H"] is None and near["H"] == 0.5
    for r in (far, near):
        assert {"V_c_damping", "V_c_eq12", "lco", "bifurcation"} <= set(r)
        assert r["bifurcation"] in ("supercritical", "subcritical")
        assert {"V", "pitch_amplitude", "plunge_amplitude"} <= set(r["lco"][0])
    assert near["V_c_damping"] < far["V_c_damping"]
    assert abs(far["V_c_damping"] / data["theodorsen"]["V_c"] - 1) < 0.02
    assert (tmp_path / "onset.json").exists() and (tmp_path / "onset.csv").read_text().count("\n") == 3
    # standard JSON: the strict parser refuses Infinity and NaN, which the sweep's rates can be
    strict = json.loads((tmp_path / "onset.json").read_text(), parse_constant=lambda name: pytest.fail(name))
    assert "null" in strict["conventions"]["H"]

    assert "9 figures (PNG and PDF)" in out.stderr  # with --json, stdout holds the JSON alone
    expected = {
        "damping",
        "histories",
        "phase_planes",
        "lco_amplitude",
        "height",
        "work_per_cycle",
        "wake_shapes",
        "velocity_field",
        "x0",
    }
    assert expected <= {p.stem for p in tmp_path.glob("*.png")}
    assert expected <= {p.stem for p in tmp_path.glob("*.pdf")}  # vector beside every PNG

    # the figures are drawn from the saved results alone: redrawn with simulation refused, the same pixels
    from matplotlib.image import imread

    import flutter_env.simulation
    from flutter_env.cli import to_json
    from flutter_env.onset_figures import OnsetFigureData
    from flutter_env.onset_results import METADATA, OnsetSweep
    from flutter_env.plots import onset_figures

    def refuse(*args, **kwargs):
        raise AssertionError("a figure ran a simulation")

    monkeypatch.setattr(flutter_env.simulation.Simulation, "__init__", refuse)
    sweep, data = OnsetSweep.load(tmp_path / "onset.json"), OnsetFigureData.load(tmp_path / "onset_figures.npz")
    assert json.loads(to_json(sweep.to_dict())) == {k: v for k, v in strict.items() if k not in METADATA}
    again = tmp_path / "again"
    again.mkdir()
    for path in onset_figures(sweep, data, again):
        np.testing.assert_array_equal(imread(path), imread(tmp_path / path.name), err_msg=path.name)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--heights", "-1"], "height"),
        (["--heights", "-inf"], "height"),
        (["--heights", "low"], "not a number"),
        (["--mu", "0"], "mu"),
        (["--n-elements", "1"], "n_elements"),
        (["--speed-range", "2.2", "1.8"], "--speed-range"),
        (["--window", "0"], "--window"),
        (["--skip", "-5"], "--skip"),
        (["--lco-max-length", "-1"], "--lco-max-length"),
        (["--lco-offsets", "0.03", "0.03"], "lco_offsets"),
        (["--jobs", "0"], "--jobs"),
        (["--backend", "spark"], "--backend"),
        (["--extrapolate", "4"], "--extrapolate"),
        (["--map", "chord", "0.1", "0.2"], "the parameter must be one of"),
        (["--map", "x0", "0.1"], "at least two values"),
        (["--map", "x0", "0.1", "abc"], "--map x0 abc"),
        (["--map", "mu", "-1", "20"], "--map mu -1"),
        (["--scheduler", "tcp://a:8786", "--ray-address", "auto"], "exclude each other"),
        (["--backend", "loky", "--scheduler", "tcp://a:8786"], "does not run on a dask cluster"),
    ],
)
def test_onset_cli_rejects_bad_input_before_any_work(args, message, capsys):
    from flutter_env.onset import main

    assert_usage_error(main, args, message, capsys)


@pytest.mark.parametrize("option, engine", [("--scheduler", "dask"), ("--ray-address", "ray")])
def test_an_unreachable_cluster_is_a_usage_error_before_any_work(option, engine, capsys):
    from flutter_env.onset import main

    pytest.importorskip("distributed" if engine == "dask" else "ray")
    address = f"127.0.0.1:{closed_port()}"
    assert_usage_error(main, [option, address], f"no {engine} cluster answers at {address}", capsys)
    assert_usage_error(main, [option, "tcp://head-node"], "expected host:port", capsys)


def test_a_service_that_is_not_a_dask_scheduler_is_a_usage_error(capsys):
    import socketserver
    import threading

    from flutter_env.onset import main

    pytest.importorskip("distributed")

    class Http(socketserver.BaseRequestHandler):  # what a web proxy answers to anything
        def handle(self) -> None:
            self.request.sendall(b"HTTP/1.1 400 Bad Request\r\ncontent-length: 0\r\n\r\n")

    with socketserver.TCPServer(("127.0.0.1", 0), Http) as server:
        threading.Thread(target=server.serve_forever, daemon=True).start()
        address = f"tcp://127.0.0.1:{server.server_address[1]}"
        try:
            assert_usage_error(main, ["--scheduler", address], f"no dask cluster answers at {address}", capsys)
        finally:
            server.shutdown()


def test_an_unwritable_output_folder_is_a_usage_error_before_any_work(tmp_path, capsys):
    from flutter_env.onset import main

    (tmp_path / "file").write_text("")  # a file where a folder should be
    assert_usage_error(main, ["--out", str(tmp_path / "file" / "results")], "--out", capsys)


def test_a_missing_engine_is_a_usage_error_naming_the_extra(monkeypatch, capsys):
    from flutter_env.onset import main

    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    assert_usage_error(main, ["--backend", "ray"], '.[distributed]"', capsys)


def _sweep_json(argv: list[str], capsys) -> dict:
    import json

    from flutter_env.onset import main

    assert main([*SMALL_SWEEP[3:], "--json", *argv]) == 0
    result = json.loads(capsys.readouterr().out)
    result.pop("elapsed_s")
    return result


@pytest.mark.slow
def test_the_sweep_on_a_dask_cluster_equals_the_local_run_bit_for_bit(tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    local = _sweep_json(["--out", str(tmp_path / "loky")], capsys)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True) as cluster:
        remote = _sweep_json(["--scheduler", cluster.scheduler_address, "--out", str(tmp_path / "dask")], capsys)
    assert remote == local  # floats compared exactly


@pytest.mark.slow
def test_the_sweep_on_a_local_ray_cluster_equals_the_local_run_bit_for_bit(tmp_path, capsys):
    pytest.importorskip("ray")
    local = _sweep_json(["--out", str(tmp_path / "loky")], capsys)
    remote = _sweep_json(["--backend", "ray", "--jobs", "2", "--out", str(tmp_path / "ray")], capsys)
    assert remote == local


# Two plates used nowhere else in the code or docs (not tuned on): mass ratio, radius of gyration,
# elastic axis and centre of mass all differ from Table 1's.
UNSEEN_PLATES = [Plate(mu=30, sigma=0.5, r2=0.3, a=-0.3, x0=0.15), Plate(mu=15, sigma=0.7, r2=0.2, a=-0.45, x0=0.25)]


@pytest.mark.slow
@pytest.mark.parametrize("plate", UNSEEN_PLATES, ids=["mu30", "mu15"])
def test_extrapolated_critical_speed_meets_theodorsen_on_unseen_plates(plate):
    from flutter_env.stability import SweepSettings, extrapolated_critical_speeds

    (far,) = extrapolated_critical_speeds(plate, [None], SweepSettings(), levels=2)
    v_t = flutter_solution(plate).V_c
    coarse = far.levels[0].critical_speed
    assert abs(coarse / v_t - 1) > 0.003  # N_el = 20 alone is off by more than the target
    assert far.extrapolated == pytest.approx(v_t, rel=0.002)
    assert abs(far.extrapolated - v_t) < far.error_estimate  # the estimate covers the error


@pytest.mark.slow
def test_eq12_offsets_are_halved_until_both_cycles_clear_the_ground():
    from flutter_env.stability import SweepSettings, onset_sweep

    asked = (0.15, 0.3)  # V_c + 0.3 at H = 0.25 strikes the ground
    settings = SweepSettings(n_elements=10, window=200.0, lco_max_length=4000.0, lco_offsets=asked)
    (row,) = onset_sweep(Plate(), [0.25], settings).heights
    assert row.lco_offsets[1] < asked[1]
    assert row.lco_offsets[0] / row.lco_offsets[1] == pytest.approx(0.5)  # both halved together
    assert not any(c.ground_strike for c in row.lco)
    assert row.critical_speed_eq12 == pytest.approx(row.critical_speed, abs=0.01)


@pytest.mark.slow
def test_boundary_map_cli_writes_the_map_and_its_figure(tmp_path, capsys):
    import json

    from flutter_env.onset import main

    args = [*SMALL_SWEEP[3:], "--map", "x0", "0.1", "0.2", "0.3", "--heights", "inf", "1", "0.5", "0.25"]
    assert main([*args, "--out", str(tmp_path), "--plots", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result == json.loads((tmp_path / "boundary_map.json").read_text())
    speeds = np.array(result["V_c"])  # (x0, H)
    assert speeds.shape == (3, 4)
    assert np.all(np.diff(speeds, axis=1) < 0)  # lower plates flutter at lower speeds
    assert np.all(speeds[1] < speeds[0]) and np.all(speeds[1] < speeds[2])  # the minimum near x0 = 0.2
    assert (tmp_path / "boundary_map.png").exists() and (tmp_path / "boundary_map.pdf").exists()
