"""Expert-guided PPO (agents.imitation): the demonstrations label the expert's (the LQG's or the
MPC's) clean command and feed its filter what was applied, cloning fits the expert, the frozen
actor stays fixed while the critic learns, and a clone of the LQG holds the plate as the LQG does."""

import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

from agents.baselines import tier_channels
from agents.config import TrainConfig
from agents.controllers import GainScheduledLQG
from agents.imitation import Demonstrations, FrozenActorCallback, clone, demonstrate

OBSERVATIONS = tier_channels("realistic")[0]


@pytest.fixture(autouse=True)
def one_thread():
    """A small network's updates are quicker on one thread than on cores other work is using."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


class Recorder(VecEnvWrapper):
    """The actions a vector env was given, step by step."""

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self.actions: list[np.ndarray] = []

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions):
        self.actions.append(np.asarray(actions).reshape(-1).copy())
        self.venv.step_async(actions)

    def step_wait(self):
        return self.venv.step_wait()


def _venv(plates: int = 2) -> Recorder:
    import flutter_env  # noqa: F401
    from flutter_env.envs.tiers import make_tier

    def env():
        return make_tier("realistic", observations=OBSERVATIONS, start="disturbance")

    venv = Recorder(DummyVecEnv([env] * plates))
    venv.seed(0)
    return venv


def _model(venv, algo: str = "bc_ppo", **changes):
    from stable_baselines3 import PPO

    config = TrainConfig.for_task("realistic", algo, observations=OBSERVATIONS, history_length=1)
    return PPO(env=venv, seed=0, verbose=0, **{**config.ppo_arguments(), **changes})


def _lqg(schedule, plates: int) -> GainScheduledLQG:
    return GainScheduledLQG(schedule, OBSERVATIONS, plates=plates)


def _mpc(schedule, plates: int) -> GainScheduledLQG:
    from agents.mpc import GainScheduledMPC
    from flutter_env.envs.tiers import TIERS

    return GainScheduledMPC(schedule, TIERS["realistic"].settings["actuator"], OBSERVATIONS, plates=plates)


@pytest.mark.parametrize("expert", [_lqg, _mpc], ids=["lqg", "mpc"])
def test_demonstrations_label_the_clean_command_and_feed_the_filter_what_is_applied(small_schedule, expert):
    venv = _venv()
    shown = demonstrate(venv, expert(small_schedule, 2), 41, noise=0.2, seed=0)
    assert shown.env_steps == 42 and shown.observations.shape == (42, len(OBSERVATIONS))
    applied = np.concatenate(venv.actions)
    # the explorer's noise is on what is applied, not on the labels
    free = np.abs(applied) < 1
    assert 0.1 < np.std((applied - shown.commands)[free]) < 0.3
    # an expert fed the observations and what was applied issues exactly the labels
    replay = expert(small_schedule, 2)
    for step in range(21):
        rows = slice(2 * step, 2 * step + 2)
        # (the env received float32 actions; the filter, their float64 originals)
        np.testing.assert_allclose(np.clip(replay.commands(shown.observations[rows]), -1, 1), shown.commands[rows],
                                   rtol=1e-6, atol=1e-7)  # fmt: skip
        replay.applied(applied[rows])
    again = demonstrate(_venv(), expert(small_schedule, 2), 41, noise=0.2, seed=0)
    assert np.array_equal(again.observations, shown.observations) and np.array_equal(again.commands, shown.commands)
    with pytest.raises(ValueError, match="loops for 2 plates"):
        demonstrate(venv, expert(small_schedule, 3), 10, noise=0.0, seed=0)


def test_cloning_fits_an_experts_feedback_law():
    rng = np.random.default_rng(0)
    observations = rng.normal(0.0, 0.5, (2000, len(OBSERVATIONS))).astype(np.float32)
    observations[:, -2:] = rng.uniform(1.9, 2.3, (2000, 2))  # airspeed, altimeter: the operating point
    gains = np.array([0.3, -1.5, 0.8, 0.0, 0.0])[: len(OBSERVATIONS)]
    commands = np.clip(observations[:, :-2] @ gains[:-2], -1, 1).astype(np.float32)  # 0 at rest
    shown = Demonstrations(observations, commands, 2000)
    models = [_model(_venv(), batch_size=256) for _ in range(2)]  # a batch within the 2 x 128-step rollout
    reports = [clone(m.policy, shown, epochs=30, batch_size=128, learning_rate=1e-3, seed=0) for m in models]
    assert reports[0].rms_error_before > 0.8 * reports[0].rms_command  # the untrained actor commands almost nothing
    assert reports[0].rms_error_after < 0.1 * reports[0].rms_command
    # same seed, same clone, bit for bit
    assert all(torch.equal(a, b) for a, b in zip(*(m.policy.parameters() for m in models)))


def test_the_frozen_actor_keeps_its_weights_while_the_critic_learns():
    model = _model(_venv(), n_steps=32, batch_size=32, n_epochs=2)
    policy = model.policy
    actor = [*policy.mlp_extractor.policy_net.parameters(), *policy.action_net.parameters(), policy.log_std]
    critic = [*policy.mlp_extractor.value_net.parameters(), *policy.value_net.parameters()]

    def copy(parameters):
        return [p.detach().clone() for p in parameters]

    actor0, critic0 = copy(actor), copy(critic)
    model.learn(64, callback=FrozenActorCallback(until=128))  # one rollout of 2 x 32 steps
    assert all(torch.equal(a, b) for a, b in zip(actor0, actor))
    assert all(p.requires_grad for p in actor[:-2] + actor[-1:])  # released when training ends (not the fixed bias)
    assert not all(torch.equal(a, b) for a, b in zip(critic0, critic))
    model.learn(64, callback=FrozenActorCallback(until=128), reset_num_timesteps=False)  # the rollout reaching 128
    assert not all(torch.equal(a, b) for a, b in zip(actor0, actor))


@pytest.mark.parametrize("algo, expert", [("bc_ppo", "gain_scheduled_lqg"), ("mpc_bc_ppo", "gain_scheduled_mpc")])
def test_expert_guided_ppo_needs_a_budget_beyond_its_demonstrations(algo, expert):
    with pytest.raises(ValueError, match=f"{algo}'s demonstrations.*nothing of total_timesteps"):
        TrainConfig.for_task("realistic", algo, total_timesteps=50_000)
    config = TrainConfig.for_task("realistic", algo, total_timesteps=500_000)
    assert config.policy_file().residual is None and config.rest_mask()[-1] == 1.0  # acts alone, on the operating point
    assert config.expert == expert and config.log_std_init == -2.0  # it starts from its expert's play


@pytest.mark.slow  # 8,192 demonstration steps, the clone's fit and three episodes
def test_a_clone_of_the_lqg_suppresses_flutter_as_the_lqg_does(small_schedule):
    from agents.benchmark import evaluate_case
    from agents.controllers import OpenLoop, PolicyController
    from agents.policy_file import MLPActor, actor_from_sb3
    from agents.splits import Case
    from flutter_env.envs.sb3 import SB3VecEnv
    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    config = TrainConfig.for_task("realistic", "bc_ppo", total_timesteps=500_000)
    plates = PlateFlutterGroundVectorEnv(num_envs=8, num_threads=2, max_episode_steps=config.episode_steps,
                                         **config.env_arguments())  # fmt: skip
    venv = SB3VecEnv(plates)
    from stable_baselines3 import PPO

    model = PPO(env=venv, seed=0, verbose=0, **config.ppo_arguments())
    shown = demonstrate(venv, GainScheduledLQG(small_schedule, config.observed, plates=8), 8192, noise=0.14, seed=0)
    report = clone(model.policy, shown, epochs=30, batch_size=512, learning_rate=6e-4, seed=0)
    assert report.rms_error_after < 0.25 * report.rms_command
    spec = config.policy_file()
    clone_ = PolicyController.from_actor(MLPActor(spec, actor_from_sb3(model.policy, spec)))
    lqg = GainScheduledLQG(small_schedule, config.observed)
    result = evaluate_case({"open_loop": OpenLoop(), "clone": clone_, "lqg": lqg}, "realistic",
                           Case("near", "envelope", 2.1, 0.5, (0,)), 2000)  # fmt: skip
    (cloned,), (expert,) = result.scores["clone"], result.scores["lqg"]
    assert expert.success and cloned.success
    assert cloned.normalised > expert.normalised - 0.05


def test_cloning_is_refused_for_an_algorithm_without_an_expert():
    from train import clone_expert

    with pytest.raises(ValueError, match="ppo is not cloned from an expert"):
        clone_expert(None, TrainConfig.for_task("realistic", "ppo"), None, None, None, print)
