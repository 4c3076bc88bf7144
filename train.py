"""Train a controller to suppress the near-ground flutter of the plate, then evaluate it.

    python train.py                                   # PPO on the ideal tier, until it passes its validation split
    python train.py --quick --no-evaluate             # a smoke run: until the near-ground target (about 60,000 steps)
    python train.py --task realistic --algo residual_ppo --total-timesteps 1000000

Training draws from the tier's envelope (the benchmark's train split) on the batched vector env.
Every --validate-every steps it plays the tier's validation split (never the test split) and keeps
the best policy seen there; by default it stops once the policy succeeds on every fluttering
validation case (``--total-timesteps N`` trains exactly N steps instead). Writes to --out the
policy as safe files (``policy.json``, ``policy.safetensors``: what the benchmark loads), SB3's
``model.zip`` to resume from, ``config.json`` and ``train.log``; then runs ``agents.evaluate`` on
the validation split and writes its results to ``OUT/evaluation``. Ctrl-C stops training, saves the
best policy so far and exits.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

from agents.config import ALGORITHMS, TrainConfig
from flutter_env import cli

DEFAULT_OUT = Path("runs/train")


def make_env(config: TrainConfig, rank: int, max_episode_steps: int):
    def build():
        import gymnasium as gym

        import flutter_env  # noqa: F401
        from flutter_env.envs.tiers import TIERS

        env = gym.make(TIERS[config.task].id, max_episode_steps=max_episode_steps, **config.env_arguments())
        env.reset(seed=config.env_seed + rank)
        return env

    return build


def controller_factory(config: TrainConfig):
    """How an actor being trained becomes a benchmark controller (alone, or on its LQG), and the
    tier's LQG schedule and the phased loop's regulation schedule where the algorithm uses them
    (``None`` where not): built once, for the training env's loops and every validation's."""
    from agents.controllers import PolicyController

    if config.algo in ("ppo", "sac", "recurrent_ppo"):
        return PolicyController.from_actor, None, None
    from agents.baselines import residual_base, tier_schedule, tier_schedules
    from agents.residual import ResidualController

    # the residual's base, or the expert cloned; the phased loop's regulation designs (which the
    # MPC plans on too) on the same models
    if config.residual_base == "phased_lqg" or config.expert == "gain_scheduled_mpc":
        schedule, regulation = tier_schedules(config.task, n_jobs=2)
    else:
        schedule, regulation = tier_schedule(config.task, n_jobs=2), None
    if config.residual_base is None:  # cloned from an expert
        return PolicyController.from_actor, schedule, regulation

    def make(actor):
        base = residual_base(config.task, config.residual_base, config.observed, schedule, regulation=regulation)
        return ResidualController(base, actor, config.residual_bound, config.corrects)

    return make, schedule, regulation


def make_model(config: TrainConfig, schedule=None, tensorboard: Path | None = None, regulation=None):
    """PPO (SB3's; or its SAC, or sb3-contrib's RecurrentPPO) on ``config``'s training env: the
    batched vector env (or a process per plate), around the gain-scheduled LQG of ``schedule``
    (and, for the phased loop, the regulation designs of ``regulation``) for a residual policy,
    monitored and normalised as ``config`` says; SB3's logger writes nothing unless
    ``tensorboard`` names a folder."""
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize

    if config.vec == "batched":  # every plate's physics in one process, on config.num_threads threads
        from flutter_env.envs.sb3 import SB3VecEnv
        from flutter_env.envs.vector import PlateFlutterGroundVectorEnv

        plates = PlateFlutterGroundVectorEnv(
            num_envs=config.n_envs,
            num_threads=config.num_threads,
            max_episode_steps=config.episode_steps,
            **config.env_arguments(),
        )
        venv = SB3VecEnv(plates)
    else:
        env_fns = [make_env(config, i, config.episode_steps) for i in range(config.n_envs)]
        venv = SubprocVecEnv(env_fns) if config.n_envs > 1 else DummyVecEnv(env_fns)
    if config.residual_base is not None:
        from agents.baselines import residual_base
        from agents.residual import ResidualVecEnv

        base = residual_base(config.task, config.residual_base, config.observed, schedule, plates=config.n_envs,
                             regulation=regulation)  # fmt: skip
        venv = ResidualVecEnv(venv, base, config.residual_bound, config.corrects)
    venv = VecMonitor(venv)
    venv = VecNormalize(venv, norm_obs=config.normalize_observations, norm_reward=False, gamma=config.gamma)
    algorithm, arguments = (SAC, config.sac_arguments()) if config.algo == "sac" else (PPO, config.ppo_arguments())
    if config.algo == "recurrent_ppo":
        from sb3_contrib import RecurrentPPO

        algorithm = RecurrentPPO
    model = algorithm(
        env=venv,
        seed=config.seed,
        verbose=0,
        tensorboard_log=None if tensorboard is None else str(tensorboard),
        **arguments,
    )
    # SB3 seeds plate i with seed + i, so that seeds s and s + 1 would share 15 of their 16 plates'
    # draws (operating points, starts, turbulence): each training seed gets plates of its own
    model.get_env().seed(config.env_seed)
    if tensorboard is None:  # SB3's own default logger would leave an empty folder in the temp dir at every run
        from stable_baselines3.common.logger import Logger

        model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def train(
    config: TrainConfig,
    out: Path,
    tensorboard: bool = False,
    progress: bool = True,
    stop: str = "validation",
) -> dict:
    """Train and save. ``stop``: ``"validation"`` (when the validation split is passed),
    ``"target"`` (the near-ground target of ``agents.target``) or ``"budget"`` (all of
    ``config.total_timesteps``). Returns what happened: steps, seconds, when the stop criterion
    was met, the best validation and the files written."""
    import torch
    from stable_baselines3.common.callbacks import CheckpointCallback

    from agents.progress import Log, ProgressCallback
    from agents.selection import ValidationCallback
    from agents.target import TargetCallback
    from flutter_env.envs.tiers import warm_starts

    torch.set_num_threads(1)  # the cores belong to the environments; the MLP is small
    out.mkdir(parents=True, exist_ok=True)
    config.save(out / "config.json")
    log = Log(out / "train.log")
    log(f"train.py: {config.algo} on the {config.task} tier; computing the envelope's starts (cached after the "
        "first run), then compiling and training")  # fmt: skip
    warm_starts(config.env_arguments(), log_file=out / "train.log" if progress else None)
    make_controller, schedule, regulation = controller_factory(config)
    model = make_model(config, schedule, out / "tensorboard" if tensorboard else None, regulation)
    venv = model.get_env()
    every = max(config.eval_every // config.n_envs, 1)
    spec = config.policy_file()
    validation = ValidationCallback(config.validate_every, spec, config.task, make_controller,
                                    stop=stop == "validation", log=log)  # fmt: skip
    callbacks = [
        CheckpointCallback(save_freq=every, save_path=str(out / "checkpoints"), save_vecnormalize=True),
        validation,
    ]
    began = time.perf_counter()
    if config.expert is not None:
        callbacks.append(clone_expert(model, config, schedule, regulation, validation.validator, log))
    target = None
    if stop == "target":
        target = TargetCallback(config.target_every, spec, stop=True, log=log)
        callbacks.append(target)
    if progress:
        until = {"validation": "until the validation split passes, at most", "target": "until the target, at most"}
        desc = f"training ({until[stop]} {config.total_timesteps:,} steps)" if stop in until else "training"
        callbacks.append(ProgressCallback(config.total_timesteps - model.num_timesteps, log_file=out / "train.log",
                                          desc=desc, at_most=stop in until))  # fmt: skip
    interrupted = False
    done = stop == "validation" and validation.validator.passed_at is not None  # a clone that passes already
    try:  # from the steps already played (an expert's demonstrations) to the budget
        if not done:
            model.learn(total_timesteps=config.total_timesteps - model.num_timesteps, callback=callbacks,
                        reset_num_timesteps=False)  # fmt: skip
    except KeyboardInterrupt:
        interrupted = True
    seconds = time.perf_counter() - began
    validator = validation.validator
    if validator.best is None and not interrupted:
        validation.check()  # at least one validation: the policy kept is the best one seen there
    model.save(out / "model.zip")  # SB3's own archive, to resume training (pickles: load only your own)
    venv.save(str(out / "vecnormalize.pkl"))
    venv.close()
    weights = validator.best_weights
    best = None if validator.best is None else dataclasses.asdict(validator.best)
    files = export(model, venv, config, out, weights, env_steps=int(model.num_timesteps),
                   wall_seconds=round(seconds, 1), validation=best, interrupted=interrupted)  # fmt: skip
    return {
        "steps": int(model.num_timesteps),
        "seconds": seconds,
        "interrupted": interrupted,
        "best": validator.best,
        "passed_at": validator.passed_at,
        "target_at": None if target is None else (target.met_at, target.met_steps),
        "files": files,
    }


def clone_expert(model, config: TrainConfig, schedule, regulation, validator, log):
    """bc_ppo, mpc_bc_ppo: clone the tier's gain-scheduled LQG (``schedule``), or its MPC on the
    phased loop's regulation designs (``regulation``), into ``model``'s actor on the training env
    (:mod:`agents.imitation`), validate the clone, and return the callback that keeps its actor
    fixed while the critic learns. The demonstrations' steps are counted as the model's."""
    import math

    from agents.baselines import NAMES, tier_mpc
    from agents.controllers import GainScheduledLQG
    from agents.imitation import FrozenActorCallback, clone, demonstrate
    from agents.policy_file import actor_from_sb3

    if config.expert is None:
        raise ValueError(f"clone_expert: {config.algo} is not cloned from an expert (see CLONING_ALGORITHMS)")
    expert: GainScheduledLQG
    if config.expert == "gain_scheduled_mpc":
        expert = tier_mpc(config.task, regulation, config.observed, plates=config.n_envs)
    else:
        expert = GainScheduledLQG(schedule, config.observed, plates=config.n_envs)
    noise = math.exp(config.log_std_init)  # the policy's own exploration at the start of fine-tuning
    log(f"[cloning] the {NAMES[config.expert]} plays {config.demonstration_steps:,} steps (exploration noise "
        f"{noise:.2f} of full command)")  # fmt: skip
    shown = demonstrate(model.get_env(), expert, config.demonstration_steps, noise, config.seed)
    report = clone(model.policy, shown, config.cloning_epochs, config.batch_size, config.learning_rate, config.seed)
    log(f"[cloning] {report.env_steps:,} steps, {config.cloning_epochs} passes: RMS action error "
        f"{report.rms_error_before:.3f} -> {report.rms_error_after:.3f} (the expert's RMS command "
        f"{report.rms_command:.3f}); the actor is then fixed for {config.critic_steps:,} steps while the critic "
        "learns")  # fmt: skip
    model.num_timesteps = report.env_steps
    validator.check(actor_from_sb3(model.policy, validator.spec), model.num_timesteps)
    return FrozenActorCallback(report.env_steps + config.critic_steps)


def export(model, venv, config: TrainConfig, out: Path, weights=None, **training) -> list[Path]:
    """Write the actor (``weights``, default the model's present ones) as the project's safe
    policy files (``policy.json`` and ``policy.safetensors``, :mod:`agents.policy_file`)."""
    from agents.policy_file import METADATA, WEIGHTS, actor_from_sb3, save_policy

    spec = config.policy_file(**training)
    if config.normalize_observations:
        rms = venv.obs_rms
        normalisation = {"mean": rms.mean.tolist(), "var": rms.var.tolist(), "epsilon": float(venv.epsilon),
                         "clip": float(venv.clip_obs)}  # fmt: skip
        spec = dataclasses.replace(spec, normalisation=normalisation)
    save_policy(out, spec, weights if weights is not None else actor_from_sb3(model.policy, spec))
    return [out / METADATA, out / WEIGHTS, out / "model.zip", out / "config.json", out / "train.log"]


def main(argv: list[str] | None = None) -> int:
    from flutter_env.envs.tiers import TIERS
    from flutter_env.progress import duration

    # --help comes last: the defaults shown depend on --task and --algo, parsed first
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter, add_help=False
    )
    parser.add_argument("--task", choices=list(TIERS), default="ideal",
                        help="the tier to train on (default: ideal, PlateFlutterGround-v0)")  # fmt: skip
    parser.add_argument("--algo", choices=ALGORITHMS, default="ppo",
                        help="ppo: the policy acts alone (default); residual_ppo: it corrects the tier's "
                        "gain-scheduled LQG; phased_residual_ppo: it corrects the phased loop (that LQG until "
                        "the plate settles, then one of the score's control weight); informed_ppo: it acts alone, "
                        "reading that LQG's command; bc_ppo: PPO from a clone "
                        "of that LQG; mpc_bc_ppo: PPO from a clone of the tier's rate-aware MPC; "
                        "sac: soft actor-critic (off-policy); recurrent_ppo: PPO with an LSTM "
                        "policy")  # fmt: skip
    known, _ = parser.parse_known_args(argv)
    defaults = TrainConfig.for_task(known.task, known.algo)
    parser.add_argument(
        "--total-timesteps", type=cli.positive_int, metavar="N",
        help=f"train exactly N environment steps, keeping the best on validation (default: up to "
        f"{defaults.total_timesteps:,}, stopping once the validation split is passed)",
    )  # fmt: skip
    parser.add_argument(
        "--quick", action="store_true",
        help="a smoke run: stop at the near-ground target of agents/target.py (ideal tier only)",
    )  # fmt: skip
    parser.add_argument("--seed", type=cli.non_negative_int, default=defaults.seed, help="training seed (default 0)")
    parser.add_argument("--reward", choices=("exp", "log"), default=defaults.reward_form,
                        help=f"the env reward's form: exp(-cost), or the benchmark's log scale of the cost "
                        f"(default {defaults.reward_form})")  # fmt: skip
    parser.add_argument(
        "--randomise-hardware", action="store_true",
        help="draw each training episode's actuator and sensors (domain randomisation, up to the test split's "
        "degraded hardware: flutter_env.envs.actuation.TRAINING_HARDWARE)",
    )  # fmt: skip
    parser.add_argument(
        "--randomise-plate", action="store_true",
        help="draw each training episode's plate (mass ratio, frequency ratio, radius of gyration, centre of "
        "mass) about the test split's other plates: flutter_env.envs.plate_range.TRAINING_PLATES",
    )  # fmt: skip
    parser.add_argument(
        "--lr-schedule", choices=("constant", "linear"), default=defaults.learning_rate_schedule,
        help=f"the learning rate ({defaults.learning_rate:g}) held, or decayed linearly to 0 over the budget "
        f"(default {defaults.learning_rate_schedule})",
    )  # fmt: skip
    parser.add_argument(
        "--validate-every", type=cli.positive_int, default=defaults.validate_every, metavar="N",
        help=f"environment steps between validations (default {defaults.validate_every:,})",
    )  # fmt: skip
    parser.add_argument("--vec", choices=("batched", "subproc"), default=defaults.vec,
                        help="batched: one process, the physics on --threads threads (default); subproc: SB3's "
                        "SubprocVecEnv, a process per environment")  # fmt: skip
    parser.add_argument("--n-envs", type=cli.positive_int, metavar="N",
                        help=f"environments (plates) (default: {defaults.n_envs} batched, the cores subproc; "
                        f"at most {MAX_ENVS})")  # fmt: skip
    parser.add_argument("--threads", type=cli.positive_int, default=min(defaults.num_threads, os.cpu_count() or 1),
                        help=f"physics threads of the batched env (default: {defaults.num_threads}, at most the "
                        "cores)")  # fmt: skip
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help=f"output folder (default {DEFAULT_OUT})")
    parser.add_argument("--tensorboard", action="store_true", help="write TensorBoard logs to OUT/tensorboard")
    parser.add_argument(
        "--no-progress",
        action="store_true",
        help="no progress (default: a bar in a terminal, a line every 30 s elsewhere, and OUT/train.log)",
    )
    parser.add_argument("--no-evaluate", action="store_true", help="skip the evaluation after training")
    parser.add_argument("-h", "--help", action="help", help="show this message and exit")
    args = parser.parse_args(argv)
    if args.tensorboard:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            parser.error("--tensorboard needs the tensorboard package: pip install tensorboard")
    if args.threads > (os.cpu_count() or 1):
        parser.error(f"--threads {args.threads}: this machine has {os.cpu_count()} cores")
    if args.quick and args.task != "ideal":
        parser.error("--quick: the near-ground target is a case of the ideal tier; use it with --task ideal")
    if args.quick and args.total_timesteps is not None:
        parser.error("--quick and --total-timesteps exclude each other")
    if args.n_envs is not None and args.n_envs > MAX_ENVS:
        parser.error(f"--n-envs {args.n_envs}: at most {MAX_ENVS} (each plate holds its wake and histories)")
    cli.output_folder(parser, args.out)
    n_envs = args.n_envs or (defaults.n_envs if args.vec == "batched" else os.cpu_count() or 1)
    config = dataclasses.replace(
        defaults,
        total_timesteps=args.total_timesteps or defaults.total_timesteps,
        seed=args.seed,
        n_envs=n_envs,
        vec=args.vec,
        num_threads=args.threads,
        validate_every=args.validate_every,
        reward_form=args.reward,
        randomise_hardware=args.randomise_hardware,
        randomise_plate=args.randomise_plate,
        learning_rate_schedule=args.lr_schedule,
        n_steps=max(defaults.n_steps * defaults.n_envs // n_envs, 16),  # the same 2048 samples per update
    )
    stop = "target" if args.quick else "budget" if args.total_timesteps is not None else "validation"
    found = train(config, args.out, tensorboard=args.tensorboard, progress=not args.no_progress, stop=stop)
    best = found["best"]
    what = f"{config.algo} on the {config.task} tier, {found['steps']:,} steps in {duration(found['seconds'])}"
    if found["interrupted"]:
        what += " (interrupted)"
    if stop == "target":
        met = found["target_at"]
        verdict = "target not met" if met[0] is None else f"target met after {met[0]:.0f} s ({met[1]:,} steps)"
    elif found["passed_at"] is not None:
        verdict = f"passed the validation split after {found['passed_at'][1]:,} steps"
    else:
        verdict = "did NOT pass the validation split (see the evaluation below for where it fails)"
    if best is not None:
        verdict += (f"; policy kept: {best.steps:,} steps, {best.successes}/{best.episodes} validation "
                    f"episodes succeed, mean score {best.mean_score:.3f}")  # fmt: skip
    print(f"trained {what}: {verdict}\nwrote {', '.join(str(p) for p in found['files'])}")
    if not args.no_evaluate and not found["interrupted"]:
        from agents.evaluate import main as evaluate

        evaluate(["--tiers", config.task, "--policy", str(args.out), "--out", str(args.out / "evaluation")])
    return 0


# Plates of one run: each holds its wake, histories and work arrays (a few MB); this many already
# take minutes per rollout on 2 cores.
MAX_ENVS = 1024


def run(argv: list[str] | None = None) -> int:
    """:func:`main`, with a Ctrl-C before training (the starts, say) ending in one line."""
    try:
        return main(argv)
    except KeyboardInterrupt:
        print("train.py: interrupted before training started; nothing was trained")
        return 130


if __name__ == "__main__":
    raise SystemExit(run())
