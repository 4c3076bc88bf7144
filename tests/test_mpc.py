"""The rate-aware MPC (agents.mpc): the LQR where no limit binds, plans the actuator delivers
without meeting its rate limit, independent plates, and what it recovers on the hard tier."""

from dataclasses import replace

import numpy as np
import pytest

from agents.baselines import tier_channels
from agents.mpc import GainScheduledMPC, MPCDesign, MPCSettings
from flutter_env.envs.actuation import Actuator, ActuatorState
from flutter_env.envs.tiers import TIERS

OBSERVATIONS = tier_channels("realistic")[0]
ACTUATOR = TIERS["realistic"].settings["actuator"]
MAX_MOMENT = 0.1  # the env's full command (EnvConfig.max_control_moment)


def _plate_state(design, rng, size: float) -> np.ndarray:
    """An estimate with the plate in motion and the actuator and sensors at rest (their states 0)."""
    state = np.zeros(design.A.shape[0])
    state[: design.model_states] = rng.normal(0.0, size, design.model_states)
    return state


def test_where_no_limit_binds_the_plan_starts_with_the_lqr_command(small_schedule, rng):
    design = small_schedule.designs[1][1]  # V = 2.1, H = 0.5: above the flutter speed there
    program = MPCDesign(design, ACTUATOR, MPCSettings(horizon=40, block=1, tolerance=1e-10), MAX_MOMENT)
    state = _plate_state(design, rng, 1.0)
    lqr = float(-(design.K @ state)[0])  # python-control's dlqr on the same plant and cost
    state *= 0.05 / abs(lqr)  # a command of 0.05: inside the saturation and the rate bound
    plan, _ = program.plan(state)
    assert np.max(np.abs(plan)) < 1.0
    assert plan[0] == pytest.approx(-(design.K @ state)[0], rel=1e-5)


def test_a_plan_is_delivered_without_meeting_the_rate_limit_and_uses_it(small_schedule, rng):
    design = small_schedule.designs[2][1]  # V = 2.2, H = 0.5
    settings = MPCSettings()
    program = MPCDesign(design, ACTUATOR, settings, MAX_MOMENT)
    state = _plate_state(design, rng, 1.0)
    state *= 5.0 / abs(float((design.K @ state)[0]))  # the LQR would command 5 x full
    plan, _ = program.plan(state)
    commands = np.repeat(plan, settings.block)[: settings.horizon] * MAX_MOMENT
    limited, free = ActuatorState(ACTUATOR, design.step), ActuatorState(replace(ACTUATOR, rate_limit=None), design.step)
    delivered, unlimited, gaps = [], [], []
    for k, command in enumerate(commands):
        if k >= ACTUATOR.delay:  # the command that reaches the lag this step, against the lag's moment
            gaps.append(abs(commands[k - ACTUATOR.delay] - free.moment))
        delivered.append(limited.apply(command))
        unlimited.append(free.apply(command))
    rate_bound = ACTUATOR.rate_limit * ACTUATOR.time_constant
    assert max(gaps) == pytest.approx(rate_bound, rel=1e-3)  # the plan uses the full rate
    np.testing.assert_allclose(delivered, unlimited, rtol=0, atol=1e-6 * MAX_MOMENT)
    assert np.max(np.abs(plan)) <= 1.0 + 1e-6


def test_batched_plans_are_the_single_plates_plans_whatever_ran_before(small_schedule, rng):
    """OSQP keeps its step size and last solution between solves: each plate's plan must not
    depend on the other plates' programs or on an episode that ran before."""

    def observe() -> np.ndarray:
        obs = rng.normal(0.0, 0.5, (3, len(OBSERVATIONS)))
        obs[:, -2] = rng.uniform(2.0, 2.2, 3)
        obs[:, -1] = rng.choice([0.5, 4.0], 3)
        return obs.astype(np.float32)

    sequence = [observe() for _ in range(60)]
    single = GainScheduledMPC(small_schedule, ACTUATOR, OBSERVATIONS)
    expected = []
    for plate in range(3):  # one controller, one episode after another
        single.reset()
        expected.append([single.predict(obs[plate])[0] for obs in sequence])
    batch = GainScheduledMPC(small_schedule, ACTUATOR, OBSERVATIONS, plates=3)
    for step, obs in enumerate(sequence):
        actions = np.clip(batch.commands(obs), -1.0, 1.0)
        batch.applied(actions)
        np.testing.assert_array_equal(actions.astype(np.float32), [expected[p][step] for p in range(3)])


def test_a_pickled_controller_plans_as_the_original(small_schedule, rng):
    """The benchmark sends its controllers to joblib's workers: OSQP's solver is made anew there."""
    import pickle

    controller = GainScheduledMPC(small_schedule, ACTUATOR, OBSERVATIONS)
    controller.reset()
    observations = [np.concatenate([rng.normal(0.0, 0.5, 3), [2.1, 0.5]]).astype(np.float32) for _ in range(20)]
    before = [controller.predict(obs) for obs in observations[:10]]
    copy = pickle.loads(pickle.dumps(controller))
    assert before and np.array_equal([controller.predict(o) for o in observations[10:]],
                                     [copy.predict(o) for o in observations[10:]])  # fmt: skip


def test_bad_settings_and_a_rate_limit_without_a_lag_are_refused(small_schedule):
    for bad in ({"horizon": 0}, {"block": True}, {"horizon": 10, "block": 20}, {"tolerance": float("nan")}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            MPCSettings(**bad)
    with pytest.raises(ValueError, match="no lag"):
        MPCDesign(small_schedule.designs[0][0], Actuator(rate_limit=0.05), MPCSettings(), MAX_MOMENT)


@pytest.mark.slow
def test_on_the_hard_tier_the_mpc_recovers_where_the_gain_scheduled_lqg_strikes_the_ground():
    from agents.baselines import build_controllers, tier_schedules
    from agents.benchmark import evaluate_case
    from agents.splits import split_cases

    schedule, regulation = tier_schedules("hard")
    controllers = build_controllers("hard", [], schedule, regulation)
    case = next(c for c in split_cases("validation", "hard") if (c.reduced_speed, c.height) == (2.44, 0.42))
    keep = {name: controllers[name] for name in ("open_loop", "gain_scheduled_lqg", "gain_scheduled_mpc")}
    result = evaluate_case(keep, "hard", case, 2000)
    assert all(s.recovery.ground_strike for s in result.scores["gain_scheduled_lqg"])
    assert not any(s.recovery.ground_strike for s in result.scores["gain_scheduled_mpc"])
    assert min(s.normalised for s in result.scores["gain_scheduled_mpc"]) > 0.3
