"""The benchmark: task tiers, switch-on starts, LQG designs and schedules, the flutter-speed search,
honest scores against gaming probes, and the held-out set."""

import json
import math

import gymnasium as gym
import numpy as np
import pytest

import flutter_env  # noqa: F401  (registers the ids)
from agents.controllers import GainScheduledLQG, OpenLoop, VelocityFeedback
from agents.episodes import SEARCH, closed_loop_flutter_speed, run_episode
from agents.evaluate import DESIGN_POINT, HELD_OUT, SCHEDULE_LENGTH, SCHEDULE_WEIGHTS, evaluate_cell, main
from agents.linear_model import LinearModel, identify
from agents.lqg import GainSchedule, augmented_plant, build_schedule, design_lqg, loop_margins
from agents.metrics import SUPPRESSED_PITCH, episode_metrics
from agents.probes import probes
from flutter_env import Plate, WakeSettings
from flutter_env.envs.actuation import Actuator, ActuatorState, Sensors, SensorState
from flutter_env.envs.lco_cache import SWITCH_ON_PITCH, switch_on_state
from flutter_env.envs.tiers import TIERS, make_tier
from flutter_env.params import SolverSettings
from flutter_env.registration import REWARD_THRESHOLD, TIER_IDS
from flutter_env.simulation import Simulation, SimulationError
from flutter_env.stability import critical_speed_from_damping


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(tmp_path_factory.getbasetemp() / "lco-cache"))


# -- tiers and starts ---------------------------------------------------------------------------
@pytest.mark.parametrize("env_id", list(TIER_IDS))
def test_tiers_are_registered_with_their_sensors_and_a_batched_vector_env(env_id):
    env = gym.make(env_id, speed_range=(2.2, 2.2), height_range=(0.5, 0.5), free_air_probability=0.0)
    obs, info = env.reset(seed=3)
    assert obs.shape == (3,) and env.spec.max_episode_steps == 2000
    assert info["start"] == "switch_on" and info["cycle_steps"] > 100  # the open loop strikes before a cycle forms
    obs, _, _, _, info = env.step(np.ones(1, dtype=np.float32))
    assert info["commanded_moment"] == pytest.approx(0.1) and info["control_moment"] == 0.0  # 3 steps of delay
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


@pytest.fixture(scope="module")
def small_schedule():
    realistic = TIERS["realistic"].settings
    return build_schedule(realistic["actuator"], realistic["sensors"], ("h", "theta", "theta_rate"),
                          speeds=(2.0, 2.1, 2.2), heights=(None, 0.5), weights=SCHEDULE_WEIGHTS,
                          length=SCHEDULE_LENGTH)  # fmt: skip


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
    controller = GainScheduledLQG(small_schedule, ("h", "theta", "theta_rate"))
    with pytest.raises(ValueError, match="reset info"):
        controller.reset()
    with pytest.raises(RuntimeError, match="reset"):
        controller.predict(np.zeros(3))


def test_velocity_feedback_refuses_a_rate_the_tier_does_not_measure():
    with pytest.raises(ValueError, match="h_rate"):
        VelocityFeedback(2.0, -4.0, ("h", "theta", "theta_rate"))


# -- the flutter-speed search and the scores ----------------------------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("height", [0.5, None])
def test_flutter_speed_search_finds_the_open_loop_flutter_speed(height):
    speeds = [1.89, 1.90, 1.91, 1.92] if height == 0.5 else [2.09, 2.10, 2.11, 2.12]
    reference = critical_speed_from_damping(speeds, height=height)[0].V_c
    found = closed_loop_flutter_speed(OpenLoop(), "ideal", height)
    assert found == pytest.approx(reference, rel=0.01)
    assert reference <= found <= reference + SEARCH.resolution  # the lowest grid speed that no longer decays


@pytest.mark.slow
def test_gaming_probes_fail_the_scores_a_suppressing_controller_passes():
    controllers = {"open_loop": OpenLoop(), "gain_scheduled_lqg": GainScheduledLQG(_ideal_schedule()), **probes()}
    rows = {r["controller"]: r["summary"] for r in evaluate_cell(controllers, "ideal", *DESIGN_POINT, [0, 1], 2000)}
    good = rows["gain_scheduled_lqg"]
    assert good["suppressed"] == 2 and good["return"]["min"] >= REWARD_THRESHOLD
    for name in ("bang_bang", "constant_moment", "biased_loop"):
        probe = rows[name]
        assert probe["return"]["max"] < REWARD_THRESHOLD, name
    assert rows["bang_bang"]["saturation"]["min"] > 0.9  # the scores show what it pays
    constant = rows["constant_moment"]
    assert constant["suppressed"] == 0 and abs(constant["pitch_offset"]["mean"]) > SUPPRESSED_PITCH
    biased = rows["biased_loop"]
    assert biased["suppressed"] == 0 and biased["cycles_to_settle"]["never"] == 0  # settles, but not at zero
    assert biased["pitch_offset"]["mean"] > 2 * SUPPRESSED_PITCH and biased["pitch_oscillation"]["max"] < 1e-3


def _ideal_schedule() -> GainSchedule:
    return build_schedule(speeds=(1.9, 2.0), heights=(1.0, 0.5), weights=SCHEDULE_WEIGHTS, length=SCHEDULE_LENGTH)


def test_cycles_are_counted_on_the_true_pitch_not_the_measured_one():
    """A noisy sensor must not make a held plate look unsuppressed: the scores use the true state."""
    run = run_episode(OpenLoop(), "realistic", 1.9, 1.0, 0, 600)  # stable: the disturbance decays
    assert run["start"] == "disturbance"
    m = episode_metrics(run, 600, 15.0)
    assert m["suppressed"] and m["pitch_oscillation"] < SUPPRESSED_PITCH


def test_held_out_cases_lie_off_the_training_grid():
    for case in HELD_OUT:
        assert abs(round(case.reduced_speed / 0.01) * 0.01 - case.reduced_speed) > 1e-3
        assert case.height is None or abs(round(case.height / 0.05) * 0.05 - case.height) > 1e-3
        assert case.seed >= 1000
    assert len({(c.reduced_speed, c.height) for c in HELD_OUT}) == len(HELD_OUT)
    assert sum(c.plate != Plate() for c in HELD_OUT) >= 2


@pytest.mark.slow
def test_evaluate_cli_writes_standard_json_for_a_small_tier_run(tmp_path):
    out = tmp_path / "ev"
    argv = ["--tiers", "realistic", "--speeds", "2.25", "--heights", "0.6", "--seeds", "2",
            "--flutter-heights", "0.5", "--no-held-out", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    result = json.loads((out / "evaluation.json").read_text(), parse_constant=lambda c: pytest.fail(c))
    part = result["tiers"]["realistic"]
    names = {c["controller"] for c in part["cases"]}
    assert names == {"open_loop", "velocity_feedback", "lqg", "gain_scheduled_lqg", "ppo"}  # ppo: the committed one
    assert all(len(c["episodes"]) == 2 for c in part["cases"])
    assert len(part["flutter_speeds"]) == len(names) and len(part["margins"]) == 24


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
        make_tier("hard")


def test_train_config_of_a_tier_stacks_frames_and_uses_the_tier():
    from agents.config import TrainConfig

    config = TrainConfig.for_task("realistic")
    arguments = config.env_arguments()
    assert config.history_length > 1 and arguments["history_length"] == config.history_length
    assert arguments["actuator"] == TIERS["realistic"].settings["actuator"] and arguments["start"] == "auto"
    with pytest.raises(ValueError, match="task"):
        TrainConfig(task="hard")


def test_envelope_cells_are_the_draws_of_the_tier():
    from flutter_env.envs.tiers import envelope_cells

    cells = set(envelope_cells(TIERS["realistic"].settings))
    env = make_tier("realistic", start="disturbance")
    draws = {(info["reduced_speed"], info["height"]) for info in (env.reset(seed=s)[1] for s in range(300))}
    assert draws <= cells and len(cells) == 11 * 16 + 11


@pytest.mark.slow
def test_committed_ideal_policy_rests_at_zero_pitch_wherever_it_holds_the_plate():
    from agents.controllers import PPOController
    from agents.evaluate import DEFAULT_HEIGHTS, DEFAULT_POLICY, DEFAULT_SPEEDS

    ppo = PPOController(DEFAULT_POLICY)
    for v in DEFAULT_SPEEDS:
        for h in DEFAULT_HEIGHTS:
            m = episode_metrics(run_episode(ppo, "ideal", v, h, 0, 2000, start="auto"), 2000, 15.0)
            assert not m["terminated"] and abs(m["pitch_offset"]) <= 0.0005, (v, h, m["pitch_offset"])


@pytest.mark.slow
@pytest.mark.parametrize("tier", ["realistic", "disturbed"])
def test_committed_tier_policy_suppresses_every_held_out_case(tier):
    from agents.controllers import PPOController
    from agents.evaluate import policy_directory

    ppo = PPOController(policy_directory(tier))
    for case in HELD_OUT:
        run = run_episode(ppo, tier, case.reduced_speed, case.height, case.seed, 2000, case.plate, start="auto")
        m = episode_metrics(run, 2000, 15.0)
        assert m["suppressed"], case
        if tier == "realistic":  # in still air it rests at zero pitch (turbulence keeps moving it)
            assert abs(m["pitch_offset"]) <= 0.0005, (case, m["pitch_offset"])
