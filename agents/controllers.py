"""Controllers with one interface: ``reset(info)`` at an episode start, ``predict(obs) -> action``.

Every controller sees what the environment shows: the scaled observation of
``PlateFlutterGroundEnv`` (its ``observations`` names, newest frame last when stacked) and, at a
reset, the env's ``info`` (the operating point a scheduled controller reads). It returns an action
in [-1, 1].
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from agents.config import TrainConfig
from agents.linear_model import OUTPUTS
from agents.lqg import GainSchedule, LQGDesign

__all__ = ["Controller", "OpenLoop", "VelocityFeedback", "LQG", "GainScheduledLQG", "PPOController"]


class Controller:
    """Base class: stateless unless a subclass keeps an estimate between steps.

    ``observations`` names the env's observed quantities (default: the four states).
    """

    name = "controller"
    observations: tuple[str, ...] = OUTPUTS

    @property
    def env_arguments(self) -> dict:
        """What the controller asks of the env beyond its tier (a PPO policy's stacked history)."""
        return {}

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


class GainScheduledLQG(Controller):
    """LQG designs over a grid of operating points (:class:`agents.lqg.GainSchedule`): at each
    reset the designs around the V and H of the env's ``info`` are blended with bilinear weights
    (each keeps its own estimate, fed the action actually applied)."""

    name = "gain_scheduled_lqg"

    def __init__(self, schedule: GainSchedule, observations: tuple[str, ...] = OUTPUTS) -> None:
        self.observations = tuple(observations)
        self.schedule = schedule
        self._blend: list[tuple[float, LQG]] = []
        self.last_action = 0.0

    def reset(self, info: dict | None = None) -> None:
        if info is None or "reduced_speed" not in info or "height" not in info:
            raise ValueError("GainScheduledLQG.reset needs the env's reset info (its reduced_speed and height)")
        weights = self.schedule.weights(float(info["reduced_speed"]), info["height"])
        self._blend = [(w, LQG(self.schedule.designs[i][j], self.observations)) for (i, j), w in weights.items()]
        self.last_action = 0.0

    def predict(self, observation: np.ndarray) -> np.ndarray:
        if not self._blend:
            raise RuntimeError("GainScheduledLQG: call reset(info) at the episode start")
        command = sum(w * lqg.estimate(observation, self.last_action) for w, lqg in self._blend)
        self.last_action = float(np.clip(command, -1.0, 1.0))
        return np.array([self.last_action], dtype=np.float32)


class PPOController(Controller):
    """A trained Stable-Baselines3 PPO policy with its observation normalisation (deterministic)."""

    name = "ppo"

    def __init__(self, directory: str | Path) -> None:
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import VecNormalize

        directory = Path(directory)
        self.directory = directory
        model_file = directory / "model.zip"
        if not model_file.exists():
            raise FileNotFoundError(f"PPOController: no trained policy at {model_file}; run train.py first")
        self.model = PPO.load(model_file, device="cpu")
        config = directory / "config.json"
        self.frames = TrainConfig.load(config).history_length if config.exists() else 1
        self.normalize = None
        stats = directory / "vecnormalize.pkl"
        if stats.exists():
            with stats.open("rb") as handle:
                self.normalize = pickle.load(handle)
            if not isinstance(self.normalize, VecNormalize):
                raise TypeError(
                    f"PPOController: {stats} holds a {type(self.normalize).__name__}, not SB3's VecNormalize"
                )
            self.normalize.training = False  # evaluation: the statistics stay as trained

    @classmethod
    def live(cls, model, normalize) -> PPOController:
        """A controller of a model being trained, with its training env's normalisation (``None``: none)."""
        controller = cls.__new__(cls)
        controller.directory, controller.model, controller.normalize = None, model, normalize
        controller.frames = 1
        return controller

    @property
    def env_arguments(self) -> dict:
        return {"history_length": self.frames} if self.frames > 1 else {}

    @property
    def observation_shape(self) -> tuple[int, ...]:
        return tuple(self.model.observation_space.shape)

    def __getstate__(self) -> dict:
        # SB3's unpickled VecNormalize cannot be pickled again: travel as the folder, load on arrival
        return {"directory": self.directory}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["directory"])

    def predict(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if self.normalize is not None:
            obs = self.normalize.normalize_obs(obs)
        action, _ = self.model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)
        return np.clip(np.asarray(action, dtype=np.float32).reshape(1), -1.0, 1.0)
