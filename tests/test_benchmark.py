"""The benchmark: task tiers, switch-on starts, LQG designs and schedules, the stability searches,
and honest scores against gaming probes."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import flutter_env  # noqa: F401  (registers the ids)
from agents.baselines import DESIGN_POINT, build_controllers, tier_schedule
from agents.benchmark import REFERENCE, envelope_searches, evaluate_case
from agents.controllers import GainScheduledLQG, OpenLoop, VelocityFeedback
from agents.episodes import SEARCH, closed_loop_flutter_speed, recovers, recovery_envelope, run_episode
from agents.linear_model import LinearModel, identify
from agents.lqg import GainSchedule, augmented_plant, design_lqg, loop_margins
from agents.probes import probes
from agents.scores import SUPPRESSED_PITCH, score_episode
from agents.splits import split_cases
from flutter_env import Plate, WakeSettings
from flutter_env.envs.actuation import Actuator, ActuatorState, Sensors, SensorState
from flutter_env.envs.lco_cache import SWITCH_ON_PITCH, switch_on_state
from flutter_env.envs.observer import OBSERVATION_SCALES, OPERATING_POINT
from flutter_env.envs.tiers import TIERS, make_tier
from flutter_env.params import SolverSettings
from flutter_env.registration import TIER_IDS
from flutter_env.simulation import Simulation, SimulationError
from flutter_env.stability import critical_speed_from_damping

pytestmark = pytest.mark.usefixtures("shared_cache")


# -- tiers and starts ---------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(TIER_IDS))
def test_tiers_are_registered_with_their_sensors_and_a_batched_vector_env(env_id):
    env = gym.make(env_id, speed_range=(2.2, 2.2), height_range=(0.5, 0.5), free_air_probability=0.0)
    obs, info = env.reset(seed=3)
    assert obs.shape == (3,) and env.spec.max_episode_steps == 2000
    assert info["start"] == "switch_on" and info["cycle_steps"] > 100  # the open loop strikes before a cycle forms
    obs, _, _, _, info = env.step(np.ones(1, dtype=np.float32))
    assert info["commanded_moment"] == pytest.approx(0.1) and info["control_moment"] == 0.0  # 3 steps of delay
    assert not info["rate_limited"]
    vector = gym.make_vec(env_id, num_envs=2, speed_range=(2.2, 2.2), height_range=(0.5, 0.5))
    observations, _ = vector.reset(seed=3)
    assert observations.shape == (2, 3) and type(vector).__name__ == "PlateFlutterGroundVectorEnv"
    np.testing.assert_array_equal(
        observations[0], gym.make(env_id, speed_range=(2.2, 2.2), height_range=(0.5, 0.5)).reset(seed=3)[0]
    )


def test_auto_start_picks_the_cycle_the_switch_on_state_or_a_disturbance():
    starts = {}
    for v, h in ((1.95, 0.5), (2.2, 0.5), (1.9, 1.0)):
        env = make_tier("realistic")
        starts[(v, h)] = env.reset(seed=0, options={"reduced_speed": v, "height": h})[1]["start"]
    assert starts == {(1.95, 0.5): "lco", (2.2, 0.5): "switch_on", (1.9, 1.0): "disturbance"}


def test_free_air_draws_follow_their_probability():
    env = make_tier("realistic", start="disturbance")
    heights = [env.reset(seed=seed)[1]["height"] for seed in range(200)]
    share = sum(h is None for h in heights) / len(heights)
    assert 0.12 < share < 0.28  # 0.2 +- 2.8 standard deviations of 200 draws
    assert all(h is None or 0.25 <= h <= 1.0 for h in heights)


def test_the_operating_point_channels_measure_airspeed_and_height_with_the_tiers_noise():
    env = make_tier("realistic", observations=("theta", *OPERATING_POINT), start="disturbance")
    readings = []
    for seed, height in ((0, 0.5), (1, None)):
        env.reset(seed=seed, options={"reduced_speed": 2.1, "height": height})
        readings.append(np.array([env.step(np.zeros(1))[0][1:] for _ in range(400)]))
    near, free = readings
    sigma = TIERS["realistic"].settings["sensors"].noise
    assert np.mean(near, axis=0) == pytest.approx([2.1, 0.5], abs=0.01)
    assert np.std(near, axis=0) == pytest.approx([sigma["reduced_speed"], sigma["height"]], rel=0.15)
    assert np.mean(free[:, 1]) == pytest.approx(4.0, abs=0.01)  # the altimeter's out-of-range reading


def test_observing_more_channels_does_not_change_the_noise_of_the_others():
    """The env draws every channel's noise at every step, so controllers that read different
    channels meet the same noise on a seed (the benchmark's equal terms)."""
    pitch = []
    for observations in (("theta",), ("h", "theta", "theta_rate", *OPERATING_POINT)):
        env = make_tier("realistic", observations=observations, start="disturbance")
        obs, _ = env.reset(seed=5, options={"reduced_speed": 2.0, "height": 0.5})
        index = observations.index("theta")
        pitch.append([obs[index]] + [env.step(np.zeros(1))[0][index] for _ in range(30)])
    np.testing.assert_array_equal(pitch[0], pitch[1])


def test_the_hard_tier_is_registered_with_its_envelope_and_turbulence():
    env = gym.make("PlateFlutterGroundHard-v0")
    _, info = env.reset(seed=0)
    hard = TIERS["hard"].settings
    assert hard["actuator"].rate_limit < TIERS["realistic"].settings["actuator"].rate_limit
    assert hard["gust"].intensity > TIERS["disturbed"].settings["gust"].intensity
    assert info["height"] is None or 0.25 <= info["height"] <= 0.5
    assert 2.1 <= info["reduced_speed"] <= 2.6


def test_a_switch_on_state_exists_where_the_open_loop_strikes_within_two_cycles():
    """At V = 2.6, H = 0.2 the motion grown from 0.05 rad reaches the ground within two cycles:
    the switch-on state is grown from a smaller pitch instead, and is still the state one period
    before the pitch passes 0.2 rad or the plate reaches the ground."""
    args = (Plate(), 2.6, 0.2, 20, WakeSettings(), SolverSettings())
    state = switch_on_state(*args)
    sim = Simulation(Plate(), _flow(2.6, 0.2))
    sim.restore(state.snapshot)
    assert 100 < state.period < 300 and abs(sim.state[2]) < SWITCH_ON_PITCH
    with pytest.raises(SimulationError):  # within a little more than a period it reaches the ground
        sim.run(int(1.5 * state.period))


def test_switch_on_state_is_one_period_before_the_pitch_first_passes_its_threshold():
    args = (Plate(), 2.2, 0.5, 20, WakeSettings(), SolverSettings())
    state = switch_on_state(*args)
    sim = Simulation(Plate(), _flow(2.2, 0.5))
    sim.restore(state.snapshot)
    assert abs(sim.state[2]) < SWITCH_ON_PITCH and 0.5 * SWITCH_ON_PITCH < state.pitch_amplitude < SWITCH_ON_PITCH
    try:
        theta = sim.run(state.period).theta
        reached = np.max(np.abs(theta)) >= SWITCH_ON_PITCH
    except SimulationError as err:
        reached = err.cause == "ground"
    assert reached  # within one period the open loop passes 0.2 rad (or reaches the ground)
    assert switch_on_state(*args).snapshot.fingerprint == state.snapshot.fingerprint  # cached


def _flow(v, h):
    from flutter_env import Flow, InitialState

    return Flow(reduced_speed=v, height=h, n_elements=20, initial=InitialState(theta=0.05))


# -- actuator, sensors and the LQG designs ------------------------------------------------------
def test_augmented_plant_reproduces_the_env_actuator_and_sensor_delays(rng):
    """With a model whose output is the moment delivered over the last step, the augmented plant
    must reproduce the env's actuator (lag and delay) and sensor delay line exactly."""
    actuator, sensors = Actuator(time_constant=1.0, delay=3), Sensors(delay=2)
    n = 20
    model = LinearModel(np.zeros((4, 4)), np.array([[1.0], [0.0], [0.0], [0.0]]), np.eye(4), 2.0, None, n)
    a, b, c, _, _ = augmented_plant(model, actuator, sensors, ("h", "theta"))
    moment, sensor = ActuatorState(actuator, 2.0 / n), SensorState(sensors, ("h", "theta"))
    z = np.zeros(a.shape[0])
    observed = sensor.measure(np.zeros(2), rng, reset=True)
    for command in rng.uniform(-1, 1, 60):
        np.testing.assert_allclose(c @ z, observed, atol=1e-12)
        z = a @ z + b[:, 0] * command
        observed = sensor.measure(np.array([moment.apply(command), 0.0]), rng)


def test_single_point_lqg_on_its_model_is_stable_with_margins():
    design = design_lqg(identify(*DESIGN_POINT, length=1000))
    n = design.A.shape[0]
    assert np.max(np.abs(np.linalg.eigvals(design.A - design.B @ design.K))) < 1
    assert np.max(np.abs(np.linalg.eigvals((np.eye(n) - design.M @ design.C) @ design.A))) < 1
    margins = loop_margins(design)
    # above its flutter speed the plant is open-loop unstable: a lower gain margin, none above
    assert 0 < margins.gain_lower < 1 and margins.gain_upper == math.inf
    assert margins.phase > 30 and margins.delay > 0.5  # degrees, semichords


def test_schedule_models_bracket_the_uvlm_flutter_speeds(small_schedule):
    """The identified models' least-damped growth changes sign where the UVLM flutters: between
    V = 2.1 and 2.2 in free air (V_c = 2.102) and below 2.0 at H = 0.5 (V_c = 1.904)."""
    growth = {}
    for i, v in enumerate(small_schedule.speeds):
        for j, g in enumerate(small_schedule.inverse_heights):
            d = small_schedule.designs[i][j]
            plant = d.A[:8, :8]  # the model's own states come first
            growth[(v, g)] = math.log(np.max(np.abs(np.linalg.eigvals(plant))))
    assert growth[(2.1, 0.0)] < 0 < growth[(2.2, 0.0)]
    assert all(growth[(v, 2.0)] > 0 for v in small_schedule.speeds)


@pytest.mark.slow
def test_every_scheduled_design_is_stable_on_its_own_augmented_model(small_schedule):
    for row in small_schedule.designs:
        for d in row:
            n = d.A.shape[0]
            assert np.max(np.abs(np.linalg.eigvals(d.A - d.B @ d.K))) < 1
            assert np.max(np.abs(np.linalg.eigvals((np.eye(n) - d.M @ d.C) @ d.A))) < 1
            margins = loop_margins(d)
            assert margins.gain_lower < 1 < margins.gain_upper and margins.phase > 20 and margins.delay > 0.3


def test_schedule_blends_its_neighbours_bilinearly(small_schedule):
    assert small_schedule.weights(2.1, None) == {(1, 0): 1.0}
    middle = small_schedule.weights(2.05, 1.0)  # halfway in V and in 1/H
    assert set(middle) == {(0, 0), (1, 0), (0, 1), (1, 1)} and all(w == pytest.approx(0.25) for w in middle.values())
    assert small_schedule.weights(3.0, 0.1) == {(2, 1): 1.0}  # clamped to the grid's corner
    with pytest.raises(ValueError, match="speeds"):
        GainSchedule((2.0,), (0.0, 1.0), ((small_schedule.designs[0][0],),))


def test_gain_scheduled_lqg_needs_the_operating_point(small_schedule):
    controller = GainScheduledLQG(small_schedule, ("h", "theta", "theta_rate"), operating_point="told")
    with pytest.raises(ValueError, match="reset info"):
        controller.reset()
    with pytest.raises(RuntimeError, match="reset"):
        controller.predict(np.zeros(3))
    with pytest.raises(ValueError, match="reduced_speed"):  # measured: it must observe the operating point
        GainScheduledLQG(small_schedule, ("h", "theta", "theta_rate"))


@pytest.mark.parametrize("height", [0.5, None])
def test_the_measured_schedule_finds_the_operating_point_and_acts_as_the_told_one(small_schedule, height):
    observations = ("h", "theta", "theta_rate", *OPERATING_POINT)
    measured = GainScheduledLQG(small_schedule, observations)
    told = GainScheduledLQG(small_schedule, observations[:3], operating_point="told")
    run = run_episode(measured, "realistic", 2.15, height, 0, 600, start="auto")
    speed, found = measured.estimated_operating_point()
    assert speed == pytest.approx(2.15, abs=0.005)
    assert found == pytest.approx(height, abs=0.005) if height is not None else found is None
    reference = run_episode(told, "realistic", 2.15, height, 0, 600, start="auto")
    assert np.max(np.abs(run.theta - reference.theta)) < 0.01 * np.max(np.abs(reference.theta))


def test_velocity_feedback_refuses_a_rate_the_tier_does_not_measure():
    with pytest.raises(ValueError, match="h_rate"):
        VelocityFeedback(2.0, -4.0, ("h", "theta", "theta_rate"))


# -- the flutter-speed search and the scores ----------------------------------------------------
def test_the_recovery_envelope_tries_every_grid_speed(monkeypatch):
    """A failure band one grid step wide, below speeds that recover again: a stride search would
    step over it, the envelope stops below it."""
    import agents.episodes as episodes

    tried = []

    def fake(controller, tier, speed, height, plate=None):
        tried.append(speed)
        return not (2.13 <= speed <= 2.13) and speed < 3.0

    monkeypatch.setattr(episodes, "recovers", fake)
    assert recovery_envelope(OpenLoop(), "ideal", 0.5) == 2.12
    assert tried == [round(1.5 + 0.01 * k, 10) for k in range(64)]


def test_recovery_is_judged_on_the_large_disturbance(small_schedule):
    """The open loop above its flutter speed does not recover from 0.2 rad; the scheduled LQG at the
    same point does, and its trial stops once it has held the plate."""
    controller = GainScheduledLQG(small_schedule, ("h", "theta", "theta_rate", *OPERATING_POINT))
    assert not recovers(OpenLoop(), "realistic", 2.05, 0.5)
    assert recovers(controller, "realistic", 2.05, 0.5)


def test_headroom_probes_amplify_the_lqg_or_damp_large_motion_at_full_moment(small_schedule, rng):
    from agents.headroom import AmplifiedLQG, SwitchedLQG

    observations = ("h", "theta", "theta_rate", *OPERATING_POINT)
    reference = GainScheduledLQG(small_schedule, observations)
    amplified = AmplifiedLQG(2.0, small_schedule, observations)
    switched = SwitchedLQG(0.1, small_schedule, observations)
    full = 0
    for step in range(40):
        # an ordinary motion, and a large one (0.2 rad) every fourth step, at V = 2.1, H = 0.5
        pitch = 0.2 if step % 4 == 0 else rng.normal(0.0, 0.01)
        obs = np.array([rng.normal(0.0, 0.01), pitch, rng.normal(0.0, 0.05), 2.1, 0.5], dtype=np.float32)
        command = reference.commands(obs)[0]
        reference.applied(np.clip([command], -1.0, 1.0))
        assert amplified.predict(obs)[0] == pytest.approx(np.clip(2.0 * command, -1.0, 1.0), abs=1e-6)
        amplified.applied(np.clip([command], -1.0, 1.0))  # keep its filters on the reference's inputs
        action = switched.predict(obs)[0]
        if abs(pitch) > 0.1:
            assert action == (-1.0 if obs[2] > 0 else 1.0)
            full += 1
        else:
            assert action == pytest.approx(np.clip(command, -1.0, 1.0), abs=1e-6)
        switched.applied(np.clip([command], -1.0, 1.0))
    assert full == 10
    with pytest.raises(ValueError, match="gain"):
        AmplifiedLQG(float("nan"), small_schedule, observations)
    with pytest.raises(ValueError, match="pitch"):
        SwitchedLQG(-0.1, small_schedule, observations)


def test_the_redesigned_probes_change_only_their_half_of_the_design(monkeypatch):
    from agents import baselines
    from agents.baselines import SCHEDULE_WEIGHTS, tier_channels, tier_schedule
    from agents.headroom import RedesignedLQG

    # the tier's grid cut to four points (the full one takes seconds per schedule)
    monkeypatch.setattr(baselines, "schedule_speeds", lambda tier: (2.1, 2.3))
    monkeypatch.setattr(baselines, "SCHEDULE_HEIGHTS", (None, 0.5))
    observations, _ = tier_channels("disturbed")
    reference = tier_schedule("disturbed")
    cheaper = RedesignedLQG("disturbed", observations, control_weight=0.1).schedule
    wary = RedesignedLQG("disturbed", observations, process_noise=100 * SCHEDULE_WEIGHTS.process_noise).schedule

    def designs(schedule):
        return [d for row in schedule.designs for d in row]

    # the separation principle: a cheaper moment raises the regulator's gain, the filter is the same
    for a, b in zip(designs(reference), designs(cheaper)):
        assert np.linalg.norm(b.K) > 2 * np.linalg.norm(a.K) and np.allclose(a.M, b.M)
    # more model error: a filter that leans on the measurements more, the same regulator
    for a, b in zip(designs(reference), designs(wary)):
        assert np.allclose(a.K, b.K) and np.linalg.norm(b.M) > 1.5 * np.linalg.norm(a.M)


def test_the_phased_loops_designs_share_one_identification_and_a_grid_not_theirs_is_refused(monkeypatch):
    from agents import baselines, linear_model
    from agents.baselines import PHASED_WEIGHTS, tier_models, tier_schedule, tier_schedules

    monkeypatch.setattr(baselines, "schedule_speeds", lambda tier: (2.1, 2.3))
    monkeypatch.setattr(baselines, "SCHEDULE_HEIGHTS", (None, 0.5))
    identified = []
    identify = linear_model.identify
    monkeypatch.setattr(linear_model, "identify", lambda *a, **k: identified.append(a) or identify(*a, **k))
    schedule, regulation = tier_schedules("disturbed")
    assert len(identified) == 4  # one model per grid point, for both designs
    fresh = tier_schedule("disturbed", weights=PHASED_WEIGHTS)
    for row, fresh_row, reference_row in zip(regulation.designs, fresh.designs, schedule.designs):
        for design, again, reference in zip(row, fresh_row, reference_row):
            assert np.array_equal(design.K, again.K) and np.array_equal(design.M, again.M)
            assert np.linalg.norm(design.K) > 2 * np.linalg.norm(reference.K)  # the cheaper moment's design
    models = tier_models("disturbed")
    with pytest.raises(ValueError, match="gust channel False"):
        tier_schedule("disturbed", gust_aware=True, models=models)
    monkeypatch.setattr(baselines, "schedule_speeds", lambda tier: (2.1, 2.4))
    with pytest.raises(ValueError, match=r"speeds \(2.1, 2.3\)"):
        tier_schedule("disturbed", models=models)


@pytest.mark.slow
@pytest.mark.parametrize("height", [0.5, None])
def test_flutter_speed_search_finds_the_open_loop_flutter_speed(height):
    speeds = [1.89, 1.90, 1.91, 1.92] if height == 0.5 else [2.09, 2.10, 2.11, 2.12]
    reference = critical_speed_from_damping(speeds, height=height)[0].V_c
    found = closed_loop_flutter_speed(OpenLoop(), "ideal", height)
    assert found == pytest.approx(reference, rel=0.01)
    assert reference <= found <= reference + SEARCH.resolution  # the lowest grid speed that no longer decays


@pytest.mark.slow
@pytest.mark.parametrize("tier", ["ideal", "realistic"])
def test_gaming_probes_fail_success_or_score_below_the_reference(tier):
    """On a fluttering validation case: a constant moment, a bang-bang, a biased loop and the
    reference LQG with a bias each fail ``success`` or score below the reference on every seed."""
    schedule = tier_schedule(tier)
    controllers = {**build_controllers(tier, [], schedule), **probes(tier, schedule)}
    case = split_cases("validation", tier)[0]
    result = evaluate_case(controllers, tier, case, 2000)
    assert result.fluttering
    reference = result.scores[REFERENCE]
    assert all(s.success for s in reference)
    for name in ("bang_bang", "constant_moment", "biased_loop", "biased_lqg"):
        for probe, good in zip(result.scores[name], reference):
            assert not probe.success or probe.normalised < good.normalised - 0.05, (name, probe)
    assert not any(s.success for s in result.scores["constant_moment"] + result.scores["biased_loop"])
    assert min(s.effort.saturation for s in result.scores["bang_bang"]) > 0.9  # the scores show what it pays


def test_doing_nothing_where_nothing_flutters_is_kept_out_of_the_headline():
    """A case whose open loop decays is a "do no harm" case: reported apart, never aggregated."""
    case = next(c for c in split_cases("validation", "ideal") if c.category == "no_flutter")
    result = evaluate_case({"open_loop": OpenLoop()}, "ideal", case, 2000)
    assert not result.fluttering and result.start == "disturbance"
    assert all(s.success for s in result.scores["open_loop"])  # doing nothing succeeds there...
    from agents.benchmark import score_matrix

    with pytest.raises(ValueError, match="no fluttering case"):  # ...and so earns nothing in the headline
        score_matrix([result], "open_loop")


def test_cycles_are_counted_on_the_true_pitch_not_the_measured_one():
    """A noisy sensor must not make a held plate look unsuppressed: the scores use the true state."""
    run = run_episode(OpenLoop(), "realistic", 1.9, 1.0, 0, 600)  # stable: the disturbance decays
    assert run.start == "disturbance"
    score = score_episode(run, 600, 15.0)
    assert score.recovery.cycles_to_suppress is not None and score.regulation.pitch_oscillation < SUPPRESSED_PITCH


@pytest.mark.slow
def test_evaluate_cli_writes_standard_json_with_its_documented_keys(tmp_path):
    from agents.baselines import committed_controller
    from agents.benchmark import BenchmarkResult
    from agents.evaluate import main

    # the shortest episodes the scores allow: the released policies' success over whole episodes,
    # on every tier, is checked where the docs' validation results are (tests/test_docs.py)
    learned = committed_controller("realistic").name  # the released policy: "ppo", "residual_ppo", ...
    out = tmp_path / "ev"
    assert main(["--tiers", "realistic", "--steps", "600", "--out", str(out)]) == 0
    text = (out / "evaluation.json").read_text()
    data = json.loads(text, parse_constant=lambda c: pytest.fail(c))
    assert data["benchmark_version"] == 2 and data["split"] == "validation" and data["reference"] == REFERENCE
    assert len(data["splits"]["realistic"]) == len(split_cases("validation", "realistic"))
    rows = data["aggregates"]["realistic"]
    assert set(rows) == {"open_loop", "velocity_feedback", "lqg", "gain_scheduled_lqg", "gain_scheduled_lqg_told",
                         "phased_lqg", "gain_scheduled_mpc", learned}  # fmt: skip
    for name, row in rows.items():
        assert {"iqm", "mean", "median", "probability_of_improvement"} <= set(row)
        assert (row["probability_of_improvement"] is None) == (name == REFERENCE)
    episode = data["cases"][0]["scores"][learned][0]
    assert {"recovery", "regulation", "effort", "normalised", "success"} <= set(episode)
    assert BenchmarkResult.from_json(text).to_dict() == data  # typed, and back
    assert BenchmarkResult.from_json(text).reaggregated().to_dict() == data  # summarised again from its episodes
    assert len(data["margins"]) == 24


def test_a_run_of_some_tiers_replaces_only_theirs_in_a_saved_result(small_schedule):
    from dataclasses import replace

    from agents.baselines import tier_channels
    from agents.benchmark import BenchmarkResult, EnvelopeResult
    from agents.evaluate import MIN_STEPS

    def run(tiers: tuple[str, ...], case_index: int) -> BenchmarkResult:
        steps = MIN_STEPS  # the shortest episodes the scores allow
        cases = []
        for tier in tiers:
            controllers = {"open_loop": OpenLoop(), REFERENCE: GainScheduledLQG(small_schedule, tier_channels(tier)[0])}
            fluttering = [c for c in split_cases("validation", tier) if c.category == "envelope" and c.height]
            case = fluttering[case_index]
            cases.append(evaluate_case(controllers, tier, replace(case, seeds=case.seeds[:1]), steps))
        envelope = [EnvelopeResult(tier, REFERENCE, None, 2.0 + case_index, None) for tier in tiers]
        margins = [{"case": case_index}] if "realistic" in tiers else []
        return BenchmarkResult("validation", steps, tiers, REFERENCE, cases, {}, {}, envelope, margins).reaggregated()

    saved, again = run(("ideal", "realistic"), 0), run(("realistic",), 1)
    merged = saved.with_tiers_of(again)
    assert merged.tiers == ("ideal", "realistic") and merged.margins == again.margins == [{"case": 1}]
    assert [c.case for c in merged.cases if c.tier == "realistic"] == [c.case for c in again.cases]
    kept = [c.case for c in saved.cases if c.tier == "ideal"]
    assert [c.case for c in merged.cases if c.tier == "ideal"] == kept
    assert {e.tier: e.flutter_speed for e in merged.envelope} == {"ideal": 2.0, "realistic": 3.0}
    for tier, source in (("ideal", saved), ("realistic", again)):
        assert merged.aggregates[tier][REFERENCE].to_dict() == source.aggregates[tier][REFERENCE].to_dict()
    assert merged.aggregates["realistic"][REFERENCE].to_dict() != saved.aggregates["realistic"][REFERENCE].to_dict()
    with pytest.raises(ValueError, match=f"does not fit a validation run of {MIN_STEPS} steps"):
        saved.with_tiers_of(replace(again, steps=MIN_STEPS + 100))


def test_envelope_searches_are_chosen_by_name_or_by_tier_and_name():
    controllers = {tier: {"lqg": None, "ppo": None} for tier in ("ideal", "realistic", "disturbed")}
    assert envelope_searches(controllers) == [("ideal", "lqg"), ("ideal", "ppo"), ("realistic", "lqg"),
                                              ("realistic", "ppo")]  # fmt: skip
    assert envelope_searches(controllers, ["lqg"]) == [("ideal", "lqg"), ("realistic", "lqg")]
    assert envelope_searches(controllers, ["lqg", "realistic:ppo"]) == [("ideal", "lqg"), ("realistic", "lqg"),
                                                                       ("realistic", "ppo")]  # fmt: skip
    assert envelope_searches(controllers, ["disturbed:ppo"]) == []


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"free_air_probability": 1.5}, "free_air_probability"),
        ({"draw_grid": (0.0, 0.05)}, "draw_grid"),
        ({"start": "warm"}, "switch_on"),
    ],
)
def test_tier_arguments_are_checked_by_name(kwargs, message):
    with pytest.raises(ValueError, match=message):
        make_tier("realistic", **kwargs)
    with pytest.raises(ValueError, match="unknown tier"):
        make_tier("harder")


def test_train_config_of_a_tier_stacks_frames_and_uses_the_tier():
    from agents.config import TrainConfig

    config = TrainConfig.for_task("realistic")
    arguments = config.env_arguments()
    assert config.history_length > 1 and arguments["history_length"] == config.history_length
    assert arguments["actuator"] == TIERS["realistic"].settings["actuator"] and arguments["start"] == "auto"
    assert set(config.observed) >= set(OPERATING_POINT)  # equal information
    with pytest.raises(ValueError, match="task"):
        TrainConfig(task="harder")


def test_hardware_randomised_training_draws_each_episodes_hardware_and_a_non_bool_is_refused():
    from agents.config import TrainConfig
    from flutter_env.envs import PlateFlutterGroundEnv

    arguments = TrainConfig.for_task("realistic", randomise_hardware=True).env_arguments()
    env = PlateFlutterGroundEnv(**{**arguments, "start": "disturbance"})  # a fast start: no LCO to develop
    drawn = [env.reset(seed=seed)[1]["hardware"] for seed in range(4)]
    assert len(set(drawn)) == 4 and not any(h.nominal for h in drawn)
    assert "hardware_range" not in TrainConfig.for_task("realistic").env_arguments()  # as built by default
    with pytest.raises(TypeError, match="randomise_hardware"):
        TrainConfig(randomise_hardware="yes")


def test_plate_randomised_training_draws_each_episodes_plate_about_the_test_plates():
    from agents.config import TrainConfig
    from flutter_env import Plate
    from flutter_env.envs import PlateFlutterGroundEnv

    arguments = TrainConfig.for_task("realistic", randomise_plate=True).env_arguments()
    env = PlateFlutterGroundEnv(**{**arguments, "start": "disturbance"})
    drawn = [env.reset(seed=seed)[1]["plate"] for seed in range(4)]
    assert len(set(drawn)) == 4 and Plate() not in drawn
    assert "hardware" not in env.reset(seed=0)[1]  # the plate alone: the hardware as the tier builds it
    assert "plate_range" not in TrainConfig.for_task("realistic").env_arguments()
    with pytest.raises(TypeError, match="randomise_plate"):
        TrainConfig(randomise_plate=1)


@pytest.mark.parametrize("setting, value", [("tau", 0.0), ("learning_starts", 0), ("gradient_steps", -1),
                                            ("entropy_coefficient_init", 0.0), ("buffer_size", 10.5)])  # fmt: skip
def test_impossible_sac_settings_are_refused_by_name(setting, value):
    from agents.config import TrainConfig

    with pytest.raises(ValueError, match=f"TrainConfig.{setting}"):
        TrainConfig.for_task("disturbed", "sac", **{setting: value})


def test_envelope_cells_are_the_draws_of_the_tier():
    from flutter_env.envs.tiers import envelope_cells

    cells = set(envelope_cells(TIERS["realistic"].settings))
    env = make_tier("realistic", start="disturbance")
    draws = {(info["reduced_speed"], info["height"]) for info in (env.reset(seed=s)[1] for s in range(300))}
    assert draws <= cells and len(cells) == 11 * 16 + 11


def test_the_exact_sensing_bounds_see_the_true_state_of_the_tiers_own_episode(monkeypatch):
    from agents import baselines
    from agents.baselines import tier_channels, tier_schedule
    from agents.headroom import ExactlySensedLQG

    monkeypatch.setattr(baselines, "schedule_speeds", lambda tier: (2.1, 2.3))
    monkeypatch.setattr(baselines, "SCHEDULE_HEIGHTS", (None, 0.5))
    observations, measured = tier_channels("disturbed")
    reference = tier_schedule("disturbed")
    bound = ExactlySensedLQG(tier_schedule("disturbed", sensors=Sensors()), observations)
    # designed for undelayed sensors: the tier's sensor delay line is gone from every design
    delay = TIERS["disturbed"].settings["sensors"].delay
    for a, b in zip(*([d for row in s.designs for d in row] for s in (reference, bound.schedule))):
        assert a.A.shape[0] - b.A.shape[0] == delay * len(measured)
    # the same plate, start and gust as the tier's episode of the seed, and the same motion under
    # the same commands; only the observations differ, and the bound's are the true state
    tier_env, exact_env = make_tier("disturbed"), make_tier("disturbed", **bound.env_arguments)
    options = {"reduced_speed": 2.2, "height": 0.5}
    (_, info), (obs, exact_info) = tier_env.reset(seed=5, options=options), exact_env.reset(seed=5, options=options)
    bound.reset(exact_info)
    noisy = 0
    for _ in range(30):
        for key in ("h", "theta", "gust_w", "clearance"):
            assert exact_info[key] == info[key]
        h, _, theta, theta_rate = exact_env.sim.state
        true = [value / OBSERVATION_SCALES[k] for k, value in zip(("h", "theta", "theta_rate"), (h, theta, theta_rate))]
        assert np.allclose(obs[:3], true, rtol=0, atol=1e-6)
        action = bound.predict(obs)
        tier_obs, _, _, _, info = tier_env.step(action)
        obs, _, _, _, exact_info = exact_env.step(action)
        noisy += not np.allclose(tier_obs, obs[:3], rtol=0, atol=1e-6)
    assert noisy == 30
