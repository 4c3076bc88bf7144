"""Residual RL on the gain-scheduled LQG or its phased loop: the batched loops are the single
one's, a zero correction is the LQG exactly, and a residual policy file runs in the benchmark on
its base (which the benchmark also runs alone)."""

import copy
import dataclasses

import numpy as np
import pytest

from agents.baselines import tier_channels
from agents.controllers import SETTLED_STEPS, GainScheduledLQG, PhasedLQG
from agents.policy_file import MLPActor, PolicyFile
from agents.residual import ResidualController

OBSERVATIONS = tier_channels("realistic")[0]


def _observations(rng, plates: int) -> np.ndarray:
    obs = rng.normal(0.0, 0.5, (plates, len(OBSERVATIONS)))
    obs[:, -2] = rng.uniform(2.0, 2.2, plates)  # airspeed
    obs[:, -1] = rng.choice([0.5, 4.0], plates)  # altimeter: near the ground or out of range
    return obs.astype(np.float32)  # as the env observes


def _batch_against_singles(make, plates: int, steps: int, reset_at: int, observe):
    """Loops of ``plates`` plates (``make(plates)``) and one-plate loops on the same observations
    (``observe(step)``), plate 2's episode ending at ``reset_at``: the batch acts as the singles
    do. Returns the batch, and what it was doing just before the reset."""
    batch, singles = make(plates), [make(1) for _ in range(plates)]
    before = None
    for step in range(steps):
        obs = observe(step)
        if step == reset_at:  # only plate 2's loop starts afresh
            before = copy.deepcopy(batch)
            batch.reset_plates(np.arange(plates) == 2)
            singles[2].reset()
        actions = np.clip(batch.commands(obs), -1, 1)
        batch.applied(actions)
        expected = [single.predict(o)[0] for single, o in zip(singles, obs)]
        np.testing.assert_array_equal(actions.astype(np.float32), expected)
    return batch, before


def test_batched_loops_are_the_single_loops(small_schedule, rng):
    def make(plates: int) -> GainScheduledLQG:
        return GainScheduledLQG(small_schedule, OBSERVATIONS, plates=plates)

    _batch_against_singles(make, 4, 30, 12, lambda step: _observations(rng, 4))


def _actor(hidden: int = 4, scale: float = 0.0) -> MLPActor:
    spec = PolicyFile("realistic", "residual_ppo", OBSERVATIONS, 1, True, 1,
                      residual={"base": "gain_scheduled_lqg", "bound": 0.5})  # fmt: skip
    rng = np.random.default_rng(3)
    weights = {
        "pi.0.weight": rng.normal(size=(hidden, spec.input_size)),
        "pi.0.bias": rng.normal(size=hidden),
        "action.weight": scale * rng.normal(size=(1, hidden)),
        "action.bias": np.zeros(1),
    }
    return MLPActor(spec, weights)


def test_a_zero_correction_is_the_lqg_and_a_large_one_is_bounded(small_schedule, rng):
    residual = ResidualController(GainScheduledLQG(small_schedule, OBSERVATIONS), _actor(), 0.5)
    lqg = GainScheduledLQG(small_schedule, OBSERVATIONS)
    for obs in _observations(rng, 40):
        assert residual.predict(obs)[0] == lqg.predict(obs)[0]
    loud = ResidualController(GainScheduledLQG(small_schedule, OBSERVATIONS), _actor(scale=100.0), 0.5)
    plain = GainScheduledLQG(small_schedule, OBSERVATIONS)
    for obs in _observations(rng, 40):
        base = float(np.clip(plain.commands(obs)[0], -1, 1))
        action = loud.predict(obs)[0]
        assert loud.lqg.last_action[0] == pytest.approx(action)  # the filter is fed the corrected action
        plain.applied(np.array([action]))  # the filter is fed what is applied, correction included
        assert abs(action - base) <= 0.5 + 1e-6 or abs(action) == 1.0


def test_a_policy_that_only_reads_the_lqg_acts_alone_on_its_command(small_schedule, rng):
    """``corrects=False`` (informed PPO): a zero actor commands nothing where the LQG commands a
    moment, and a loud one acts on the LQG's command, which it reads, without adding it."""
    quiet = ResidualController(GainScheduledLQG(small_schedule, OBSERVATIONS), _actor(), 1.0, corrects=False)
    loud = ResidualController(GainScheduledLQG(small_schedule, OBSERVATIONS), _actor(scale=1.0), 1.0, corrects=False)
    twin = GainScheduledLQG(small_schedule, OBSERVATIONS)  # fed what the loud one applies
    lqg = GainScheduledLQG(small_schedule, OBSERVATIONS)
    commands = []
    for obs in _observations(rng, 40):
        commands.append(lqg.predict(obs)[0])
        assert quiet.predict(obs)[0] == 0.0
        command = np.clip(twin.commands(obs)[0], -1, 1)
        expected = np.clip(loud.actor(np.append(obs, command).astype(np.float32)), -1, 1)[0]
        action = loud.predict(obs)[0]
        assert action == pytest.approx(expected, abs=1e-6)
        twin.applied(np.array([action]))
    assert np.abs(commands).max() > 0.1


@pytest.mark.parametrize("corrects", [True, False])
def test_the_residual_env_applies_the_lqg_plus_the_bounded_correction(small_schedule, corrects):
    from stable_baselines3.common.vec_env import DummyVecEnv

    import flutter_env  # noqa: F401
    from agents.residual import ResidualVecEnv
    from flutter_env.envs.tiers import make_tier

    def env():
        return make_tier("realistic", observations=OBSERVATIONS, start="disturbance")

    lqg = GainScheduledLQG(small_schedule, OBSERVATIONS, plates=2)
    venv = ResidualVecEnv(DummyVecEnv([env, env]), lqg, 0.5, corrects=corrects)
    venv.seed(0)
    obs = venv.reset()
    assert obs.shape == (2, len(OBSERVATIONS) + 1)  # the LQG's command is read too
    single = GainScheduledLQG(small_schedule, OBSERVATIONS)
    commanded = []
    for _ in range(20):
        command = single.commands(obs[0, :-1])[0]
        assert obs[0, -1] == pytest.approx(np.clip(command, -1, 1), rel=1e-6)
        expected = np.clip(command * corrects + 0.5 * np.float32(0.4), -1, 1)
        single.applied(np.array([expected]))
        obs, _, _, infos = venv.step(np.array([[0.4], [-0.4]], dtype=np.float32))
        commanded.append((infos[0]["commanded_moment"], float(np.float32(expected)) * 0.1))
    np.testing.assert_allclose(*zip(*commanded), rtol=1e-12)
    with pytest.raises(ValueError, match="plates"):
        ResidualVecEnv(DummyVecEnv([env]), GainScheduledLQG(small_schedule, OBSERVATIONS, plates=2))


def test_a_residual_policy_file_runs_on_the_tiers_lqg(tmp_path, small_schedule):
    from agents.baselines import learned_controller
    from agents.policy_file import save_policy

    actor = _actor(scale=1.0)
    weights = {
        f"{n}.{p}": a for n, layer in zip(["pi.0", "action"], actor.layers) for p, a in zip(("weight", "bias"), layer)
    }
    save_policy(tmp_path, actor.spec, weights)
    controller = learned_controller(tmp_path, "realistic", small_schedule)
    assert isinstance(controller, ResidualController) and controller.bound == 0.5 and controller.corrects
    assert controller.env_arguments["observations"] == OBSERVATIONS
    informed = PolicyFile("realistic", "informed_ppo", OBSERVATIONS, 1, True, 1,
                          residual={"base": "gain_scheduled_lqg", "bound": 1.0, "corrects": False})  # fmt: skip
    save_policy(tmp_path, informed, weights)
    controller = learned_controller(tmp_path, "realistic", small_schedule)
    assert controller.name == "informed_ppo" and not controller.corrects and controller.bound == 1.0
    assert actor.spec.corrects and not informed.corrects and not dataclasses.replace(informed, residual=None).corrects


def test_batched_phased_loops_are_the_single_loops(small_schedule, rng):
    from agents.baselines import PHASED_WEIGHTS, SCHEDULE_LENGTH
    from agents.lqg import build_schedule
    from flutter_env.envs.tiers import TIERS

    realistic = TIERS["realistic"].settings
    cheaper = build_schedule(realistic["actuator"], realistic["sensors"], ("h", "theta", "theta_rate"),
                             speeds=(2.0, 2.2), heights=(None, 0.5), weights=PHASED_WEIGHTS,
                             length=SCHEDULE_LENGTH)  # fmt: skip

    def phased(count: int) -> PhasedLQG:
        loops = (GainScheduledLQG(schedule, OBSERVATIONS, plates=count) for schedule in (small_schedule, cheaper))
        return PhasedLQG(*loops)

    def observe(step: int) -> np.ndarray:
        obs = _observations(rng, 3)
        obs[:, 1] = rng.normal(0.0, 0.01, 3)  # pitch (scaled): settled, but for plate 1 now and then
        if step % 97 == 0:
            obs[1, 1] = 0.5
        return obs

    # plate 2's episode ends while it regulates
    batch, before = _batch_against_singles(phased, 3, 2 * SETTLED_STEPS + 50, SETTLED_STEPS + 20, observe)
    assert before.regulating[2] and list(batch.regulating) == [True, False, True]


def test_a_policy_file_on_the_phased_loop_runs_on_it_and_an_unknown_base_is_refused(tmp_path, monkeypatch):
    from agents import baselines
    from agents.baselines import learned_controller
    from agents.policy_file import save_policy

    # the tier's grid cut to four points (the full one takes seconds per schedule)
    monkeypatch.setattr(baselines, "schedule_speeds", lambda tier: (2.1, 2.3))
    monkeypatch.setattr(baselines, "SCHEDULE_HEIGHTS", (None, 0.5))
    actor = _actor(scale=1.0)
    spec = PolicyFile("realistic", "phased_residual_ppo", OBSERVATIONS, 1, True, 1,
                      residual={"base": "phased_lqg", "bound": 0.5})  # fmt: skip
    weights = {
        f"{n}.{p}": a for n, layer in zip(["pi.0", "action"], actor.layers) for p, a in zip(("weight", "bias"), layer)
    }
    save_policy(tmp_path, spec, weights)
    controller = learned_controller(tmp_path, "realistic")
    assert isinstance(controller, ResidualController) and isinstance(controller.lqg, PhasedLQG)
    assert controller.name == "phased_residual_ppo"
    # in the benchmark the phased baseline is that base loop alone, the two on the same designs
    controllers = baselines.build_controllers("realistic", [tmp_path])
    phased, policy = controllers["phased_lqg"], controllers["phased_residual_ppo"]
    assert isinstance(phased, PhasedLQG) and isinstance(policy, ResidualController)
    assert policy.lqg.regulation.schedule is phased.regulation.schedule
    assert policy.lqg.recovery.schedule is phased.recovery.schedule is controllers["gain_scheduled_lqg"].schedule
    assert phased.regulation.schedule is not phased.recovery.schedule
    with pytest.raises(ValueError, match="phased_lqg"):
        PolicyFile("realistic", "residual_ppo", OBSERVATIONS, 1, True, 1, residual={"base": "lqg", "bound": 0.5})
    for bad in ({"corrects": "no"}, {"adds": True}):
        with pytest.raises(ValueError, match="corrects"):
            PolicyFile("realistic", "informed_ppo", OBSERVATIONS, 1, True, 1,
                       residual={"base": "gain_scheduled_lqg", "bound": 1.0, **bad})  # fmt: skip
