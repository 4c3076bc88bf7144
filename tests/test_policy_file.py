"""The policy files: nothing planted in a policy folder runs, a policy states what it was trained
on, and the NumPy actor acts as SB3's policy does."""

import base64
import json
import pickle
import zipfile

import numpy as np
import pytest

from agents.controllers import PolicyController
from agents.policy_file import (
    METADATA,
    WEIGHTS,
    MLPActor,
    PolicyFile,
    PolicyMismatch,
    UnsafePolicyFile,
    actor_from_sb3,
    convert_sb3,
    load_policy,
    make_actor,
    save_policy,
)


class _Payload:
    """Pickled, it runs code when it is loaded: here it writes a marker file."""

    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (exec, (f"open({self.marker!r}, 'w').write('ran')",))


def _plant_sb3_zip(folder, marker):
    folder.mkdir(parents=True, exist_ok=True)
    entry = {":type:": "<class 'x'>", ":serialized:": base64.b64encode(pickle.dumps(_Payload(marker))).decode()}
    with zipfile.ZipFile(folder / "model.zip", "w") as archive:
        archive.writestr("data", json.dumps({"policy_class": entry}))
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    (folder / "config.json").write_text(json.dumps({"task": "realistic", "history_length": 1}))


def _spec(**changes) -> PolicyFile:
    return PolicyFile(**{"tier": "realistic", "algorithm": "ppo", "observations": ("h", "theta", "theta_rate"),
                         "history_length": 2, "resting": True, "layers": 1, **changes})  # fmt: skip


def _weights(rng, spec: PolicyFile, hidden: int = 8) -> dict:
    return {
        "pi.0.weight": rng.normal(size=(hidden, spec.observation_size)),
        "pi.0.bias": rng.normal(size=hidden),
        "action.weight": rng.normal(size=(1, hidden)),
        "action.bias": rng.normal(size=1),
    }


def test_a_payload_planted_in_an_sb3_zip_never_runs(tmp_path):
    marker = tmp_path / "ran"
    folder = tmp_path / "policy"
    _plant_sb3_zip(folder, marker)
    with pytest.raises(UnsafePolicyFile, match="pickles"):
        load_policy(folder)
    with pytest.raises(UnsafePolicyFile, match="trust=True"):
        convert_sb3(folder, "realistic")
    with pytest.raises(UnsafePolicyFile):
        PolicyController(folder, "realistic")
    assert not marker.exists()
    # the payload is real: unpickling the planted file does run it
    pickle.loads((folder / "vecnormalize.pkl").read_bytes())
    assert marker.read_text() == "ran"


def test_the_safe_files_load_without_reading_a_planted_pickle(tmp_path, rng):
    marker = tmp_path / "ran"
    folder = tmp_path / "policy"
    _plant_sb3_zip(folder, marker)
    spec = _spec()
    save_policy(folder, spec, _weights(rng, spec))
    controller = PolicyController(folder, "realistic")
    assert controller.predict(np.zeros(6, dtype=np.float32)).shape == (1,)
    assert not marker.exists()
    assert controller.env_arguments == {"observations": spec.observations, "history_length": 2}


def test_a_policy_for_another_tier_is_refused_by_name(tmp_path, rng):
    spec = _spec()
    save_policy(tmp_path, spec, _weights(rng, spec))
    with pytest.raises(PolicyMismatch, match="trained on the realistic tier, not disturbed"):
        PolicyController(tmp_path, "disturbed")


def test_damaged_or_foreign_policy_files_are_named(tmp_path, rng):
    spec = _spec()
    save_policy(tmp_path, spec, _weights(rng, spec))
    (tmp_path / WEIGHTS).write_bytes(b"not a safetensors file")
    with pytest.raises(ValueError, match=WEIGHTS):
        load_policy(tmp_path)
    save_policy(tmp_path, spec, _weights(rng, spec))
    data = json.loads((tmp_path / METADATA).read_text())
    (tmp_path / METADATA).write_text(json.dumps({**data, "format": 99}))
    with pytest.raises(ValueError, match="format 99"):
        load_policy(tmp_path)
    with pytest.raises(FileNotFoundError, match="train.py"):
        load_policy(tmp_path / "empty")


def test_weights_that_do_not_fit_the_description_are_refused(rng):
    spec = _spec()
    weights = _weights(rng, spec)
    weights["pi.0.weight"] = weights["pi.0.weight"][:, :5]
    with pytest.raises(ValueError, match="2 frames = 6"):
        MLPActor(spec, weights)
    with pytest.raises(ValueError, match="unknown observations"):
        _spec(observations=("theta", "thta"))


def test_the_resting_actor_commands_nothing_at_rest_whatever_the_operating_point(rng):
    spec = _spec(observations=("h", "theta", "reduced_speed", "height"))
    actor = MLPActor(spec, _weights(rng, spec))
    rest = np.array([0.0, 0.0, 2.2, 0.4] * 2, dtype=np.float32)
    assert actor(rest)[0] == 0.0
    assert actor(rest + np.array([0.1, 0.0, 0.0, 0.0] * 2, dtype=np.float32))[0] != 0.0


def _trained_briefly(algorithm: str, spec: PolicyFile):
    """An SB3 model of ``algorithm`` with a resting actor, after a few steps of training."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO, SAC

    import flutter_env  # noqa: F401
    from agents.policies import RestingPolicy, RestingSACPolicy

    env = gym.make("PlateFlutterGround-v0", observations=spec.observations, history_length=2, start="disturbance")
    policy_kwargs = {"net_arch": [16, 16], "rest_mask": spec.rest_mask().tolist()}
    if algorithm == "ppo":
        model = PPO(RestingPolicy, env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu",
                    policy_kwargs=policy_kwargs)  # fmt: skip
    else:
        model = SAC(RestingSACPolicy, env, learning_starts=32, batch_size=32, seed=0, device="cpu",
                    policy_kwargs={**policy_kwargs, "activation_fn": torch.nn.Tanh, "log_std_init": -1.0})  # fmt: skip
    model.learn(96)
    return model


@pytest.mark.parametrize("algorithm, squash", [("ppo", "clip"), ("sac", "tanh")])
def test_the_numpy_actor_acts_as_the_sb3_policy_and_rests_at_rest(algorithm, squash, tmp_path):
    """A resting policy trained briefly by SB3 (PPO's clipped mean, SAC's squashed one),
    exported: the same deterministic actions, and nothing at rest whatever the operating point."""
    spec = _spec(tier="ideal", algorithm=algorithm, observations=("h", "theta", "theta_rate", "reduced_speed"),
                 layers=2, squash=squash)  # fmt: skip
    model = _trained_briefly(algorithm, spec)
    save_policy(tmp_path, spec, actor_from_sb3(model.policy, spec))
    actor = load_policy(tmp_path)
    obs = np.random.default_rng(0).normal(0.0, 1.5, (200, spec.observation_size)).astype(np.float32)
    expected, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(actor(obs), expected, atol=1e-6)
    assert np.abs(expected).max() > 0.01  # a policy that acts, so the comparison means something
    rest = obs * spec.rest_mask()
    np.testing.assert_array_equal(model.predict(rest, deterministic=True)[0], 0.0)
    np.testing.assert_array_equal(actor(rest), 0.0)


def test_an_unknown_squash_is_refused_by_name():
    with pytest.raises(ValueError, match="squash must be one of"):
        _spec(squash="sigmoid")


def test_the_numpy_recurrent_actor_acts_as_the_sb3_contrib_lstm_policy_step_by_step(tmp_path):
    """A RecurrentPPO policy trained briefly, exported: over two episodes of eight plates, with
    its cells carried between steps and forgotten at a reset, the same deterministic actions."""
    import gymnasium as gym
    from sb3_contrib import RecurrentPPO

    import flutter_env  # noqa: F401

    spec = _spec(tier="ideal", algorithm="recurrent_ppo", observations=("h", "theta", "theta_rate", "reduced_speed"),
                 history_length=1, resting=False, layers=2, lstm_hidden=8)  # fmt: skip
    env = gym.make("PlateFlutterGround-v0", observations=spec.observations, start="disturbance")
    model = RecurrentPPO("MlpLstmPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu",
                         policy_kwargs={"net_arch": [16, 16], "lstm_hidden_size": 8})  # fmt: skip
    model.learn(64)
    save_policy(tmp_path, spec, actor_from_sb3(model.policy, spec))
    actor = load_policy(tmp_path)
    obs = np.random.default_rng(0).normal(0.0, 1.5, (2, 30, 8, spec.observation_size)).astype(np.float32)
    for episode in obs:
        actor.reset()
        state, starts, actions = None, np.ones(8, dtype=bool), []
        for step in episode:
            expected, state = model.predict(step, state=state, episode_start=starts, deterministic=True)
            starts = np.zeros(8, dtype=bool)
            np.testing.assert_allclose(actor(step), expected, atol=1e-5)
            actions.append(expected)
        assert np.std(actions, axis=0).min() > 1e-3  # a policy whose action changes, so the cells matter
    controller = PolicyController(tmp_path, "ideal")
    first = [controller.predict(o) for o in obs[0, :5, 0]]
    controller.reset()
    np.testing.assert_array_equal([controller.predict(o) for o in obs[0, :5, 0]], first)  # the reset forgets


def test_a_recurrent_policy_file_that_does_not_fit_its_lstm_is_refused(rng):
    spec = _spec(resting=False, lstm_hidden=4)
    weights = {**_weights(rng, spec), "pi.0.weight": rng.normal(size=(8, 4))}
    with pytest.raises(ValueError, match="missing tensors"):
        make_actor(spec, weights)
    lstm = {"lstm.weight_ih": rng.normal(size=(16, 5)), "lstm.weight_hh": rng.normal(size=(16, 4)),
            "lstm.bias_ih": rng.normal(size=16), "lstm.bias_hh": rng.normal(size=16)}  # fmt: skip
    with pytest.raises(ValueError, match=r"lstm.weight_ih \(16, 5\)"):
        make_actor(spec, {**weights, **lstm})
    with pytest.raises(ValueError, match="cannot be resting"):
        _spec(resting=True, lstm_hidden=4)
