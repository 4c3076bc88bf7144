"""Controllers, the training job and the evaluation."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import assert_usage_error, closed_port

from agents.controllers import LQG, OpenLoop, PPOController, VelocityFeedback
from agents.evaluate import DEFAULT_POLICY, DESIGN_POINT, evaluate_cell
from agents.linear_model import identify
from agents.lqg import design_lqg
from agents.metrics import episode_metrics
from agents.probes import probes
from flutter_env.analysis import zero_crossing
from flutter_env.stability import critical_speed_from_damping


@pytest.fixture(autouse=True)
def private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(tmp_path_factory.getbasetemp() / "lco-cache"))


@pytest.fixture(scope="module")
def design_model():
    return identify(*DESIGN_POINT, length=1000)


@pytest.mark.slow
def test_identified_model_reproduces_the_flutter_speed(design_model):
    below = identify(1.90, 0.5, length=1000)
    model_vc = zero_crossing(np.array([1.90, 1.95]), np.array([below.growth_rate, design_model.growth_rate])).V_c
    uvlm_vc = critical_speed_from_damping([1.89, 1.90, 1.91, 1.92], height=0.5)[0].V_c
    assert model_vc == pytest.approx(uvlm_vc, rel=0.03)


def test_controllers_obey_the_action_bounds(design_model, rng):
    controllers = [OpenLoop(), VelocityFeedback(2.0, -4.0), LQG(design_lqg(design_model))]
    if (DEFAULT_POLICY / "model.zip").exists():
        controllers.append(PPOController(DEFAULT_POLICY))
    for controller in controllers:
        controller.reset()
        for _ in range(50):
            action = controller.predict(rng.normal(scale=5.0, size=4).astype(np.float32))
            assert action.shape == (1,) and action.dtype == np.float32 and -1.0 <= action[0] <= 1.0


def _synthetic_run(theta: np.ndarray, n: int = 20) -> dict:
    steps = len(theta) - 1
    return {
        "theta": theta,
        "h": 0.5 * theta,
        "moment": np.full(steps, 0.05),
        "command": np.r_[np.ones(steps // 10), np.zeros(steps - steps // 10)],
        "rewards": np.full(steps, 0.5),
        "termination": None,
        "n_elements": n,
    }


def test_metrics_on_a_synthetic_decay():
    steps, period = 3000, 2 * np.pi / 0.4
    s = np.arange(steps + 1) * 0.1
    m = episode_metrics(_synthetic_run(0.2 * np.exp(-0.02 * s) * np.sin(0.4 * s)), steps, period)
    # |theta| < 0.01 for good once 0.2 exp(-0.02 s) < 0.01: s > 149.8, within a quarter period of samples
    assert 149.8 - period / 4 < m["cycles_to_suppress"] * period < 149.9
    assert m["cycles_to_settle"] == m["cycles_to_suppress"]
    assert m["pitch_oscillation"] < 1e-3 and abs(m["pitch_offset"]) < 1e-3
    assert m["return"] == pytest.approx(1500.0) and m["rms_moment"] == pytest.approx(0.05)
    assert m["saturation"] == pytest.approx(0.1) and m["suppressed"] and not m["ground_strike"]


def test_metrics_keep_a_static_offset_apart_from_the_oscillation():
    steps, period = 3000, 2 * np.pi / 0.4
    s = np.arange(steps + 1) * 0.1
    m = episode_metrics(_synthetic_run(0.03 + 0.2 * np.exp(-0.02 * s) * np.sin(0.4 * s)), steps, period)
    assert m["pitch_offset"] == pytest.approx(0.03, abs=1e-4) and m["pitch_oscillation"] < 1e-3
    assert m["cycles_to_settle"] is not None and m["cycles_to_suppress"] is None and not m["suppressed"]
    assert m["rms_pitch"] > 0.03


def test_an_early_end_keeps_its_last_state_for_the_rest_of_the_window():
    steps = 2000
    theta = np.linspace(0.0, 0.3, 101)  # the plate reached the ground after 100 steps
    run = {**_synthetic_run(theta), "termination": "ground"}
    m = episode_metrics(run, steps, 15.0)
    assert m["rms_pitch"] > 0.29 and m["ground_strike"] and m["terminated"] and not m["suppressed"]
    assert m["cycles_to_suppress"] is None and m["return"] == pytest.approx(50.0)


@pytest.mark.slow
def test_lqg_suppresses_the_design_lco(design_model):
    controllers = {"open_loop": OpenLoop(), "lqg": LQG(design_lqg(design_model))}
    rows = {r["controller"]: r for r in evaluate_cell(controllers, "ideal", *DESIGN_POINT, [0], 2500)}
    # the start is the developed LCO (0.23 rad near the ground), not a small disturbance
    assert rows["open_loop"]["start"] == "lco" and rows["open_loop"]["summary"]["rms_pitch"]["mean"] > 0.1
    lqg = rows["lqg"]["episodes"][0]
    assert lqg["suppressed"] and lqg["cycles_to_suppress"] < 5
    assert 0.0 < lqg["rms_moment"] and lqg["saturation"] < 0.5  # a smooth loop, not bang-bang


@pytest.mark.slow
def test_train_runs_end_to_end_and_writes_a_loadable_model(tmp_path):
    out = tmp_path / "run"
    temp = tmp_path / "temp"
    temp.mkdir()
    proc = subprocess.run(
        [
            sys.executable,
            "train.py",
            "--total-timesteps",
            "1024",
            "--n-envs",
            "1",
            "--out",
            str(out),
            "--no-evaluate",
        ],
        check=True,
        capture_output=True,
        text=True,
        env={**os.environ, "TMPDIR": str(temp)},
    )
    assert not list(temp.glob("SB3-*"))  # SB3's default logger leaves none behind
    config = json.loads((out / "config.json").read_text())
    assert config["total_timesteps"] == 1024
    # output to a pipe, not a terminal: progress as plain lines, and the same in the log file
    # (1024 steps asked: SB3 runs one whole rollout of 2048 with one env)
    assert "training: 2,048/2,048 steps (100%)" in proc.stderr and "\r" not in proc.stderr
    assert "training: 2,048/2,048 steps (100%)" in (out / "train.log").read_text()
    controller = PPOController(out)
    assert controller.predict(np.zeros(4, dtype=np.float32)).shape == (1,)


def test_committed_policy_holds_a_disturbed_plate():
    from flutter_env import InitialState
    from flutter_env.envs import PlateFlutterGroundEnv

    controller = PPOController(DEFAULT_POLICY)
    thetas = {}
    for name, policy in (("ppo", controller), ("open_loop", OpenLoop())):
        env = PlateFlutterGroundEnv(start="disturbance")
        obs, _ = env.reset(seed=0, options={"initial_state": InitialState(theta=0.05)})
        history = []
        for _ in range(600):
            obs, _, terminated, _, info = env.step(policy.predict(obs))
            history.append(info["theta"])
            assert not terminated
        thetas[name] = np.abs(history[-150:]).max()  # the last flutter cycle
    assert thetas["ppo"] < 0.01 < thetas["open_loop"]


def test_a_cache_error_is_not_taken_for_a_missing_cycle(monkeypatch):
    import agents.evaluate as evaluate

    def broken(*args, **kwargs):
        raise ValueError("a cache error whose text happens to say the motion decays")

    monkeypatch.setattr("flutter_env.envs.plate_flutter_ground.developed_lco", broken)
    with pytest.raises(ValueError, match="cache error"):
        evaluate.evaluate_cell({"open_loop": OpenLoop()}, "ideal", 1.95, 0.5, [0], 200)


def test_ppo_controller_travels_to_worker_processes():
    import pickle

    controller = PPOController(DEFAULT_POLICY)
    clone = pickle.loads(pickle.dumps(controller))
    obs = np.array([0.3, -0.2, 0.5, 0.1], dtype=np.float32)
    np.testing.assert_array_equal(clone.predict(obs), controller.predict(obs))


def test_missing_policy_tells_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="train.py"):
        PPOController(tmp_path)


@pytest.mark.slow
def test_committed_ppo_policy_meets_the_near_ground_target():
    controllers = {"open_loop": OpenLoop(), "ppo": PPOController(DEFAULT_POLICY)}
    rows = {r["controller"]: r for r in evaluate_cell(controllers, "ideal", 1.95, 0.5, [0], 3000)}
    ppo, open_loop = rows["ppo"]["episodes"][0], rows["open_loop"]["episodes"][0]
    assert ppo["pitch_oscillation"] <= 0.05 * open_loop["pitch_oscillation"]
    assert ppo["cycles_to_suppress"] is not None and ppo["cycles_to_suppress"] <= 10
    assert not ppo["ground_strike"] and ppo["saturation"] < 0.5


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "no/such/folder"], "--policy"),
        (["--steps", "50"], "--steps"),
        (["--steps", "0"], "--steps"),
        (["--heights", "0.5", "x"], "not a number"),
        (["--speeds", "-1"], "--speeds"),
        (["--jobs", "0"], "--jobs"),
        (["--tiers", "hard"], "--tiers"),
        (["--seeds", "0"], "--seeds"),
    ],
)
def test_evaluate_cli_rejects_bad_input_before_any_work(args, message, capsys):
    from agents.evaluate import main

    assert_usage_error(main, args, message, capsys)


@pytest.mark.parametrize("args", [["--total-timesteps", "0"], ["--n-envs", "0"], ["--n-envs", "two"]])
def test_train_cli_rejects_bad_input_before_any_work(args, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(DEFAULT_POLICY.parents[1]))  # train.py sits at the repository root
    from train import main

    assert_usage_error(main, args, args[0], capsys)


def test_train_writes_its_evaluation_beside_the_policy(tmp_path, monkeypatch):
    # the evaluation after training belongs to the run, not to a shared folder of the working directory
    monkeypatch.syspath_prepend(str(DEFAULT_POLICY.parents[1]))
    import agents.evaluate
    import train

    calls = []
    monkeypatch.setattr(train, "train", lambda config, out, **kwargs: (out, 1.0, 2048))
    monkeypatch.setattr(agents.evaluate, "main", calls.append)
    assert train.main(["--out", str(tmp_path / "run")]) == 0
    (argv,) = calls
    assert argv[argv.index("--out") + 1] == str(tmp_path / "run" / "evaluation")
    assert argv[argv.index("--policy") + 1] == str(tmp_path / "run")


@pytest.mark.parametrize("entry", ["train", "agents.evaluate", "agents.rllib"])
def test_an_unwritable_output_folder_is_a_usage_error_before_any_work(entry, tmp_path, capsys, monkeypatch):
    import importlib

    monkeypatch.syspath_prepend(str(DEFAULT_POLICY.parents[1]))  # train.py sits at the repository root
    if entry == "agents.rllib":
        pytest.importorskip("ray.rllib")
    (tmp_path / "file").write_text("")  # a file where a folder should be
    out = tmp_path / "file" / "run"
    assert_usage_error(importlib.import_module(entry).main, ["--out", str(out)], f"--out {out}: cannot write", capsys)


def test_rllib_cli_refuses_an_unreachable_cluster_before_any_work(capsys):
    from agents.rllib import main

    pytest.importorskip("ray.rllib")
    address = f"127.0.0.1:{closed_port()}"
    assert_usage_error(main, ["--address", address], f"no ray cluster answers at {address}", capsys)


@pytest.mark.slow  # a fresh interpreter: 2 s
def test_agents_is_importable_from_any_directory(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "agents.evaluate", "--help"], cwd=tmp_path, capture_output=True, text=True
    )
    assert out.returncode == 0 and "agents.evaluate" in out.stdout


@pytest.mark.slow
def test_training_with_one_seed_gives_the_same_model_bits(tmp_path, monkeypatch):
    import dataclasses

    import torch

    monkeypatch.syspath_prepend(str(DEFAULT_POLICY.parents[1]))
    from agents.config import TrainConfig
    from train import train

    config = dataclasses.replace(
        TrainConfig(), total_timesteps=1024, n_envs=4, n_steps=128, batch_size=128, n_epochs=2, target_every=10**6
    )
    weights = []
    for run in ("a", "b"):
        out, _, _ = train(config, tmp_path / run, progress=False)
        from stable_baselines3 import PPO

        model = PPO.load(out / "model.zip", device="cpu")
        weights.append([p.detach().clone() for p in model.policy.parameters()])
    for a, b in zip(*weights):
        assert torch.equal(a, b)


@pytest.mark.slow
def test_reward_threshold_separates_suppression_from_the_open_loop_and_gaming_probes(design_model):
    import gymnasium as gym

    threshold = gym.spec("PlateFlutterGround-v0").reward_threshold
    controllers = {
        "lqg": LQG(design_lqg(design_model)),
        "ppo": PPOController(DEFAULT_POLICY),
        "open_loop": OpenLoop(),
        **probes(),
    }
    returns = {}
    for name, controller in controllers.items():
        env = gym.make("PlateFlutterGround-v0")
        episode = []
        for seed in range(3):
            obs, _ = env.reset(seed=seed)
            controller.reset()
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(controller.predict(obs))
                total, done = total + reward, terminated or truncated
            episode.append(total)
        returns[name] = min(episode) if name in ("lqg", "ppo") else max(episode)
    assert returns["lqg"] >= threshold and returns["ppo"] >= threshold, returns
    assert max(returns[name] for name in controllers if name not in ("lqg", "ppo")) < threshold, returns


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env-runners", "-1"], "--env-runners -1"),
        (["--train-batch", "100", "--minibatch", "200"], "larger than --train-batch"),
        (["--iterations", "0"], "--iterations"),
    ],
)
def test_rllib_cli_rejects_bad_input_before_any_work(args, message, capsys):
    from agents.rllib import main

    assert_usage_error(main, args, message, capsys)


def test_rllib_cli_without_ray_says_what_to_install(monkeypatch, capsys):
    from agents.rllib import main

    monkeypatch.setitem(sys.modules, "ray", None)
    assert_usage_error(main, [], ".[distributed]", capsys)


@pytest.mark.slow
def test_rllib_ppo_trains_a_few_iterations_locally(tmp_path, capsys):
    pytest.importorskip("ray.rllib")
    from agents.rllib import main

    out = tmp_path / "rllib"
    argv = ["--iterations", "2", "--env-runners", "1", "--train-batch", "400", "--minibatch", "100"]
    assert main([*argv, "--epochs", "2", "--episode-steps", "200", "--start", "disturbance", "--out", str(out)]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("iteration")]
    assert [line.split(":")[1].split(",")[0].strip() for line in lines] == ["400 steps", "800 steps"]
    assert all("mean episode return" in line and "nan" not in line for line in lines)
    assert any(out.iterdir())  # the checkpoint


def test_resting_policy_commands_no_moment_at_rest():
    import torch
    from stable_baselines3 import PPO

    from agents.policies import RestingPolicy
    from flutter_env.envs import PlateFlutterGroundEnv

    env = PlateFlutterGroundEnv(start="disturbance", observations=("h", "theta", "theta_rate"), history_length=2)
    model = PPO(RestingPolicy, env, n_steps=64, batch_size=64, seed=0, device="cpu")
    with torch.no_grad():
        for layer in model.policy.action_net.parameters():
            layer.add_(0.5)  # a bias an ordinary MLP would turn into a moment at rest
    rest, _ = model.predict(np.zeros(6, dtype=np.float32), deterministic=True)
    moved, _ = model.predict(np.full(6, 0.3, dtype=np.float32), deterministic=True)
    assert rest[0] == 0.0 and moved[0] != 0.0


def _light_job(i: int) -> int:
    return i


@pytest.mark.slow  # worker processes that load torch: about 20 s
def test_an_evaluation_after_other_pool_work_restarts_no_worker():
    # loky's leak check measures a worker after its first job: workers that ran light jobs first
    # (train.py's LCO starts) were restarted, with a warning, once the policy's torch arrived
    import warnings

    from joblib import Parallel, delayed

    from agents.evaluate import evaluate_tiers

    pytest.importorskip("psutil")  # the leak check needs it
    assert Parallel(n_jobs=2)(delayed(_light_job)(i) for i in range(4)) == [0, 1, 2, 3]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = evaluate_tiers(
            {"ideal": {"open_loop": OpenLoop(), "ppo": PPOController(DEFAULT_POLICY)}},
            [1.95, 2.0],
            [0.5, 1.0],
            [0],
            600,
            [],
            False,
            n_jobs=2,
        )
    assert len(result["ideal"]["cases"]) == 8  # 4 cells, 2 controllers
    assert not [w for w in caught if "worker stopped" in str(w.message)]
