"""PPO on Ray RLlib, for training beyond one machine: ``python -m agents.rllib``.

    pip install -e ".[distributed]"
    python -m agents.rllib --task realistic --iterations 50 --env-runners 4   # local Ray, 4 runner processes
    python -m agents.rllib --address ray://head-host:10001 --env-runners 64

RLlib's env runners each step their own copies of the tier's environment (made from its Gymnasium
id, so every runner registers it), with the observations, frame stack and training envelope that
``train.py`` gives it (:meth:`agents.config.TrainConfig.env_arguments`), on this machine or across
a Ray cluster, and its learner updates the policy (an MLP of SB3's size, 64 x 64 tanh) from their
samples. Pick it over ``train.py`` (Stable-Baselines3) when one machine's cores are not enough:
sampling then scales with the cluster's CPUs. On one small machine ``train.py`` is faster (its
batched vector env steps every plate in one process). Each iteration prints the steps sampled,
the mean episode return and the time; the trained algorithm is saved under ``--out`` (RLlib
checkpoint) and its actor as the project's policy files in ``--out/policy``, which
``python -m agents.evaluate --policy OUT/policy`` scores without Ray. Unlike ``train.py``'s resting
policy, RLlib's MLP is not forced to command nothing at rest, so it may hold a static offset.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

from agents.config import TrainConfig
from flutter_env import cli
from flutter_env.clusters import EngineUnreachable, require
from flutter_env.envs.tiers import TIERS
from flutter_env.progress import duration

__all__ = ["build", "export_policy", "placement", "main", "ALGORITHM", "HIDDEN"]

ALGORITHM = "rllib_ppo"  # the policy files' algorithm name
HIDDEN = (64, 64)  # SB3's default actor, as train.py's PPO uses


def env_id(task: str) -> str:
    """The Gymnasium id of ``task``, prefixed so that every runner process imports and registers it."""
    from flutter_env.envs.tiers import TIERS

    return f"flutter_env:{TIERS[task].id}"


def build(
    task: str = "ideal",
    env_runners: int = 2,
    envs_per_runner: int = 1,
    train_batch: int = 4000,
    minibatch: int = 256,
    epochs: int = 10,
    learning_rate: float = 3e-4,
    seed: int = 0,
    env_config: dict | None = None,
):
    """An RLlib PPO algorithm on the ``task`` tier's environment (Ray must be initialised or reachable).

    ``env_config`` holds the environment's keyword arguments (e.g. those of
    :meth:`agents.config.TrainConfig.env_arguments`); ``train_batch`` steps are sampled per
    iteration by ``env_runners`` processes (0: sample in the driver) with ``envs_per_runner``
    plates each, stepped together by the batched vector env (the id's ``vector_entry_point``:
    one numba call per step for all of them, not a Python loop over single envs).
    """
    from ray.rllib.algorithms.ppo import PPOConfig

    config = (
        PPOConfig()
        .environment(env_id(task), env_config=env_config or {})
        .framework("torch")
        .rl_module(model_config={"fcnet_hiddens": list(HIDDEN), "fcnet_activation": "tanh"})
        .env_runners(
            num_env_runners=env_runners,
            num_envs_per_env_runner=envs_per_runner,
            gym_env_vectorize_mode="vector_entry_point",
        )
        .training(
            train_batch_size_per_learner=train_batch,
            minibatch_size=minibatch,
            num_epochs=epochs,
            lr=learning_rate,
            gamma=0.995,
            lambda_=0.95,
        )
        .debugging(seed=seed)
    )
    return config.build_algo()


def placement(algo, envs_per_runner: int) -> str:
    """Where ``algo`` samples: its env runners, the plates each steps, and the Ray nodes they run on."""
    import ray

    nodes = algo.env_runner_group.foreach_env_runner(
        lambda runner: ray.get_runtime_context().get_node_id(), local_env_runner=False
    )
    if not nodes:
        return f"sampling in the driver, {envs_per_runner} plates in one batched env"
    return (f"sampling on {len(nodes)} env runners of {envs_per_runner} batched plates each, on "
            f"{len(set(nodes))} Ray node{'s' if len(set(nodes)) > 1 else ''}")  # fmt: skip


def _summary(result: dict) -> tuple[int, float]:
    runners = result.get("env_runners", {})
    steps = int(result.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0)))
    return steps, float(runners.get("episode_return_mean", float("nan")))


def export_policy(algo, config, out: Path, **training) -> Path:
    """Write the trained actor of ``algo`` as the project's policy files in ``out`` (a
    :class:`agents.policy_file.MLPActor`: the deterministic action is the mean of RLlib's
    Gaussian, clipped to [-1, 1]); ``config`` is the :class:`agents.config.TrainConfig` whose
    env arguments the runners used; ``training``: facts of the run for ``policy.json``."""
    import numpy as np

    from agents.policy_file import PolicyFile, save_policy

    state = {k: v.detach().cpu().numpy() for k, v in algo.get_module().state_dict().items()}
    hidden = sorted(int(k.split(".")[-2]) for k in state if k.startswith("encoder.actor_encoder.net.mlp.") and
                    k.endswith(".weight"))  # fmt: skip
    weights = {}
    for k, index in enumerate(hidden):
        for part in ("weight", "bias"):
            weights[f"pi.{k}.{part}"] = state[f"encoder.actor_encoder.net.mlp.{index}.{part}"]
    # the head gives the Gaussian's mean and log-std, one each per action: the mean comes first
    weights["action.weight"] = state["pi.net.mlp.0.weight"][:1]
    weights["action.bias"] = state["pi.net.mlp.0.bias"][:1]
    spec = PolicyFile(
        tier=config.task,
        algorithm=ALGORITHM,
        observations=config.observed,
        history_length=config.history_length,
        resting=False,
        layers=len(hidden),
        training={"task": config.task, "library": "ray.rllib", **training},
    )
    return save_policy(out, spec, {k: np.asarray(v, np.float32) for k, v in weights.items()})


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.rllib", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", choices=list(TIERS), default="ideal", help="the tier to train on (default: ideal)")
    parser.add_argument("--iterations", type=cli.positive_int, default=20, help="training iterations")
    parser.add_argument("--env-runners", type=int, default=2, help="sampling processes (0: in the driver)")
    parser.add_argument("--envs-per-runner", type=cli.positive_int, default=1)
    parser.add_argument("--train-batch", type=cli.positive_int, default=4000, help="steps sampled per iteration")
    parser.add_argument("--minibatch", type=cli.positive_int, default=256)
    parser.add_argument("--epochs", type=cli.positive_int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episode-steps", type=cli.positive_int, default=1000, help="time limit of each episode")
    parser.add_argument("--start", choices=("auto", "lco", "disturbance"),
                        help="episode start (default: the tier's training starts, as train.py)")  # fmt: skip
    parser.add_argument("--address", metavar="ADDRESS", help="an existing Ray cluster (default: start a local one)")
    parser.add_argument("--out", type=Path, default=Path("runs/rllib"), help="checkpoint folder")
    args = parser.parse_args(argv)
    if args.env_runners < 0:
        parser.error(f"--env-runners {args.env_runners}: must be 0 or more")
    if args.minibatch > args.train_batch:
        parser.error(f"--minibatch {args.minibatch} is larger than --train-batch {args.train_batch}")
    try:
        import ray
        from ray.rllib.algorithms.ppo import PPOConfig  # noqa: F401
    except ImportError as err:
        parser.error(f"RLlib is not installed ({err}): pip install -e '.[distributed]'")
    try:
        require("ray", args.address)
    except EngineUnreachable as err:
        parser.error(f"--address: {err}")
    cli.output_folder(parser, args.out)
    print("agents.rllib: starting Ray and its env runners (the first iteration includes their start-up)", flush=True)
    import logging
    import warnings

    # deprecation notes and worker chatter a user of this command cannot act on
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    os.environ.setdefault("RAY_DEDUP_LOGS", "1")
    ray.init(address=args.address, log_to_driver=False, include_dashboard=False, logging_level=logging.ERROR)
    try:
        config = TrainConfig.for_task(args.task, seed=args.seed)
        env_config = {**config.env_arguments(), "max_episode_steps": args.episode_steps}
        if args.start is not None:
            env_config["start"] = args.start
        algo = build(
            task=args.task,
            env_runners=args.env_runners,
            envs_per_runner=args.envs_per_runner,
            train_batch=args.train_batch,
            minibatch=args.minibatch,
            epochs=args.epochs,
            seed=args.seed,
            env_config=env_config,
        )
        print(placement(algo, args.envs_per_runner), flush=True)
        start = time.perf_counter()
        done = steps = 0
        try:
            for i in range(1, args.iterations + 1):
                steps, mean_return = _summary(algo.train())
                done = i
                elapsed = time.perf_counter() - start
                left = elapsed / i * (args.iterations - i)
                print(
                    f"iteration {i}/{args.iterations}: {steps:,} steps, mean episode return {mean_return:.1f}, "
                    f"{steps / elapsed:,.0f} steps/s, {duration(elapsed)}, about {duration(left)} left",
                    flush=True,
                )
        except KeyboardInterrupt:  # what was trained is saved, and the run ends in one line
            algo.save(str(args.out.resolve()))
            export_policy(algo, config, args.out / "policy", seed=args.seed, iterations=done, env_steps=steps)
            print(f"agents.rllib: interrupted after {done} iterations; checkpoint in {args.out}, policy in "
                  f"{args.out / 'policy'}")  # fmt: skip
            algo.stop()
            return 130
        algo.save(str(args.out.resolve()))
        policy = export_policy(algo, config, args.out / "policy", seed=args.seed, iterations=done, env_steps=steps)
        print(f"checkpoint in {args.out}; policy files in {policy} (python -m agents.evaluate --policy {policy})")
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
