"""PPO on Ray RLlib, for training beyond one machine: ``python -m agents.rllib``.

    pip install -e ".[distributed]"
    python -m agents.rllib --task realistic --iterations 50 --env-runners 4   # local Ray, 4 runner processes
    python -m agents.rllib --address ray://head-host:10001 --env-runners 64

RLlib's env runners each step their own copies of the tier's environment (made from its Gymnasium
id, so every runner registers it), with the observations, frame stack and training envelope that
``train.py`` gives it (:meth:`agents.config.TrainConfig.env_arguments`), on this machine or across
a Ray cluster, and its learner updates the policy (an MLP of SB3's size, 64 x 64 tanh, with
train.py's PPO settings and SB3's loss) from their samples; every ``--validate-every`` steps the
policy plays the tier's validation split and the best one seen there is the one kept, as in
train.py. Pick it over ``train.py`` (Stable-Baselines3) when one machine's cores are not enough:
sampling then scales with the cluster's CPUs. On one small machine ``train.py`` is faster (its
batched vector env steps every plate in one process). Each iteration prints the steps sampled,
the mean episode return and the time; the trained algorithm is saved under ``--out`` (RLlib
checkpoint) and its actor as the project's policy files in ``--out/policy``, which
``python -m agents.evaluate --policy OUT/policy`` scores without Ray. The actor rests as
``train.py``'s does (no moment at rest, :mod:`agents.rllib_module`; ``--policy mlp``: RLlib's plain
MLP); one difference remains: its exploration starts wider (RLlib's Gaussian starts at a standard
deviation near 1, train.py's at e^-1).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import numbers
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import gymnasium

from agents.config import TrainConfig
from agents.progress import Log
from flutter_env import cli
from flutter_env.clusters import EngineUnreachable, require
from flutter_env.envs.tiers import TIERS
from flutter_env.progress import duration

if TYPE_CHECKING:
    import numpy as np

    from agents.policy_file import PolicyFile

__all__ = [
    "build",
    "plates",
    "run_seed",
    "RunnerSeeds",
    "sampled_steps",
    "actor_weights",
    "actor_spec",
    "export_policy",
    "placement",
    "main",
    "ALGORITHM",
    "HIDDEN",
]

ALGORITHM = "rllib_ppo"  # the policy files' algorithm name
HIDDEN = (64, 64)  # SB3's default actor, as train.py's PPO uses
SB3_VALUE_WEIGHT = 0.5  # SB3 PPO's vf_coef (RLlib's default is 1)
SB3_GRADIENT_NORM = 0.5  # SB3 PPO's max_grad_norm (RLlib clips none by default)
# iterations without a sampled step after which the runners count as failing: their counts may
# trail by one iteration, never by three
STALLED_ITERATIONS = 3


def env_id(task: str) -> str:
    """The Gymnasium id of ``task``, prefixed so that every runner process imports and registers it."""
    from flutter_env.envs.tiers import TIERS

    return f"flutter_env:{TIERS[task].id}"


class RunnerSeeds(gymnasium.vector.VectorWrapper):
    """A runner's batched env that seeds its plate ``j`` with ``seed * num_envs + j`` on ``reset(seed=seed)``.

    RLlib resets the env of runner ``w`` with the run's seed + ``w``; the batched env alone seeds
    plate ``j`` with that + ``j`` (Gymnasium's convention), so that neighbouring runners' plates
    would share their streams of operating points, starts, turbulence and hardware (runner 1's
    plate 1 would be runner 2's plate 0). Spread by ``num_envs``, no two runners share a plate's seed.
    """

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, numbers.Integral):
            seed = [int(seed) * self.num_envs + j for j in range(self.num_envs)]
        return self.env.reset(seed=seed, options=options)


def plates(task: str, context: dict) -> gymnasium.Env | gymnasium.vector.VectorEnv:
    """The env RLlib makes on each runner from ``context`` (its env config): with ``num_envs``, the
    tier's batched vector env under :class:`RunnerSeeds`, else one plate."""
    arguments = dict(context)
    num_envs = arguments.pop("num_envs", None)
    if num_envs is None:
        return gymnasium.make(env_id(task), **arguments)
    return RunnerSeeds(gymnasium.make_vec(env_id(task), num_envs, vectorization_mode="vector_entry_point", **arguments))


def run_seed(seed: int, env_runners: int) -> int:
    """RLlib's seed for training seed ``seed``: its runners take that + 0 (the driver) to
    ``env_runners``, so that spaced by ``env_runners + 1`` no two training seeds share a runner's
    seed, nor (by :class:`RunnerSeeds`) a plate's."""
    return seed * (env_runners + 1)


# train.py's PPO (agents.config.TrainConfig): samples per update, minibatch, epochs, step size
PPO_DEFAULTS = TrainConfig()
TRAIN_BATCH = PPO_DEFAULTS.n_steps * PPO_DEFAULTS.n_envs


def build(
    task: str = "ideal",
    env_runners: int = 2,
    envs_per_runner: int = 1,
    train_batch: int = TRAIN_BATCH,
    minibatch: int = PPO_DEFAULTS.batch_size,
    epochs: int = PPO_DEFAULTS.n_epochs,
    learning_rate: float = PPO_DEFAULTS.learning_rate,
    seed: int = 0,
    env_config: dict | None = None,
    rest_mask: list[float] | None = None,
):
    """An RLlib PPO algorithm on the ``task`` tier's environment (Ray must be initialised or reachable).

    ``env_config`` holds the environment's keyword arguments (e.g. those of
    :meth:`agents.config.TrainConfig.env_arguments`); ``train_batch`` steps are sampled per
    iteration by ``env_runners`` processes (0: sample in the driver) with ``envs_per_runner``
    plates each, stepped together by the batched vector env (the id's ``vector_entry_point``:
    one numba call per step for all of them, not a Python loop over single envs). The loss is
    SB3's, as train.py uses it: clipped surrogate (``clip_range``), value loss weight 0.5 with no
    value clipping, no KL penalty, gradients clipped to norm 0.5, γ and λ of ``TrainConfig``. With
    ``rest_mask`` (:meth:`agents.config.TrainConfig.rest_mask`) the actor is the resting one,
    :class:`agents.rllib_module.RestingPPOTorchRLModule`: no moment at rest, as train.py's.
    """
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.tune.registry import register_env

    # registered with Ray (so known on every node) as RLlib's env creators are
    register_env(rllib_env := f"flutter_env-rllib-{task}", functools.partial(plates, task))
    model_config = {"fcnet_hiddens": list(HIDDEN), "fcnet_activation": "tanh"}
    module: dict = {"model_config": model_config}
    if rest_mask is not None:
        from ray.rllib.core.rl_module.rl_module import RLModuleSpec

        from agents.rllib_module import REST_MASK, RestingPPOTorchRLModule

        resting = {**model_config, REST_MASK: list(rest_mask)}
        module = {"rl_module_spec": RLModuleSpec(module_class=RestingPPOTorchRLModule, model_config=resting)}
    config = (
        PPOConfig()
        .environment(rllib_env, env_config=env_config or {})
        .framework("torch")
        .rl_module(**module)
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
            gamma=PPO_DEFAULTS.gamma,
            lambda_=PPO_DEFAULTS.gae_lambda,
            clip_param=PPO_DEFAULTS.clip_range,
            entropy_coeff=PPO_DEFAULTS.ent_coef,
            vf_loss_coeff=SB3_VALUE_WEIGHT,
            vf_clip_param=float("inf"),
            use_kl_loss=False,
            grad_clip=SB3_GRADIENT_NORM,
            grad_clip_by="global_norm",
        )
        .debugging(seed=run_seed(seed, env_runners))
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


def sampled_steps(result: dict) -> int:
    """The env steps sampled so far, from an iteration's result (a remote runner's count may trail
    by one iteration)."""
    runners = result.get("env_runners", {})
    return int(result.get("num_env_steps_sampled_lifetime", runners.get("num_env_steps_sampled_lifetime", 0)))


def _summary(result: dict) -> tuple[int, float]:
    runners = result.get("env_runners", {})
    return sampled_steps(result), float(runners.get("episode_return_mean", float("nan")))


def actor_weights(algo) -> dict[str, np.ndarray]:
    """The weights of ``algo``'s actor in the project's policy-file layout (an
    :class:`agents.policy_file.MLPActor`: the deterministic action is the mean of RLlib's Gaussian,
    clipped to [-1, 1])."""
    import numpy as np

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
    return {k: np.asarray(v, np.float32) for k, v in weights.items()}


def actor_spec(config, **training) -> PolicyFile:
    """The policy-file description of the actor trained with ``config`` (the
    :class:`agents.config.TrainConfig` whose env arguments the runners used, and whose ``policy``
    says whether the actor rests); ``training``: facts of the run for ``policy.json``."""
    from agents.policy_file import PolicyFile

    return PolicyFile(
        tier=config.task,
        algorithm=ALGORITHM,
        observations=config.observed,
        history_length=config.history_length,
        resting=config.policy == "resting",
        layers=len(HIDDEN),
        training={"task": config.task, "library": "ray.rllib", **training},
    )


def export_policy(algo, config, out: Path, weights: dict[str, np.ndarray] | None = None, **training) -> Path:
    """Write the actor (``weights``, default ``algo``'s present ones, :func:`actor_weights`) as
    the project's policy files in ``out``; ``config`` and ``training`` as :func:`actor_spec`."""
    from agents.policy_file import save_policy

    return save_policy(out, actor_spec(config, **training), weights if weights is not None else actor_weights(algo))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m agents.rllib", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--task", choices=list(TIERS), default="ideal", help="the tier to train on (default: ideal)")
    parser.add_argument("--iterations", type=cli.positive_int, default=20,
                        help="training iterations (default %(default)s)")  # fmt: skip
    parser.add_argument("--env-runners", type=int, default=2,
                        help="sampling processes (default %(default)s; 0: sample in the driver)")  # fmt: skip
    parser.add_argument("--envs-per-runner", type=cli.positive_int, default=1,
                        help="plates each runner steps together in the batched env (default %(default)s)")  # fmt: skip
    parser.add_argument("--train-batch", type=cli.positive_int, default=TRAIN_BATCH,
                        help="env steps sampled per iteration (default %(default)s)")  # fmt: skip
    parser.add_argument("--minibatch", type=cli.positive_int, default=PPO_DEFAULTS.batch_size,
                        help="samples per gradient step (default %(default)s)")  # fmt: skip
    parser.add_argument("--epochs", type=cli.positive_int, default=PPO_DEFAULTS.n_epochs,
                        help="passes over each iteration's samples (default %(default)s)")  # fmt: skip
    parser.add_argument("--seed", type=cli.non_negative_int, default=0,
                        help="training seed (default %(default)s; no two seeds share a plate's draws)")  # fmt: skip
    parser.add_argument("--episode-steps", type=cli.positive_int, default=1000,
                        help="time limit of each training episode, in steps (0.1 semichord each at N_el = 20; "
                        "default %(default)s)")  # fmt: skip
    parser.add_argument("--start", choices=("auto", "lco", "disturbance"),
                        help="episode start (default: the tier's training starts, as train.py)")  # fmt: skip
    parser.add_argument(
        "--validate-every", type=int, default=TrainConfig.validate_every, metavar="STEPS",
        help="play the tier's validation split every STEPS env steps and after the last iteration, and keep the "
        "best policy seen there, as train.py does (default %(default)s; 0: keep the last policy)",
    )  # fmt: skip
    parser.add_argument("--policy", choices=("resting", "mlp"), default=PPO_DEFAULTS.policy,
                        help="resting: no moment at rest by construction, as train.py's; mlp: RLlib's plain MLP "
                        "(default %(default)s)")  # fmt: skip
    parser.add_argument("--address", metavar="ADDRESS", help="an existing Ray cluster (default: start a local one)")
    parser.add_argument("--out", type=Path, default=Path("runs/rllib"),
                        help="output folder: RLlib's checkpoint, policy/, train.log (default %(default)s)")  # fmt: skip
    args = parser.parse_args(argv)
    if args.env_runners < 0:
        parser.error(f"--env-runners {args.env_runners}: must be 0 or more")
    if args.validate_every < 0:
        parser.error(f"--validate-every {args.validate_every}: must be 0 (none) or a number of steps")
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
        config = TrainConfig.for_task(args.task, seed=args.seed, policy=args.policy)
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
            rest_mask=config.rest_mask() if config.policy == "resting" else None,
        )
        log = Log(args.out / "train.log")
        log(placement(algo, args.envs_per_runner))
        validator = None
        if args.validate_every:
            from agents.controllers import PolicyController
            from agents.selection import Validator

            validator = Validator(actor_spec(config), args.task, PolicyController.from_actor, log)
        start = time.perf_counter()
        done = steps = 0
        next_validation = args.validate_every
        interrupted = False
        try:
            for i in range(1, args.iterations + 1):
                steps, mean_return = _summary(algo.train())
                done = i
                if steps == 0 and i >= STALLED_ITERATIONS:  # RLlib restarts failing runners without a word
                    algo.stop()
                    print(f"agents.rllib: after {i} iterations the env runners have sampled nothing: they fail, "
                          "see the worker logs under /tmp/ray/session_latest/logs (on each node)")  # fmt: skip
                    return 1
                elapsed = time.perf_counter() - start
                left = elapsed / i * (args.iterations - i)
                returns = (f"mean episode return {mean_return:.1f}" if math.isfinite(mean_return)
                           else "no episode ended in this iteration")  # fmt: skip
                log(f"iteration {i}/{args.iterations}: {steps:,} steps, {returns}, {steps / elapsed:,.0f} steps/s, "
                    f"{duration(elapsed)}, about {duration(left)} left")  # fmt: skip
                if validator is not None and (steps >= next_validation or i == args.iterations):
                    validator.check(actor_weights(algo), steps)
                    next_validation = (steps // args.validate_every + 1) * args.validate_every
        except KeyboardInterrupt:  # what was trained is saved, and the run ends in one line
            interrupted = True
        algo.save(str(args.out.resolve()))
        facts = {"seed": args.seed, "iterations": done, "env_steps": steps,
                 "wall_seconds": round(time.perf_counter() - start, 1), "interrupted": interrupted}  # fmt: skip
        weights = None
        if validator is not None and validator.best is not None:  # the best policy on validation is the one kept
            weights = validator.best_weights
            facts["validation"] = dataclasses.asdict(validator.best)
            facts["validations"] = [dataclasses.asdict(v) for v in validator.history]
        policy = export_policy(algo, config, args.out / "policy", weights, **facts)
        algo.stop()
        if interrupted:
            print(f"agents.rllib: interrupted after {done} iterations; checkpoint in {args.out}, policy in {policy}")
            return 130
        kept = "" if validator is None or validator.best is None else (
            f" (the best on validation, after {validator.best.steps:,} steps)")  # fmt: skip
        print(f"checkpoint in {args.out}; policy files{kept} in {policy} (python -m agents.evaluate --policy {policy})")
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
