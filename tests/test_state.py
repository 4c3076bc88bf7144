"""The typed state: physics version, fingerprints, restore, halting after a failure, saving."""

import math

import numpy as np
import pytest

from flutter_env import Flow, InitialState, Simulation, SimulationError, WakeSettings
from flutter_env.state import PHYSICS_VERSION, state_arrays, state_from_arrays

# The end of three short runs (h, theta, C_n, C_m, sum of the wake heights) under each physics
# version. A change of the numerics that moves any of them must bump PHYSICS_VERSION (so that
# cached limit cycles and snapshots of the old numerics are refused) and add its row here.
REFERENCE = {
    1: {
        "far": (
            -0.0005760554007969823,
            -0.045760349896129274,
            -0.09265635664131858,
            -0.026432817966594295,
            1.8127910682893749,
        ),
        "ground": (
            0.020172655365524934,
            0.007859482224947789,
            0.20373642859592356,
            -0.034348154849423225,
            67.41007801334813,
        ),
        "merged": (
            0.014691948630502568,
            0.05246569169129343,
            0.2628782220387947,
            0.004550402536611148,
            41.70467080633865,
        ),
    },
    # 2: the corrector's fixed point found by Broyden's quasi-Newton iteration (the same test
    # stops both, so every value agrees with version 1 to a few 1e-9)
    2: {
        "far": (
            -0.0005760553975068887,
            -0.04576034989065693,
            -0.09265635660035668,
            -0.026432817969813227,
            1.8127910695219656,
        ),
        "ground": (
            0.020172655366045088,
            0.007859482224596986,
            0.2037364285791372,
            -0.034348154847675776,
            67.4100780132678,
        ),
        "merged": (
            0.014691948626304454,
            0.052465691670994616,
            0.2628782219642631,
            0.004550402528308626,
            41.704670806748155,
        ),
    },
    # 3: in free air the wake behind the free part keeps moving out to 32 chords (the far run:
    # its wake heights moved); near the ground a faster far-field expansion and the older free
    # vortices acting through it agree with version 2 to about 1e-15
    3: {
        "far": (
            -0.0005741719082609206,
            -0.04575983658313244,
            -0.09267917170945897,
            -0.026431142033859625,
            1.3026851763348457,
        ),
        "ground": (
            0.020172655366045053,
            0.00785948222459695,
            0.20373642857913668,
            -0.03434815484767567,
            67.41007801326779,
        ),
        "merged": (
            0.014691948626304477,
            0.052465691670994664,
            0.2628782219642628,
            0.004550402528308617,
            41.70467080674815,
        ),
    },
}


def _reference_runs() -> dict:
    cases = {
        "far": (Simulation(flow=Flow(reduced_speed=2.1, initial=InitialState(theta=0.1))), 400, False),
        "ground": (Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=InitialState(theta=0.1))), 400, True),
        "merged": (
            Simulation(flow=Flow(reduced_speed=2.0, height=0.5), wake=WakeSettings(free_length=2.0, length=10.0)),
            600,
            False,
        ),
    }
    out = {}
    for name, (sim, steps, controlled) in cases.items():
        for i in range(steps):
            sim.step(0.002 * math.sin(0.1 * i) if controlled else 0.0)
        h, _, theta, _ = sim.state
        out[name] = (h, theta, sim.cn, sim.cm, float(sim.wake_positions[:, 1].sum()))
    return out


def test_physics_version_matches_the_numerics():
    assert PHYSICS_VERSION in REFERENCE, "add the reference row of the new PHYSICS_VERSION"
    for name, values in _reference_runs().items():
        np.testing.assert_allclose(
            values,
            REFERENCE[PHYSICS_VERSION][name],
            rtol=1e-10,
            atol=1e-15,
            err_msg=f"{name}: the numerics changed; bump flutter_env.state.PHYSICS_VERSION and add its reference",
        )


def test_restore_refuses_other_settings_and_names_them():
    snap = Simulation(flow=Flow(reduced_speed=2.0)).snapshot()
    other = Simulation(flow=Flow(reduced_speed=1.5, height=2.0))
    with pytest.raises(ValueError, match="other settings") as err:
        other.restore(snap)
    assert "flow.reduced_speed = 2.0 in the snapshot, 1.5 here" in str(err.value)
    assert "flow.height = None in the snapshot, 2.0 here" in str(err.value)
    with pytest.raises(TypeError, match="Snapshot"):
        other.restore({"state": None})


def test_restore_accepts_another_initial_state_and_contact_clearance():
    # the snapshot replaces the initial state; the contact clearance only ends runs
    source = Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=InitialState(theta=0.1)))
    source.run(100)
    target = Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=InitialState()), contact_clearance=0.01)
    target.restore(source.snapshot())
    assert target.state == source.state


def test_history_after_restore_continues_from_the_snapshot():
    sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5))
    sim.run(300)
    snap = sim.snapshot()
    s_snap, theta_snap = sim.history.s[-1], sim.history.theta[-1]
    fresh = Simulation(flow=Flow(reduced_speed=1.95, height=0.5))
    fresh.restore(snap)
    history = fresh.run(50)
    assert history.s[0] == s_snap and history.theta[0] == theta_snap
    np.testing.assert_allclose(np.diff(history.s), 0.1)  # no jump back to the fresh level 0
    assert history.s.size == 51


def test_a_failed_simulation_halts_until_reset():
    sim = Simulation(flow=Flow(reduced_speed=2.2, height=0.2, initial=InitialState(theta=0.1)))
    with pytest.raises(SimulationError) as err:
        sim.run(20000)
    assert err.value.cause == "ground" and sim.failed
    level = sim.step_count
    with pytest.raises(SimulationError, match="reset") as again:
        sim.step()
    assert again.value.cause == "halted" and sim.step_count == level
    sim.reset()
    assert not sim.failed and sim.step_count == 0 and sim.history.s.tolist() == [0.0]
    sim.step()
    assert sim.step_count == 1


def test_reset_reproduces_the_first_run_bit_for_bit():
    sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5, initial=InitialState(theta=0.1)))
    first = sim.run(200)
    sim.reset()
    second = sim.run(200)
    np.testing.assert_array_equal(first.theta, second.theta)
    np.testing.assert_array_equal(first.cm, second.cm)


def test_saved_state_round_trips_and_damage_is_named():
    sim = Simulation(flow=Flow(reduced_speed=1.95, height=0.5))
    sim.run(300)
    arrays = state_arrays(sim.snapshot().state)
    rebuilt = state_from_arrays(arrays, sim.config)
    np.testing.assert_array_equal(rebuilt.wake.x, sim.dynamic_state.wake.x)
    with pytest.raises(ValueError, match="'wake.count'"):
        state_from_arrays({k: v for k, v in arrays.items() if k != "wake.count"}, sim.config)
    with pytest.raises(ValueError, match="'circulation'"):
        state_from_arrays({**arrays, "circulation": np.zeros((2, 11))}, sim.config)
    with pytest.raises(ValueError, match="'loads'"):
        state_from_arrays({**arrays, "loads": np.array([np.nan, 0.0])}, sim.config)
    with pytest.raises(ValueError, match="'integrator.step'"):
        state_from_arrays({**arrays, "integrator.step": np.zeros(1)}, sim.config)  # float, not int64


def test_snapshot_of_a_grown_wake_restores_into_a_fresh_simulation():
    settings = dict(flow=Flow(reduced_speed=2.0, n_elements=10), wake=WakeSettings(free_length=None))
    sim = Simulation(**settings)
    sim.run(400)  # beyond the initial capacity of 256 wake elements
    snap = sim.snapshot()
    first = sim.run(20).theta[-1]
    other = Simulation(**settings)
    other.restore(snap)
    assert other.run(20).theta[-1] == first
