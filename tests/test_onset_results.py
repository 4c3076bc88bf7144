"""The typed onset results and the figures' saved data: JSON and .npz round-trips, standard
JSON, and files that cannot make anything but the result types."""

import json

import numpy as np
import pytest

from flutter_env import Plate
from flutter_env.analysis import WorkPerCycle
from flutter_env.cli import to_json
from flutter_env.onset_figures import LoadCycle, OnsetFigureData, Trace, WakeSnapshot
from flutter_env.onset_results import (
    BoundaryMap,
    CriticalSpeedLevel,
    Extrapolation,
    GrowthRate,
    HeightOnset,
    LimitCycle,
    OnsetSweep,
)
from flutter_env.stability import SweepSettings
from flutter_env.theodorsen import FlutterSolution


def _cycle(v: float, strike: bool = False) -> LimitCycle:
    return LimitCycle(v, 0.1 * v, 0.01, 0.2, True, 4000, strike)


def _sweep() -> OnsetSweep:
    settings = SweepSettings(n_elements=10, speed_range=(1.5, 2.5))
    fluttering = HeightOnset(
        height=0.5,
        coarse=(GrowthRate(1.5, -0.01), GrowthRate(2.5, None)),  # None: grew out of the fit window
        critical_speed=1.93,
        critical_speed_uncertainty=0.001,
        critical_speed_eq12=1.94,
        growth_rates=(GrowthRate(1.92, -0.001), GrowthRate(1.94, 0.001)),
        bracketed=True,
        lco=(_cycle(1.96), _cycle(1.99, strike=True)),
        lco_offsets=(0.03, 0.06),
        below_onset=_cycle(1.91),
        bifurcation="supercritical",
    )
    calm = HeightOnset(None, (GrowthRate(1.5, -0.02),), None, None, None, note="no flutter between V = 1.5 and 2.5")
    extrapolation = (
        Extrapolation(0.5, (CriticalSpeedLevel(10, 1.95), CriticalSpeedLevel(20, 1.94)), 1.93, 1.0, False, 0.01),
        Extrapolation(None, (CriticalSpeedLevel(10, None), CriticalSpeedLevel(20, 2.1))),
    )
    return OnsetSweep(Plate(), settings, FlutterSolution(2.05, 0.2, 1.3), (fluttering, calm), extrapolation)


def test_an_onset_sweep_survives_standard_json_unchanged(tmp_path):
    sweep = _sweep()
    path = tmp_path / "onset.json"
    path.write_text(to_json({**sweep.to_dict(), "conventions": {}, "elapsed_s": 1.0}))
    json.loads(path.read_text(), parse_constant=lambda name: pytest.fail(f"non-standard JSON: {name}"))
    assert OnsetSweep.load(path) == sweep
    assert sweep.at(None).note and not sweep.at(None).flutters
    assert sweep.fluttering == (sweep.at(0.5),)
    with pytest.raises(KeyError, match="no height 1.0"):
        sweep.at(1.0)


def test_a_file_that_is_not_an_onset_sweep_is_refused_by_name(tmp_path):
    path = tmp_path / "onset.json"
    data = _sweep().to_dict()
    path.write_text(json.dumps({**data, "extra": 1}))
    with pytest.raises(ValueError, match="unknown keys \\['extra'\\]"):
        OnsetSweep.load(path)
    del data["results"][0]["lco"]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="not an onset sweep of this version.*lco"):
        OnsetSweep.load(path)


def test_a_boundary_map_round_trips():
    result = BoundaryMap(
        Plate(), "x0", (0.1, 0.2), (None, 0.5), ((2.1, 1.9), (None, 1.8)), (2.2, None), SweepSettings()
    )
    assert BoundaryMap.from_dict(json.loads(to_json(result.to_dict()))) == result


def _figure_data(rng) -> OnsetFigureData:
    def trace(v: float, h: float | None) -> Trace:
        return Trace(v, h, *(rng.standard_normal(50) for _ in range(4)))

    def shot() -> WakeSnapshot:
        grid = rng.standard_normal((4, 3, 5))
        return WakeSnapshot(rng.standard_normal((2, 2)), rng.standard_normal((30, 2)), rng.standard_normal(30), *grid)

    load = LoadCycle(*(rng.standard_normal(40) for _ in range(5)), work=WorkPerCycle(0.1, -0.1))
    x0_map = BoundaryMap(Plate(), "x0", (0.1, 0.2), (None,), ((2.1,), (1.9,)), (2.2, 2.0), SweepSettings())
    return OnsetFigureData(
        histories=((trace(1.9, None), trace(2.0, None)),),
        phase_cycle=_cycle(2.0),
        phase_planes=(trace(2.0, None), trace(2.0, None)),
        amplitude_heights=(None, 0.5),
        amplitude_cycles=(_cycle(2.0), _cycle(2.1, strike=True)),
        height_study=(_cycle(2.1),),
        work_height=0.5,
        work_speed=1.98,
        loads=(load, load),
        wake=((shot(), shot()),),
        x0_map=x0_map,
    )


def _same(a, b) -> None:
    """Equal down to every array's bits, and of the same types all the way down."""
    assert type(a) is type(b)
    if isinstance(a, np.ndarray):
        np.testing.assert_array_equal(a, b, strict=True)
    elif isinstance(a, tuple):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _same(x, y)
    elif isinstance(a, (Trace, LoadCycle, WakeSnapshot, OnsetFigureData)):
        for name in a.__dataclass_fields__:
            _same(getattr(a, name), getattr(b, name))
    else:
        assert a == b


def test_the_figures_data_round_trips_through_npz_bit_for_bit(tmp_path, rng):
    data = _figure_data(rng)
    data.save(tmp_path / "figures.npz")
    _same(OnsetFigureData.load(tmp_path / "figures.npz"), data)


def test_a_figure_file_cannot_name_a_type_of_its_own(tmp_path, rng):
    _figure_data(rng).save(tmp_path / "figures.npz")
    with np.load(tmp_path / "figures.npz") as stored:
        arrays = {key: stored[key] for key in stored.files}
    meta = json.loads(str(arrays.pop("meta")))
    meta["fields"]["phase_cycle"]["type"] = "Popen"
    np.savez(tmp_path / "planted.npz", meta=np.array(json.dumps(meta)), **arrays)
    with pytest.raises(ValueError, match="not onset figure data of this version.*Popen"):
        OnsetFigureData.load(tmp_path / "planted.npz")
