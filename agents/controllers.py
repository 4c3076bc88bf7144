"""Controllers with one interface: ``reset(info)`` at an episode start, ``predict(obs) -> action``.

Every controller sees what the environment shows: the scaled observation of
``PlateFlutterGroundEnv`` (its ``observations`` names, newest frame last when stacked; a
controller asks for the channels it reads through :attr:`Controller.env_arguments`) and, at a
reset, the env's ``info``. It returns an action in [-1, 1].
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.linear_model import OUTPUTS
from agents.lqg import GainSchedule, LQGDesign
from agents.policy_file import MLPActor, PolicyMismatch, load_policy
from flutter_env.envs.observer import ALTIMETER_RANGE, OBSERVATION_SCALES, OPERATING_POINT

__all__ = [
    "Controller",
    "OpenLoop",
    "VelocityFeedback",
    "LQG",
    "GainScheduledLQG",
    "PhasedLQG",
    "PolicyController",
    "OUT_OF_RANGE_MARGIN",
    "SETTLED_PITCH",
    "SETTLED_STEPS",
    "UNSETTLED_PITCH",
]

# An altimeter reading this close to its range (chords) is out of range: free air. Ten times the
# realistic tier's altimeter noise, and far from any height the benchmark flies at (up to 1 c).
OUT_OF_RANGE_MARGIN = 0.1
# The phased loop regulates once the measured pitch has stayed within the score's success
# threshold (rad) for longer than a flutter cycle near the ground (about 170 steps), and goes back
# to its recovery loop when the pitch passes a quarter of a near-ground LCO's amplitude (0.23 rad
# at V = 1.95, H = 0.5): a motion growing again.
SETTLED_PITCH = 0.01
SETTLED_STEPS = 200
UNSETTLED_PITCH = 0.05


class Controller:
    """Base class: stateless unless a subclass keeps an estimate between steps.

    ``observations`` names the env's observed quantities (default: the four states).
    """

    name = "controller"
    observations: tuple[str, ...] = OUTPUTS

    @property
    def env_arguments(self) -> dict:
        """What the controller asks of the env beyond its tier: the channels it observes (and a
        policy's stacked frames)."""
        return {"observations": self.observations}

    def reset(self, info: dict | None = None) -> None:
        """Forget the previous episode; ``info`` is the env's reset info."""

    def predict(self, observation: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _newest(self, observation: np.ndarray) -> np.ndarray:
        """The newest frame of a (possibly stacked) observation."""
        return np.asarray(observation, dtype=float).reshape(-1)[-len(self.observations) :]

    def _channel(self, name: str) -> int:
        if name not in self.observations:
            raise ValueError(
                f"{type(self).__name__} needs the observation {name!r}; the env observes {self.observations}"
            )
        return self.observations.index(name)


class OpenLoop(Controller):
    """No control moment."""

    name = "open_loop"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return np.zeros(1, dtype=np.float32)


@dataclass
class VelocityFeedback(Controller):
    """``a = -(pitch_gain theta' + plunge_gain h')`` on the scaled rates, clipped to [-1, 1].

    A moment opposing the pitch rate adds the damping that flutter removes; the plunge term
    adds a coupling through the centre-of-mass offset. A zero gain needs no sensor.
    """

    pitch_gain: float = 2.0
    plunge_gain: float = 0.0
    observations: tuple[str, ...] = OUTPUTS
    name: str = "velocity_feedback"

    def __post_init__(self) -> None:
        self._pitch = self._channel("theta_rate") if self.pitch_gain else None
        self._plunge = self._channel("h_rate") if self.plunge_gain else None

    def predict(self, observation: np.ndarray) -> np.ndarray:
        obs = self._newest(observation)
        action = -sum(gain * obs[i] for gain, i in ((self.pitch_gain, self._pitch), (self.plunge_gain, self._plunge))
                      if i is not None)  # fmt: skip
        return np.array([np.clip(action, -1.0, 1.0)], dtype=np.float32)


class LQG(Controller):
    """An LQG design (:func:`agents.lqg.design_lqg`) run as a current estimator on the measured
    channels: ``z = z_prior + M (o - C z_prior)``, ``a = clip(-K z)``, the filter fed the clipped
    action."""

    name = "lqg"

    def __init__(self, design: LQGDesign, observations: tuple[str, ...] = OUTPUTS) -> None:
        self.observations = tuple(observations)
        self.design = design
        self._rows = [self._channel(OUTPUTS[i]) for i in design.measured]
        self.reset()

    def reset(self, info: dict | None = None) -> None:
        self.state = np.zeros(self.design.A.shape[0])
        self.last_action = 0.0

    def estimate(self, observation: np.ndarray, applied: float) -> float:
        """Update the estimate with the newest observation (``applied``: the last action) and
        return the unclipped command ``-K z``."""
        d = self.design
        o = self._newest(observation)[self._rows]
        prior = d.A @ self.state + d.B[:, 0] * applied
        self.state = prior + d.M @ (o - d.C @ prior)
        return float(-(d.K @ self.state)[0])

    def predict(self, observation: np.ndarray) -> np.ndarray:
        self.last_action = float(np.clip(self.estimate(observation, self.last_action), -1.0, 1.0))
        return np.array([self.last_action], dtype=np.float32)


class BatchedLoop(Controller, ABC):
    """A controller that runs ``plates`` loops at once, one per plate of a vector env:
    :meth:`commands` takes ``(plates, observation)`` arrays, :meth:`applied` the actions the
    plates received, :meth:`reset_plates` starts some of them afresh. ``predict`` and ``reset``
    are the one-plate forms, which issue :meth:`adjusted` commands, clipped. ``operating_point``:
    what schedules the loops, the measured channels or the env's reset info (``"measured"``,
    ``"told"``)."""

    plates: int = 1
    operating_point: str = "measured"

    @abstractmethod
    def reset_plates(self, plates: np.ndarray, infos: list[dict | None] | None = None) -> None:
        """Start the loops of the ``plates`` (a boolean mask) afresh."""

    @abstractmethod
    def commands(self, observations: np.ndarray) -> np.ndarray:
        """``(plates,)`` unclipped commands for ``(plates, observation)`` newest observations."""

    @abstractmethod
    def applied(self, actions: np.ndarray) -> None:
        """The actions the plates received (what the loops' filters are fed at the next step)."""

    def adjusted(self, commands: np.ndarray, observation: np.ndarray) -> np.ndarray:
        """``(plates,)`` commands as the one-plate loop issues them, before clipping: the loop's
        own here; variants of it (:mod:`agents.probes`, :mod:`agents.headroom`) change them,
        and the filters are still fed what is applied."""
        return commands

    def reset(self, info: dict | None = None) -> None:
        self.reset_plates(np.ones(self.plates, dtype=bool), [info] * self.plates)

    def predict(self, observation: np.ndarray) -> np.ndarray:
        action = np.clip(self.adjusted(self.commands(observation), observation), -1.0, 1.0)
        self.applied(action)
        return action.astype(np.float32)


class GainScheduledLQG(BatchedLoop):
    """LQG designs over a grid of operating points (:class:`agents.lqg.GainSchedule`), blended
    with bilinear weights in ``(V, 1/H)`` by their outputs (each design keeps its own estimate,
    fed the action actually applied).

    ``operating_point="measured"`` (equal information): the schedule follows the measured
    airspeed and altimeter channels of the observation (:data:`OPERATING_POINT`, which
    ``observations`` must include), through their running mean over the episode, as an
    aircraft's scheduler would; a height reading within :data:`OUT_OF_RANGE_MARGIN` of the
    altimeter's range is free air. ``"told"``: the V and H of the env's reset info, exact (the
    benchmark's first version, kept as a reference). Every design's estimator runs at every step
    (they are stacked into one array computation), so a design the weights move onto has a
    warm estimate. ``plates`` > 1 runs that many independent loops (:class:`BatchedLoop`).
    """

    name = "gain_scheduled_lqg"

    def __init__(
        self,
        schedule: GainSchedule,
        observations: tuple[str, ...] = OUTPUTS,
        operating_point: str = "measured",
        plates: int = 1,
    ) -> None:
        if operating_point not in ("measured", "told"):
            raise ValueError(f"GainScheduledLQG: operating_point must be 'measured' or 'told', got {operating_point!r}")
        self.observations = tuple(observations)
        self.schedule = schedule
        self.operating_point = operating_point
        if operating_point == "measured":
            self._speed, self._height = (self._channel(name) for name in OPERATING_POINT)
        designs = [d for row in schedule.designs for d in row]
        self._rows = [self._channel(OUTPUTS[i]) for i in designs[0].measured]
        self._A = np.stack([d.A for d in designs])
        self._B = np.stack([d.B[:, 0] for d in designs])
        self._C = np.stack([d.C for d in designs])
        self._K = np.stack([d.K[0] for d in designs])
        self._M = np.stack([d.M for d in designs])
        self.plates = plates
        self.state = np.zeros((plates, *self._B.shape))
        self.last_action = np.zeros(plates)
        self._sums, self._count = np.zeros((plates, 2)), np.zeros(plates)
        self._weights = np.full((plates, len(designs)), np.nan)  # nan: not scheduled yet

    def reset_plates(self, plates: np.ndarray, infos: list[dict | None] | None = None) -> None:
        """Start the loops of the ``plates`` (a boolean mask) afresh; ``infos``: the env's reset
        info of each plate (needed when told the operating point)."""
        plates = np.asarray(plates, dtype=bool)
        self.state[plates] = 0.0
        self.last_action[plates] = 0.0
        self._sums[plates], self._count[plates] = 0.0, 0
        self._weights[plates] = np.nan
        if self.operating_point == "told":
            for i in np.nonzero(plates)[0]:
                info = None if infos is None else infos[i]
                if info is None or "reduced_speed" not in info or "height" not in info:
                    raise ValueError("GainScheduledLQG.reset needs the env's reset info (its reduced_speed and height)")
                self._weights[i] = self._weight_vector(float(info["reduced_speed"]), info["height"])

    def _weight_vector(self, reduced_speed: float, height: float | None) -> np.ndarray:
        g = 0.0 if height is None else 1.0 / height
        return self.schedule.weight_matrix(np.array([reduced_speed]), np.array([g]))[0]

    def _estimates(self) -> tuple[np.ndarray, np.ndarray]:
        """``(plates,)`` running means of the measured airspeed, and the inverse heights they
        give (0: a reading at the altimeter's range, free air)."""
        means = self._sums / np.maximum(self._count, 1)[:, None]
        speed, reading = means[:, 0], means[:, 1]
        free = reading >= ALTIMETER_RANGE - OUT_OF_RANGE_MARGIN
        return speed, np.where(free, 0.0, 1.0 / np.where(free, 1.0, reading))

    @property
    def design_weights(self) -> np.ndarray:
        """``(plates, designs)`` the bilinear weights of each plate's designs at the last step
        (designs speed by speed, as :meth:`agents.lqg.GainSchedule.weight_matrix` orders them;
        ``nan`` before a plate is scheduled)."""
        return self._weights.copy()

    def estimated_operating_point(self, plate: int = 0) -> tuple[float, float | None]:
        """The running means of a plate's measured airspeed and height (``None``: free air)."""
        speed, inverse = self._estimates()
        return float(speed[plate]), None if inverse[plate] == 0 else float(1.0 / inverse[plate])

    def commands(self, observations: np.ndarray) -> np.ndarray:
        """``(plates,)`` unclipped commands for ``(plates, observation)`` newest observations, the
        estimates updated first (:meth:`estimate`)."""
        self.estimate(observations)
        return -np.einsum("nd,ndi,di->n", self._weights, self.state, self._K)

    def estimate(self, observations: np.ndarray) -> None:
        """Update each plate's schedule weights and every design's estimate from ``(plates,
        observation)`` newest observations and the actions last applied (:meth:`applied`): the
        step of the loop before its command, for a controller that commands otherwise."""
        o = np.asarray(observations, dtype=float).reshape(self.plates, -1)[:, -len(self.observations) :]
        if self.operating_point == "measured":
            self._sums += o[:, [self._speed, self._height]]
            self._count += 1
            self._weights = self.schedule.weight_matrix(*self._estimates())
        elif np.isnan(self._weights).any():
            raise RuntimeError("GainScheduledLQG: call reset(info) at the episode start")
        # every design's estimator of every plate: (designs, s, s) matrices on (plates, designs, s) states
        prior = (self._A @ self.state[..., None])[..., 0] + self._B * self.last_action[:, None, None]
        innovation = o[:, None, self._rows] - (self._C @ prior[..., None])[..., 0]
        self.state = prior + (self._M @ innovation[..., None])[..., 0]

    def applied(self, actions: np.ndarray) -> None:
        """The actions the plates received (what each filter is fed at the next step)."""
        self.last_action = np.asarray(actions, dtype=float).reshape(self.plates).copy()


class PhasedLQG(BatchedLoop):
    """Two gain-scheduled LQGs in phases: ``recovery`` while the plate moves, ``regulation`` once
    it has settled, from when the measured pitch has stayed within :data:`SETTLED_PITCH` for
    :data:`SETTLED_STEPS` steps until it passes :data:`UNSETTLED_PITCH`. A design that would
    saturate the lagging, rate-limited actuator from a switch-on state (a cheaper moment) may
    still hold a settled plate closer. Both loops' filters run throughout, fed what is applied, so
    the loop switched to has a warm estimate.

    It runs ``plates`` loops at once (:class:`BatchedLoop`; both loops must have that many, on
    the same observations).
    """

    name = "phased_lqg"

    def __init__(self, recovery: GainScheduledLQG, regulation: GainScheduledLQG) -> None:
        if recovery.observations != regulation.observations or recovery.plates != regulation.plates:
            raise ValueError("PhasedLQG: both loops must run as many plates on the same observations")
        if recovery.operating_point != regulation.operating_point:
            raise ValueError("PhasedLQG: both loops must schedule on the same operating point")
        self.recovery, self.regulation = recovery, regulation
        self.observations, self.plates = recovery.observations, recovery.plates
        self.operating_point = recovery.operating_point
        self._theta = self._channel("theta")
        self.settled_steps = np.zeros(self.plates, dtype=int)
        self.regulating = np.zeros(self.plates, dtype=bool)

    def reset_plates(self, plates: np.ndarray, infos: list[dict | None] | None = None) -> None:
        """Start the loops of the ``plates`` (a boolean mask) afresh, in the recovery phase."""
        plates = np.asarray(plates, dtype=bool)
        self.recovery.reset_plates(plates, infos)
        self.regulation.reset_plates(plates, infos)
        self.settled_steps[plates], self.regulating[plates] = 0, False

    def commands(self, observations: np.ndarray) -> np.ndarray:
        """``(plates,)`` unclipped commands of each plate's phase for ``(plates, observation)``
        newest observations (both loops' estimates updated)."""
        recovery, regulation = self.recovery.commands(observations), self.regulation.commands(observations)
        newest = np.asarray(observations, dtype=float).reshape(self.plates, -1)[:, -len(self.observations) :]
        pitch = np.abs(newest[:, self._theta]) * OBSERVATION_SCALES["theta"]  # rad
        self.settled_steps = np.where(pitch < SETTLED_PITCH, self.settled_steps + 1, 0)
        self.regulating = (self.regulating & (pitch <= UNSETTLED_PITCH)) | (self.settled_steps >= SETTLED_STEPS)
        return np.where(self.regulating, regulation, recovery)

    def applied(self, actions: np.ndarray) -> None:
        """The actions the plates received (what both loops' filters are fed at the next step)."""
        self.recovery.applied(actions)
        self.regulation.applied(actions)


class PolicyController(Controller):
    """A trained policy, loaded from the project's safe files (:mod:`agents.policy_file`):
    deterministic, in NumPy, with the observations and frame stack it was trained on (and, for a
    recurrent policy, its LSTM's cells, forgotten at each reset).

    ``tier``: the tier it is about to be run on; a policy trained for another tier is refused
    with :class:`~agents.policy_file.PolicyMismatch` naming the one it was trained for.
    """

    name = "ppo"

    def __init__(self, directory: str | Path | None = None, tier: str | None = None, actor: MLPActor | None = None):
        if (directory is None) == (actor is None):
            raise ValueError("PolicyController takes a policy folder or an actor in memory, one of them")
        self.directory = None if directory is None else Path(directory)
        if actor is None:
            assert self.directory is not None  # exactly one of the two, checked above
            actor = load_policy(self.directory)
        self._use(actor, tier)

    def _use(self, actor: MLPActor, tier: str | None) -> None:
        spec = actor.spec
        if tier is not None and spec.tier != tier:
            where = "" if self.directory is None else f" in {self.directory}"
            raise PolicyMismatch(
                f"the policy{where} was trained on the {spec.tier} tier, not {tier}: evaluate it with --tiers "
                f"{spec.tier}, or train one for {tier} with `python train.py --task {tier}`"
            )
        self.actor = actor
        self.observations = spec.observations
        self.name = spec.controller_name

    @classmethod
    def from_actor(cls, actor: MLPActor) -> PolicyController:
        """A controller of an actor in memory (a model being trained, say)."""
        return cls(actor=actor)

    @property
    def frames(self) -> int:
        return self.actor.spec.history_length

    @property
    def env_arguments(self) -> dict:
        return self.actor.spec.env_arguments()

    def reset(self, info: dict | None = None) -> None:
        self.actor.reset()  # a recurrent policy forgets its cells

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return self.actor(np.asarray(observation, dtype=np.float32).reshape(-1))
