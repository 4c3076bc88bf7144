"""Controllers, the training job and the evaluation."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, assert_usage_error, closed_port

from agents.baselines import DESIGN_POINT, committed_controller, policy_directory
from agents.benchmark import evaluate_case
from agents.controllers import LQG, OpenLoop, PolicyController, VelocityFeedback
from agents.linear_model import identify
from agents.lqg import design_lqg
from agents.probes import probes
from agents.splits import Case
from flutter_env.analysis import zero_crossing
from flutter_env.stability import critical_speed_from_damping

# A committed PPO run of the main job (an MLP policy on its own), for what any policy file must do;
# the released policies' own performance is checked through `committed_controller`, whatever
# their algorithm.
PPO_POLICY = ROOT / "docs" / "rllib" / "ideal-ppo-2"


pytestmark = pytest.mark.usefixtures("shared_cache")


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
    controllers = [
        OpenLoop(),
        VelocityFeedback(2.0, -4.0),
        LQG(design_lqg(design_model)),
        PolicyController(PPO_POLICY),
    ]
    for controller in controllers:
        controller.reset()
        for _ in range(50):
            action = controller.predict(rng.normal(scale=5.0, size=len(controller.observations)).astype(np.float32))
            assert action.shape == (1,) and action.dtype == np.float32 and -1.0 <= action[0] <= 1.0


@pytest.mark.slow
def test_lqg_suppresses_the_design_lco(design_model):
    controllers = {"open_loop": OpenLoop(), "lqg": LQG(design_lqg(design_model))}
    result = evaluate_case(controllers, "ideal", Case("design", "envelope", *DESIGN_POINT, (0,)), 2500)
    # the start is the developed LCO (0.23 rad near the ground), not a small disturbance
    assert result.start == "lco" and result.scores["open_loop"][0].regulation.rms_pitch > 0.1
    (lqg,) = result.scores["lqg"]
    assert lqg.success and lqg.recovery.cycles_to_suppress < 5
    assert 0.0 < lqg.effort.rms_moment and lqg.effort.saturation < 0.5  # a smooth loop, not bang-bang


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
    controller = PolicyController(out, "ideal")  # the safe files, not SB3's pickles
    assert controller.predict(np.zeros(6, dtype=np.float32)).shape == (1,)


def test_released_ideal_policy_holds_a_disturbed_plate():
    from flutter_env import InitialState
    from flutter_env.envs import PlateFlutterGroundEnv

    controller = committed_controller("ideal")
    thetas = {}
    for name, policy in (("released", controller), ("open_loop", OpenLoop())):
        env = PlateFlutterGroundEnv(start="disturbance", **policy.env_arguments)
        obs, info = env.reset(seed=0, options={"initial_state": InitialState(theta=0.05)})
        policy.reset(info)
        history = []
        for _ in range(600):
            obs, _, terminated, _, info = env.step(policy.predict(obs))
            history.append(info["theta"])
            assert not terminated
        thetas[name] = np.abs(history[-150:]).max()  # the last flutter cycle
    assert thetas["released"] < 0.01 < thetas["open_loop"]


def test_a_cache_error_is_not_taken_for_a_missing_cycle(monkeypatch):
    def broken(*args, **kwargs):
        raise ValueError("a cache error whose text happens to say the motion decays")

    monkeypatch.setattr("flutter_env.envs.starts.developed_lco", broken)
    with pytest.raises(ValueError, match="cache error"):
        evaluate_case({"open_loop": OpenLoop()}, "ideal", Case("x", "envelope", 1.95, 0.5, (0,)), 200)


def test_policy_controller_travels_to_worker_processes():
    import pickle

    controller = PolicyController(PPO_POLICY)
    clone = pickle.loads(pickle.dumps(controller))
    obs = np.linspace(-0.3, 0.5, len(controller.observations)).astype(np.float32)
    np.testing.assert_array_equal(clone.predict(obs), controller.predict(obs))


def test_missing_policy_tells_what_to_do(tmp_path):
    with pytest.raises(FileNotFoundError, match="train.py"):
        PolicyController(tmp_path)


@pytest.mark.slow
def test_released_ideal_policy_meets_the_near_ground_target():
    from agents.target import meets_target

    result = meets_target(committed_controller("ideal"))
    assert result.met and not result.ground_strike, result


@pytest.mark.parametrize(
    "args, message",
    [
        (["--policy", "no/such/folder"], "--policy no/such/folder"),
        (["--steps", "50"], "--steps"),
        (["--steps", "0"], "--steps"),
        (["--jobs", "0"], "--jobs"),
        (["--tiers", "harder"], "--tiers"),
        (["--split", "train"], "--split"),
        (["--policy", str(policy_directory("realistic")), "--tiers", "ideal"], "trained on the realistic tier"),
        (["--policy", str(policy_directory("ideal")), "--no-policy"], "exclude each other"),
    ],
)
def test_evaluate_cli_rejects_bad_input_before_any_work(args, message, capsys):
    from agents.evaluate import main

    assert_usage_error(main, args, message, capsys)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--total-timesteps", "0"], "--total-timesteps"),
        (["--n-envs", "0"], "--n-envs"),
        (["--n-envs", "two"], "--n-envs"),
        (["--n-envs", "1000000"], "at most"),
        (["--seed", "-1"], "--seed"),
        (["--algo", "td3"], "--algo"),
        (["--quick", "--task", "realistic"], "--quick"),
        (["--reward", "square"], "--reward"),
        (["--lr-schedule", "cosine"], "--lr-schedule"),
    ],
)
def test_train_cli_rejects_bad_input_before_any_work(args, message, capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))  # train.py sits at the repository root
    from train import main

    assert_usage_error(main, args, message, capsys)


def test_train_help_lists_every_option(capsys, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    from train import main

    with pytest.raises(SystemExit):
        main(["--help"])
    text = capsys.readouterr().out
    options = ("--task", "--algo", "--total-timesteps", "--quick", "--seed", "--reward", "--randomise-hardware",
               "--randomise-plate", "--lr-schedule",
               "--validate-every", "--vec", "--n-envs", "--threads", "--out", "--tensorboard", "--no-progress",
               "--no-evaluate")  # fmt: skip
    for option in options:
        assert option in text, option


def test_train_writes_its_evaluation_beside_the_policy(tmp_path, monkeypatch):
    # the evaluation after training belongs to the run, not to a shared folder of the working directory
    monkeypatch.syspath_prepend(str(ROOT))
    import agents.evaluate
    import train

    calls = []
    done = {"steps": 2048, "seconds": 1.0, "interrupted": False, "best": None, "passed_at": (1.0, 2048),
            "target_at": None, "files": []}  # fmt: skip
    monkeypatch.setattr(train, "train", lambda config, out, **kwargs: done)
    monkeypatch.setattr(agents.evaluate, "main", calls.append)
    assert train.main(["--out", str(tmp_path / "run")]) == 0
    (argv,) = calls
    assert argv[argv.index("--out") + 1] == str(tmp_path / "run" / "evaluation")
    assert argv[argv.index("--policy") + 1] == str(tmp_path / "run")


def test_a_linear_learning_rate_schedule_reaches_sb3_and_the_saved_configuration(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(ROOT))
    import train
    from agents.config import TrainConfig

    configs = []
    done = {"steps": 2048, "seconds": 1.0, "interrupted": False, "best": None, "passed_at": None,
            "target_at": None, "files": []}  # fmt: skip
    monkeypatch.setattr(train, "train", lambda config, out, **kwargs: configs.append(config) or done)
    train.main(["--task", "hard", "--algo", "informed_ppo", "--lr-schedule", "linear", "--no-evaluate",
                "--out", str(tmp_path / "run")])  # fmt: skip
    (config,) = configs
    for arguments in (config.ppo_arguments(), config.sac_arguments()):
        rate = arguments["learning_rate"]  # SB3 calls it with the share of the budget still to train
        assert rate(1.0) == pytest.approx(6e-4) and rate(0.25) == pytest.approx(1.5e-4) and rate(0.0) == 0.0
    config.save(tmp_path / "config.json")
    assert TrainConfig.load(tmp_path / "config.json").to_dict() == config.to_dict()
    assert TrainConfig.for_task("hard").ppo_arguments()["learning_rate"] == 6e-4  # held by default
    with pytest.raises(ValueError, match="learning_rate_schedule"):
        TrainConfig(learning_rate_schedule="cosine")
    for rate in (0.0, -1e-3, True):
        with pytest.raises(ValueError, match="learning_rate must be a positive number"):
            TrainConfig(learning_rate=rate)


@pytest.mark.parametrize("entry", ["train", "agents.evaluate", "agents.rllib"])
def test_an_unwritable_output_folder_is_a_usage_error_before_any_work(entry, tmp_path, capsys, monkeypatch):
    import importlib

    monkeypatch.syspath_prepend(str(ROOT))  # train.py sits at the repository root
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
@pytest.mark.parametrize("algo", ["ppo", "sac", "recurrent_ppo"])
def test_training_with_one_seed_gives_the_same_model_bits(algo, tmp_path, monkeypatch):
    import dataclasses

    import torch
    from sb3_contrib import RecurrentPPO
    from stable_baselines3 import PPO, SAC

    monkeypatch.syspath_prepend(str(ROOT))
    from agents.config import TrainConfig
    from train import train

    config = dataclasses.replace(
        TrainConfig.for_task("ideal", algo), total_timesteps=1024, n_envs=4, n_steps=128, batch_size=128, n_epochs=2,
        target_every=10**6, learning_starts=256,
    )  # fmt: skip
    weights = []
    for run in ("a", "b"):
        train(config, tmp_path / run, progress=False, stop="budget")
        algorithm = {"ppo": PPO, "sac": SAC, "recurrent_ppo": RecurrentPPO}[algo]
        model = algorithm.load(tmp_path / run / "model.zip", device="cpu")
        weights.append([p.detach().clone() for p in model.policy.parameters()])
    for a, b in zip(*weights):
        assert torch.equal(a, b)
    # and the safe policy files, the one the benchmark loads, are the same bits too
    assert (tmp_path / "a" / "policy.safetensors").read_bytes() == (tmp_path / "b" / "policy.safetensors").read_bytes()


def test_training_seeds_draw_plates_of_their_own(monkeypatch):
    """Seeds 0 and 1 start no plate alike (SB3 alone would start seed 1's plate i as seed 0's
    i + 1), and seed 0 keeps the plates it had: the vector env seeded with 0."""
    import dataclasses

    from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

    monkeypatch.syspath_prepend(str(ROOT))
    from agents.config import TrainConfig
    from train import make_model

    base = dataclasses.replace(TrainConfig.for_task("ideal"), n_envs=4, num_threads=1)
    first = {}
    for seed in (0, 1):
        venv = make_model(dataclasses.replace(base, seed=seed)).get_env()
        first[seed] = venv.reset()
        venv.close()
    assert not {tuple(row) for row in first[0]} & {tuple(row) for row in first[1]}
    plates = PlateFlutterGroundVectorEnv(num_envs=4, max_episode_steps=base.episode_steps, **base.env_arguments())
    np.testing.assert_array_equal(first[0], plates.reset(seed=0)[0])


def test_rllib_runners_and_training_seeds_draw_plates_of_their_own():
    """RLlib resets runner w's env with its seed + w; the batched env alone would start runner 2's
    plate 0 as runner 1's plate 1. Every plate of two runners, over training seeds 0 and 1, starts
    apart from every other."""
    from agents.config import TrainConfig
    from agents.rllib import plates, run_seed

    runners, per_runner = 2, 3
    context = {**TrainConfig.for_task("ideal").env_arguments(), "max_episode_steps": 50, "num_envs": per_runner}
    starts = []
    for seed in (0, 1):
        for runner in range(runners + 1):  # RLlib's runner 0 is the driver's
            env = plates("ideal", context)
            starts += [tuple(row) for row in env.reset(seed=run_seed(seed, runners) + runner)[0]]
            env.close()
    assert len(set(starts)) == len(starts) == 2 * (runners + 1) * per_runner


@pytest.mark.slow
def test_reward_threshold_separates_suppression_from_the_open_loop_and_gaming_probes(design_model):
    import gymnasium as gym

    threshold = gym.spec("PlateFlutterGround-v0").reward_threshold
    controllers = {
        "lqg": LQG(design_lqg(design_model)),
        "released": committed_controller("ideal"),
        "open_loop": OpenLoop(),
        **{name: probe for name, probe in probes("ideal").items() if name != "biased_lqg"},
    }
    returns = {}
    for name, controller in controllers.items():
        env = gym.make("PlateFlutterGround-v0", observations=controller.observations)
        episode = []
        for seed in range(3):
            obs, info = env.reset(seed=seed)
            controller.reset(info)
            total, done = 0.0, False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(controller.predict(obs))
                total, done = total + reward, terminated or truncated
            episode.append(total)
        returns[name] = min(episode) if name in ("lqg", "released") else max(episode)
    assert returns["lqg"] >= threshold and returns["released"] >= threshold, returns
    assert max(returns[name] for name in controllers if name not in ("lqg", "released")) < threshold, returns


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
def test_rllib_ppo_trains_on_a_two_node_cluster_and_its_policy_scores_without_ray(tmp_path, capsys):
    pytest.importorskip("ray.rllib")
    from ray.cluster_utils import Cluster

    from agents.baselines import learned_controller
    from agents.policy_file import load_policy
    from agents.rllib import main

    # a two-node Ray cluster on this machine (two raylets, as `ray start` on two hosts), one CPU
    # each, so that the two env runners can only run one on each node
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    out = tmp_path / "rllib"
    argv = ["--task", "realistic", "--iterations", "2", "--env-runners", "2", "--envs-per-runner", "2"]
    # 100 steps of each of the 4 plates an iteration: episodes of 50 steps end in every iteration
    argv += ["--train-batch", "400", "--minibatch", "100", "--epochs", "2", "--episode-steps", "50"]
    argv += ["--validate-every", "0"]  # the validation split's 28 episodes would take longer than the training
    try:
        assert main([*argv, "--start", "disturbance", "--address", cluster.address, "--out", str(out)]) == 0
    finally:
        cluster.shutdown()
    printed = capsys.readouterr().out
    assert "sampling on 2 env runners of 2 batched plates each, on 2 Ray nodes" in printed, printed
    lines = [line for line in printed.splitlines() if line.startswith("iteration")]
    steps = [int(line.split(":")[1].split(" steps")[0].replace(",", "")) for line in lines]
    # RLlib's metrics from remote runners may trail by one iteration, so only the order and the end are fixed
    assert len(steps) == 2 and steps[0] < steps[1] and steps[1] >= 400, lines
    # the first iteration's episodes may not be counted yet (the same lag); the last has a return
    assert "mean episode return" in lines[-1] and not any("nan" in line for line in lines), lines
    assert "on 2 Ray nodes" in (out / "train.log").read_text()  # the log holds what the terminal showed
    actor = load_policy(out / "policy")
    # the realistic tier's channels and the operating point, 8 frames, as train.py's PPO sees them
    assert actor.spec.tier == "realistic" and actor.spec.history_length == 8
    assert actor.spec.observations == ("h", "theta", "theta_rate", "reduced_speed", "height")

    import torch
    from ray.rllib.core.rl_module.rl_module import RLModule

    # the exported NumPy actor gives the mean of the RLlib module restored from the checkpoint
    module = RLModule.from_checkpoint(out / "learner_group" / "learner" / "rl_module" / "default_policy")
    observations = np.random.default_rng(0).normal(0.0, 0.5, (16, actor.spec.input_size)).astype(np.float32)
    with torch.no_grad():
        outputs = module.forward_inference({"obs": torch.from_numpy(observations)})["action_dist_inputs"]
    np.testing.assert_allclose(actor(observations), np.clip(outputs[:, :1].numpy(), -1, 1), atol=1e-5)
    # the module RLlib trained rests: no moment where the plate is at rest, at any operating point
    assert actor.spec.resting
    at_rest = observations * np.asarray(actor.spec.rest_mask(), np.float32)
    with torch.no_grad():
        resting = module.forward_inference({"obs": torch.from_numpy(at_rest)})["action_dist_inputs"][:, 0]
    assert np.abs(resting.numpy()).max() < 1e-6 < np.abs(outputs[:, 0].numpy()).max()
    controller = learned_controller(out / "policy", "realistic")  # what agents.evaluate --policy loads
    assert controller.name == "rllib_ppo"


def test_resting_policy_commands_no_moment_at_rest_at_any_operating_point():
    import torch
    from stable_baselines3 import PPO

    from agents.policies import RestingPolicy
    from flutter_env.envs import PlateFlutterGroundEnv

    observations = ("h", "theta", "theta_rate", "reduced_speed", "height")
    env = PlateFlutterGroundEnv(start="disturbance", observations=observations, history_length=2)
    mask = [0.0, 0.0, 0.0, 1.0, 1.0] * 2
    model = PPO(RestingPolicy, env, n_steps=64, batch_size=64, seed=0, device="cpu", policy_kwargs={"rest_mask": mask})
    with torch.no_grad():
        model.policy.mlp_extractor.policy_net[0].bias.add_(0.5)  # a bias an ordinary MLP would turn into a moment
    for speed, height in ((2.0, 0.5), (2.3, 4.0)):
        at_rest = np.array([0.0, 0.0, 0.0, speed, height] * 2, dtype=np.float32)
        rest, _ = model.predict(at_rest, deterministic=True)
        moved, _ = model.predict(
            at_rest + np.array([0.3, 0.3, 0.3, 0.0, 0.0] * 2, dtype=np.float32), deterministic=True
        )
        assert rest[0] == 0.0 and moved[0] != 0.0


def _light_job(i: int) -> int:
    return i


@pytest.mark.slow  # worker processes that load the policies: about 30 s
def test_an_evaluation_after_other_pool_work_restarts_no_worker():
    # loky's leak check measures a worker after its first job: workers that ran light jobs first
    # (train.py's LCO starts) were restarted, with a warning, once the policy's arrays arrived
    import warnings

    from joblib import Parallel, delayed

    from agents.benchmark import run_benchmark

    pytest.importorskip("psutil")  # the leak check needs it
    assert Parallel(n_jobs=2)(delayed(_light_job)(i) for i in range(4)) == [0, 1, 2, 3]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        controllers = {"ideal": {"open_loop": OpenLoop(), "ppo": PolicyController(PPO_POLICY)}}
        result = run_benchmark(controllers, "validation", 600, n_jobs=2)
    assert len(result.cases) == 8
    assert not [w for w in caught if "worker stopped" in str(w.message)]
