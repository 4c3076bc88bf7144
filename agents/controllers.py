"""Controllers with one interface: ``reset()`` at an episode start, ``predict(obs) -> action``.

Every controller sees what the environment shows (the scaled observation of
``PlateFlutterGroundEnv``, default observation set) and returns an action in [-1, 1].
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.linalg import solve_discrete_are

from agents.linear_model import LinearModel

__all__ = ["Controller", "OpenLoop", "VelocityFeedback", "LQG", "PPOController"]


class Controller:
    """Base class: stateless unless a subclass keeps an estimate between steps."""

    name = "controller"

    def reset(self) -> None:
        """Forget the previous episode."""

    def predict(self, observation: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class OpenLoop(Controller):
    """No control moment."""

    name = "open_loop"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        return np.zeros(1, dtype=np.float32)


@dataclass
class VelocityFeedback(Controller):
    """``a = -(pitch_gain theta' + plunge_gain h')`` on the scaled rates, clipped to [-1, 1].

    A moment opposing the pitch rate adds the damping that flutter removes; the plunge term
    adds a coupling through the centre-of-mass offset.
    """

    pitch_gain: float = 2.0
    plunge_gain: float = 0.0
    name: str = "velocity_feedback"

    def predict(self, observation: np.ndarray) -> np.ndarray:
        obs = np.asarray(observation, dtype=float).reshape(-1)
        action = -(self.pitch_gain * obs[3] + self.plunge_gain * obs[1])
        return np.array([np.clip(action, -1.0, 1.0)], dtype=np.float32)


class LQG(Controller):
    """LQG: an LQR on an identified linear model with a steady-state Kalman filter for its states.

    The cost per step is ``y' Q y + r u^2`` with ``Q`` weighting the scaled pitch and plunge like
    the environment's reward; the filter treats the model's error as process noise of size
    ``process_noise`` and the observation as exact up to ``measurement_noise``.
    """

    name = "lqg"

    def __init__(
        self,
        model: LinearModel,
        pitch_weight: float = 6.25,
        plunge_weight: float = 2.0,
        control_weight: float = 0.1,
        process_noise: float = 1e-4,
        measurement_noise: float = 1e-6,
    ) -> None:
        a, b, c = model.A, model.B, model.C
        q_y = np.diag([plunge_weight, 0.0, pitch_weight, 0.0])
        q = c.T @ q_y @ c
        p = solve_discrete_are(a, b, q, np.array([[control_weight]]))
        self.gain = np.linalg.solve(control_weight + b.T @ p @ b, b.T @ p @ a)
        n = a.shape[0]
        s = solve_discrete_are(a.T, c.T, process_noise * np.eye(n), measurement_noise * np.eye(c.shape[0]))
        self.observer = s @ c.T @ np.linalg.inv(c @ s @ c.T + measurement_noise * np.eye(c.shape[0]))
        self.model = model
        self.reset()

    def reset(self) -> None:
        self.state = np.zeros(self.model.A.shape[0])
        self.last_action = 0.0

    def predict(self, observation: np.ndarray) -> np.ndarray:
        y = np.asarray(observation, dtype=float).reshape(-1)[:4]
        a, b, c = self.model.A, self.model.B, self.model.C
        prior = a @ self.state + b[:, 0] * self.last_action
        self.state = prior + self.observer @ (y - c @ prior)
        action = float(np.clip(-(self.gain @ self.state)[0], -1.0, 1.0))
        self.last_action = action
        return np.array([action], dtype=np.float32)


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
        return controller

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
