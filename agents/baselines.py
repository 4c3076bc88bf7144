"""The benchmark's controllers, designed per tier, and the committed learned policies.

* ``open_loop``: zero moment;
* ``velocity_feedback``: ``a = -(2 theta'/0.1 - 4 h'/0.05)``, gains tuned at V = 1.95, H = 0.5,
  without the plunge-rate term where the tier does not measure it;
* ``lqg``: one LQG designed at V = 1.95, H = 0.5 for the ideal plant, on the tier's channels;
* ``gain_scheduled_lqg``: LQGs over the tier's envelope, designed with its actuator and sensors
  in the loop, scheduled on the measured airspeed and altimeter (the benchmark's reference);
* ``gain_scheduled_lqg_told``: the same designs scheduled on the exact V and H of the reset
  info, as in the benchmark's first version (more information than the others get);
* ``phased_lqg``: the gain-scheduled LQG until the plate has settled, then designs of the
  score's control weight (:class:`~agents.controllers.PhasedLQG`): the loop that residual PPO on
  the phased LQG corrects, so that the tables say what its correction adds;
* ``gain_scheduled_mpc``: model predictive control within the actuator's saturation and rate
  limit on the phased loop's regulation designs, each on its Kalman estimate (the gain-scheduled
  LQG's filter design) (:mod:`agents.mpc`): the classical answer to a tight rate limit, which the
  LQGs leave out;
* learned policies: policy files (:mod:`agents.policy_file`), on what they were trained on.

Every controller but the told LQG observes the tier's channels and the operating point
(:data:`~flutter_env.envs.plate_flutter_ground.OPERATING_POINT`); the env draws the same sensor
noise for every channel whichever a controller reads, so all meet the same noise on a seed.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from agents.controllers import (
    LQG,
    BatchedLoop,
    Controller,
    GainScheduledLQG,
    OpenLoop,
    PhasedLQG,
    PolicyController,
    VelocityFeedback,
)
from agents.linear_model import OUTPUTS, ModelGrid, identify, identify_grid
from agents.lqg import SCHEDULE_HEIGHTS, GainSchedule, LQGWeights, build_schedule, design_lqg, loop_margins
from agents.mpc import GainScheduledMPC
from agents.policy_file import RANDOMISED, RESIDUAL_BASES
from agents.scores import SCORE_WEIGHTS
from flutter_env.envs.actuation import Actuator, Sensors
from flutter_env.envs.observer import OPERATING_POINT
from flutter_env.envs.tiers import TIERS
from flutter_env.params import Turbulence

if TYPE_CHECKING:  # agents.residual imports Stable-Baselines3, which the baselines do not need
    from agents.residual import ResidualController

__all__ = [
    "build_controllers",
    "seeded_names",
    "tier_models",
    "tier_schedule",
    "tier_schedules",
    "schedule_speeds",
    "policy_directory",
    "committed_policies",
    "committed_controller",
    "learned_controller",
    "residual_base",
    "tier_mpc",
    "tier_actuator",
    "tier_channels",
    "label",
    "margins",
    "tune_velocity_feedback",
    "DESIGN_POINT",
    "VELOCITY_GAINS",
    "SCHEDULE_WEIGHTS",
    "PHASED_WEIGHTS",
    "SCHEDULE_LENGTH",
    "POLICIES",
]

DESIGN_POINT = (1.95, 0.5)  # (V, H) where the single-point LQG's model is identified and the gains were tuned
VELOCITY_GAINS = (2.0, -4.0)  # pitch-rate and plunge-rate gains, tuned by tune_velocity_feedback()
# The gain-scheduled LQG's control weight: with the reward's 0.1 the linear design saturates the
# lagging, rate-limited actuator from a switch-on state and strikes the ground at V = 2.3,
# H = 0.25; 1.0 keeps it on the plate over the realistic envelope (docs/control.md, its design).
SCHEDULE_WEIGHTS = LQGWeights(control_weight=1.0)
# The phased loop's regulation design: the score's own control weight, which a settled plate's
# small motion keeps off the actuator's limits.
PHASED_WEIGHTS = replace(SCHEDULE_WEIGHTS, control_weight=SCORE_WEIGHTS.effort)
# Pulse-response length of the schedule's identifications: about 2.5 flutter periods. Longer
# records let a strongly growing mode swamp the Hankel matrix (at V = 2.1, H = 0.25 a
# 1000-step record gives a spurious second unstable pair; 200 and 400 steps agree).
SCHEDULE_LENGTH = 400
# The schedule's speed grid starts below every envelope's onset and steps by 0.1 to the top of
# the tier's envelope.
SCHEDULE_START, SCHEDULE_STEP = 1.9, 0.1
POLICIES = Path(__file__).parent  # the committed policies: policy (ideal), policy-realistic, ...
NAMES = {
    "open_loop": "open loop",
    "velocity_feedback": "velocity feedback",
    "lqg": "single-point LQG",
    "gain_scheduled_lqg": "gain-scheduled LQG",
    "gain_scheduled_lqg_told": "gain-scheduled LQG, told V and H",
    "phased_lqg": "phased LQG",
    "gain_scheduled_mpc": "gain-scheduled MPC",
    "ppo": "PPO",
    "residual_ppo": "residual PPO",
    "phased_residual_ppo": "residual PPO on the phased LQG",
    "informed_ppo": "PPO reading the LQG's command",
    "bc_ppo": "expert-guided PPO",
    "mpc_bc_ppo": "expert-guided PPO from the MPC",
    "sac": "SAC",
    "recurrent_ppo": "recurrent PPO",
    "rllib_ppo": "PPO (RLlib)",
}


def label(name: str) -> str:
    """A controller's name as tables and figures print it (``ppo@1``: PPO, training seed 1)."""
    if name.endswith(" (seeds)"):  # the group of an algorithm's training seeds
        return f"{label(name[: -len(' (seeds)')])}, all seeds"
    base, _, seed = name.partition("@")
    randomised = next((suffix for suffix in RANDOMISED if base.endswith(suffix)), None)
    if randomised is not None:  # trained with domain randomisation (PolicyFile.controller_name)
        text = f"{label(base[: -len(randomised)])}, {RANDOMISED[randomised]}"
    else:
        text = NAMES.get(base, base.replace("_", " "))
    return f"{text}, seed {seed}" if seed else text


def policy_directory(tier: str) -> Path:
    """Where the committed policy of a tier lives (``agents/policy`` for the ideal tier)."""
    return POLICIES / ("policy" if tier == "ideal" else f"policy-{tier}")


def tier_channels(tier: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """What a tier's controllers observe (its channels and the operating point), and which of
    those the identified models output (the LQGs' measured channels)."""
    own = tuple(TIERS[tier].settings.get("observations", OUTPUTS))
    return own + OPERATING_POINT, tuple(name for name in own if name in OUTPUTS)


def schedule_speeds(tier: str) -> tuple[float, ...]:
    """The gain schedule's speeds: from 1.9 in steps of 0.1 to the top of the tier's envelope."""
    top = TIERS[tier].training_arguments()["speed_range"][1]
    count = int(round((top - SCHEDULE_START) / SCHEDULE_STEP)) + 1
    return tuple(round(SCHEDULE_START + k * SCHEDULE_STEP, 10) for k in range(count))


def tier_models(tier: str, n_jobs: int = 1, gust_aware: bool = False) -> ModelGrid:
    """The models a tier's gain schedules are designed on, identified at its grid points (with
    the gust channel for ``gust_aware`` designs): build them once where several designs are
    made (:func:`tier_schedule`'s ``models``)."""
    return identify_grid(schedule_speeds(tier), SCHEDULE_HEIGHTS, SCHEDULE_LENGTH, gust_aware, n_jobs)


def tier_schedule(
    tier: str,
    n_jobs: int = 1,
    weights: LQGWeights = SCHEDULE_WEIGHTS,
    gust_aware: bool = False,
    models: ModelGrid | None = None,
    sensors: Sensors | None = None,
) -> GainSchedule:
    """The gain-scheduled LQG's designs for a tier's actuator, sensors, channels and envelope
    (``weights``: the benchmark's, or another design's for a probe; ``gust_aware``: designs that
    model the tier's turbulence, :func:`agents.lqg.design_lqg`; ``models``: the tier's
    :func:`tier_models`, identified when not given; ``sensors``: other sensors than the tier's,
    for a probe)."""
    settings = TIERS[tier].settings
    turbulence = settings.get("gust") if gust_aware else None
    if gust_aware and not isinstance(turbulence, Turbulence):
        raise ValueError(f"tier_schedule: the {tier} tier has no turbulence for a gust-aware design to model")
    return build_schedule(
        settings.get("actuator"),
        sensors or settings.get("sensors"),
        tier_channels(tier)[1],
        speeds=schedule_speeds(tier),
        heights=SCHEDULE_HEIGHTS,
        weights=weights,
        length=SCHEDULE_LENGTH,
        n_jobs=n_jobs,
        turbulence=turbulence,
        models=models,
    )


def tier_schedules(tier: str, n_jobs: int = 1, models: ModelGrid | None = None) -> tuple[GainSchedule, GainSchedule]:
    """The tier's gain-scheduled LQG and the phased loop's regulation designs
    (:data:`PHASED_WEIGHTS`), on one identification (``models``: the tier's :func:`tier_models`,
    identified when not given)."""
    models = models or tier_models(tier, n_jobs)
    return tier_schedule(tier, models=models), tier_schedule(tier, weights=PHASED_WEIGHTS, models=models)


def _completed(
    tier: str, schedule: GainSchedule | None, regulation: GainSchedule | None
) -> tuple[GainSchedule, GainSchedule]:
    """The gain schedule and the phased loop's regulation designs given, those missing built
    (both on one identification where neither is given)."""
    if schedule is None and regulation is None:
        return tier_schedules(tier)
    return schedule or tier_schedule(tier), regulation or tier_schedule(tier, weights=PHASED_WEIGHTS)


def build_controllers(
    tier: str,
    policies: list[Path] | None = None,
    schedule: GainSchedule | None = None,
    regulation: GainSchedule | None = None,
) -> dict[str, Controller]:
    """The baselines of a tier and the learned policies in ``policies`` (each checked to be the
    tier's: :class:`~agents.policy_file.PolicyMismatch` otherwise). ``schedule``: the
    gain-scheduled LQG's designs when already built for this tier; ``regulation``: the phased
    loop's (:data:`PHASED_WEIGHTS`), likewise; the phased baseline and every policy on the phased
    loop share them."""
    observations, measured = tier_channels(tier)
    own = observations[: -len(OPERATING_POINT)]
    pitch_gain, plunge_gain = VELOCITY_GAINS
    schedule, regulation = _completed(tier, schedule, regulation)
    controllers: dict[str, Controller] = {
        "open_loop": OpenLoop(),
        "velocity_feedback": VelocityFeedback(
            pitch_gain, plunge_gain if "h_rate" in observations else 0.0, observations
        ),
        "lqg": LQG(design_lqg(identify(*DESIGN_POINT, length=1000), measured=measured), observations),
        "gain_scheduled_lqg": GainScheduledLQG(schedule, observations, "measured"),
        "gain_scheduled_lqg_told": GainScheduledLQG(schedule, own, "told"),
        "phased_lqg": residual_base(tier, "phased_lqg", observations, schedule, regulation=regulation),
        "gain_scheduled_mpc": tier_mpc(tier, regulation, observations),
    }
    learned = [learned_controller(directory, tier, schedule, regulation) for directory in policies or ()]
    names = seeded_names([(policy.name, policy.actor.spec.training.get("seed")) for policy in learned])
    for name, policy in zip(names, learned):
        if name in controllers:
            raise ValueError(f"two policies for the {tier} tier are both {name!r}: give each its own training seed")
        controllers[name] = policy
    return controllers


def seeded_names(policies: list[tuple[str, int | None]]) -> list[str]:
    """The benchmark's names of a tier's learned policies, given as (algorithm, training seed):
    ``ALGORITHM@SEED`` where the tier has several policies of the algorithm (its training seeds,
    aggregated together), ``ALGORITHM`` where it has one."""
    algorithms = [algorithm for algorithm, _ in policies]
    return [f"{a}@{seed}" if algorithms.count(a) > 1 else a for a, seed in policies]


def learned_controller(
    directory: Path, tier: str, schedule: GainSchedule | None = None, regulation: GainSchedule | None = None
) -> PolicyController | ResidualController:
    """The controller of a policy folder for ``tier``: the policy alone, or for a residual policy
    its correction on its base loop (``schedule``, ``regulation``: the tier's gain schedule and
    the phased loop's regulation designs, built where needed and not given)."""
    from agents.residual import ResidualController

    policy = PolicyController(directory, tier)
    residual = policy.actor.spec.residual
    if residual is None:
        return policy
    base = residual_base(tier, residual["base"], policy.observations, schedule, regulation=regulation)
    return ResidualController(base, policy.actor, residual["bound"], policy.actor.spec.corrects)


def tier_actuator(tier: str) -> Actuator:
    """The tier's actuator as built (the ideal tier's: exact and instantaneous)."""
    return TIERS[tier].settings.get("actuator", Actuator())


def tier_mpc(tier: str, regulation: GainSchedule, observations: tuple[str, ...], plates: int = 1) -> GainScheduledMPC:
    """The tier's rate-aware MPC (:mod:`agents.mpc`) on the phased loop's regulation designs
    (:func:`tier_schedules`), planning within the tier's actuator, on ``plates`` plates."""
    return GainScheduledMPC(regulation, tier_actuator(tier), observations, plates=plates)


def residual_base(
    tier: str,
    base: str,
    observations: tuple[str, ...],
    schedule: GainSchedule | None = None,
    plates: int = 1,
    regulation: GainSchedule | None = None,
) -> BatchedLoop:
    """The loop a residual policy corrects (:data:`agents.policy_file.RESIDUAL_BASES`), on
    ``plates`` plates: the tier's gain-scheduled LQG (``schedule``: built when not given), or its
    phased loop, which regulates a settled plate with the designs of :data:`PHASED_WEIGHTS`
    (``regulation``: built when not given; pass it where loops are made again and again)."""
    if base not in RESIDUAL_BASES:
        raise ValueError(f"residual_base: base must be one of {list(RESIDUAL_BASES)}, got {base!r}")
    if base == "gain_scheduled_lqg":
        return GainScheduledLQG(schedule or tier_schedule(tier), observations, plates=plates)
    schedule, regulation = _completed(tier, schedule, regulation)
    reference = GainScheduledLQG(schedule, observations, plates=plates)
    return PhasedLQG(reference, GainScheduledLQG(regulation, observations, plates=plates))


def committed_controller(tier: str) -> Controller:
    """The committed learned policy of ``tier`` as a controller: ``env_arguments`` give the env the
    observations and stacked frames it was trained on (``make_tier(tier, **c.env_arguments)``)."""
    policies = committed_policies(tier)
    if not policies:
        raise FileNotFoundError(
            f"no committed policy for the {tier} tier: train one with `python train.py --task {tier}`"
        )
    return learned_controller(policies[0], tier)


def committed_policies(tier: str) -> list[Path]:
    """The committed policy of ``tier``, if there is one."""
    directory = policy_directory(tier)
    return [directory] if (directory / "policy.json").exists() else []


def margins(schedule: GainSchedule) -> list[dict]:
    """Loop margins of a gain-scheduled LQG at each design point of its schedule."""
    rows = []
    for i, v in enumerate(schedule.speeds):
        for j, g in enumerate(schedule.inverse_heights):
            m = loop_margins(schedule.designs[i][j])
            rows.append({"reduced_speed": v, "height": None if g == 0 else 1.0 / g, **m._asdict()})
    return rows


def tune_velocity_feedback(
    pitch_gains=(1.0, 2.0, 4.0, 8.0, 16.0), plunge_gains=(-4.0, -2.0, -1.0, 0.0), steps: int = 2000
):
    """Grid search of the velocity-feedback gains at the design point of the ideal tier: smallest
    final pitch oscillation, ties broken by the lower RMS moment. Returns ``(pitch_gain,
    plunge_gain, table)``."""
    from agents.episodes import run_episode
    from agents.scores import score_episode

    table = []
    for kp in pitch_gains:
        for kh in plunge_gains:
            run = run_episode(VelocityFeedback(kp, kh), "ideal", *DESIGN_POINT, 0, steps)
            score = score_episode(run, steps, 15.0)
            table.append((kp, kh, score.regulation.pitch_oscillation, score.effort.rms_moment))
    best = min(table, key=lambda row: (round(row[2], 4), row[3]))
    return best[0], best[1], table
