"""Controllers, the training job and the evaluation."""

import json
import subprocess
import sys

import numpy as np
import pytest

from agents.controllers import LQG, OpenLoop, PPOController, VelocityFeedback
from agents.evaluate import DEFAULT_POLICY, DESIGN_POINT, _cell, episode_metrics
from agents.linear_model import identify
from flutter_env.analysis import zero_crossing
from flutter_env.stability import critical_speed_from_damping


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(tmp_path_factory.getbasetemp() / "lco-cache"))


@pytest.fixture(scope="module")
def design_model():
    return identify(*DESIGN_POINT, length=1000)


def test_identified_model_reproduces_the_flutter_speed(design_model):
    below = identify(1.90, 0.5, length=1000)
    model_vc = zero_crossing(np.array([1.90, 1.95]), np.array([below.growth_rate, design_model.growth_rate])).V_c
    uvlm_vc = critical_speed_from_damping([1.89, 1.90, 1.91, 1.92], height=0.5)[0].V_c
    assert model_vc == pytest.approx(uvlm_vc, rel=0.03)


def test_controllers_obey_the_action_bounds(design_model, rng):
    controllers = [OpenLoop(), VelocityFeedback(2.0, -4.0), LQG(design_model)]
    if (DEFAULT_POLICY / "model.zip").exists():
        controllers.append(PPOController(DEFAULT_POLICY))
    for controller in controllers:
        controller.reset()
        for _ in range(50):
            action = controller.predict(rng.normal(scale=5.0, size=4).astype(np.float32))
            assert action.shape == (1,) and action.dtype == np.float32 and -1.0 <= action[0] <= 1.0


def test_metrics_on_a_synthetic_decay():
    n, steps = 20, 3000
    s = np.arange(steps + 1) * 2.0 / n
    theta = 0.2 * np.exp(-0.02 * s) * np.sin(0.4 * s)
    run = {"theta": theta, "h": 0.5 * theta, "moment": np.full(steps, 0.05), "saturated": 300,
           "termination": None, "n_elements": n}  # fmt: skip
    m = episode_metrics(run, reference_pitch=0.2, reference_plunge=0.1, period=2 * np.pi / 0.4)
    # |theta| < 0.05 * 0.2 once 0.2 exp(-0.02 s) < 0.01: s > 150, within one period of samples
    assert 140 < m["time_to_suppress"] < 151
    assert m["pitch_reduction"] > 0.99 and m["plunge_reduction"] > 0.99
    assert m["rms_moment"] == pytest.approx(0.05) and m["saturation"] == pytest.approx(0.1)
    assert not m["ground_strike"]


def test_lqr_suppresses_the_design_lco(design_model):
    rows = {r["controller"]: r for r in _cell({"open_loop": OpenLoop(), "lqr": LQG(design_model)}, *DESIGN_POINT, 0, 2500)}
    assert rows["open_loop"]["pitch_reduction"] == pytest.approx(0.0, abs=0.02)
    assert rows["lqr"]["pitch_reduction"] > 0.95 and rows["lqr"]["peak_moment"] <= 0.1


def test_train_runs_end_to_end_and_writes_a_loadable_model(tmp_path):
    out = tmp_path / "run"
    subprocess.run(
        [sys.executable, "train.py", "--total-timesteps", "1024", "--n-envs", "1", "--out", str(out),
         "--no-evaluate", "--no-progress"],
        check=True, capture_output=True, text=True,
    )  # fmt: skip
    config = json.loads((out / "config.json").read_text())
    assert config["total_timesteps"] == 1024
    controller = PPOController(out)
    assert controller.predict(np.zeros(4, dtype=np.float32)).shape == (1,)


def test_committed_policy_loads_and_runs():
    from flutter_env.envs import PlateFlutterGroundEnv

    controller = PPOController(DEFAULT_POLICY)
    env = PlateFlutterGroundEnv(start="disturbance")
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, *_ = env.step(controller.predict(obs))


def test_missing_policy_tells_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="train.py"):
        PPOController(tmp_path)


@pytest.mark.slow
def test_committed_ppo_policy_meets_the_near_ground_target():
    rows = {r["controller"]: r for r in _cell({"open_loop": OpenLoop(), "ppo": PPOController(DEFAULT_POLICY)}, 1.95, 0.5, 0, 3000)}
    ppo = rows["ppo"]
    assert ppo["pitch_reduction"] >= 0.95
    assert ppo["cycles_to_suppress"] is not None and ppo["cycles_to_suppress"] <= 10
    assert ppo["peak_moment"] <= 0.1 + 1e-12 and not ppo["ground_strike"]
