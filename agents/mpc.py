"""Model predictive control within the actuator's limits, on the gain schedule's designs.

The LQG designs of :mod:`agents.lqg` leave the actuator's rate limit out, and where it is tight
(the hard tier's 0.03 per semichord: a full command takes more than 3 semichords to build up)
their commands run into it from most switch-on states and the loop loses the motion. A model
predictive controller plans the commands over a horizon on the same augmented plant, within the
limits: ``|c| <= 1`` (the action's range) and, for a lagged actuator,
``|c - m| <= rate_limit * time_constant / max_control_moment`` between the command that reaches
the lag and the lag's moment ``m``. The lag's rate is ``(c - m) / time_constant``, so a plan
within that bound never meets the rate limit, and the linear model it plans on stays exact
while the limit is at its full use.

Each step solves a quadratic program (OSQP) from each scheduled design's Kalman estimate: the
design's cost ``z' Q z + control_weight c^2`` over the horizon, with the LQR's cost-to-go at its
end, so that where no limit binds the first command is the LQR's (``tests/test_mpc.py``).
Commands are held over blocks of steps (move blocking) to keep the program small; the designs'
commands are blended by the schedule's weights, as :class:`~agents.controllers.GainScheduledLQG`
blends its designs' (whose estimators these are, fed the actions this controller applied).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from agents.controllers import GainScheduledLQG
from agents.linear_model import OUTPUTS
from agents.lqg import GainSchedule, LQGDesign
from flutter_env.envs.actuation import Actuator
from flutter_env.envs.checks import is_real
from flutter_env.envs.config import EnvConfig

__all__ = ["MPCSettings", "MPCDesign", "GainScheduledMPC", "PlanningError"]

# OSQP's statuses whose solution is used: solved, and solved to a looser tolerance (its first
# command is still within the limits to that tolerance).
USABLE_STATUSES = ("solved", "solved inaccurate")
# OSQP's default initial step size, set again before every solve
INITIAL_RHO = 0.1


@dataclass(frozen=True)
class MPCSettings:
    """How far and how finely the controller plans.

    Parameters
    ----------
    horizon
        Steps planned ahead. 150 steps (15 semichords at 20 elements) is a little under a flutter
        cycle near the ground (about 170 steps): long enough to plan the recovery over a cycle,
        while a longer plan trusts the linear model further into a large motion.
    block
        Steps each planned command is held (move blocking): 5 steps (half a semichord, a seventh of
        the time the hard tier's actuator takes to build up a full command) keeps the program at
        30 commands for the horizon.
    tolerance
        OSQP's absolute and relative tolerance: 1e-6 of full command, far below the sensors' noise.
    iterations
        OSQP's iteration limit; a program it does not solve within it is an error
        (:class:`PlanningError`), never a command.
    """

    horizon: int = 150
    block: int = 5
    tolerance: float = 1e-6
    iterations: int = 4000

    def __post_init__(self) -> None:
        for name in ("horizon", "block", "iterations"):
            value = getattr(self, name)
            if not (isinstance(value, int) and not isinstance(value, bool) and value >= 1):
                raise ValueError(f"MPCSettings.{name} must be a positive integer, got {value!r}")
        if self.block > self.horizon:
            raise ValueError(f"MPCSettings.block ({self.block}) must not exceed the horizon ({self.horizon})")
        if not (is_real(self.tolerance) and math.isfinite(self.tolerance) and self.tolerance > 0):
            raise ValueError(f"MPCSettings.tolerance must be positive and finite, got {self.tolerance!r}")


class PlanningError(RuntimeError):
    """OSQP found no usable plan (its status is in the message)."""


class MPCDesign:
    """The quadratic program of one design, condensed onto the planned commands.

    With ``U`` the ``(blocks,)`` commands and ``z`` the design's ``(states,)`` estimate, the
    cost is ``U' H U + 2 z' F' U`` (plus terms without ``U``) and the rate bounds are
    ``|R U - E z| <= rate`` (one row per block whose command reaches the lag within the horizon).

    Parameters
    ----------
    design
        An LQG design (:func:`agents.lqg.design_lqg`): its plant, state weight ``Q`` and
        ``control_weight`` are planned on.
    actuator
        The actuator the design models (its rate limit bounds the plan).
    settings
        Horizon, blocking and the solver's settings.
    max_control_moment
        The moment coefficient of a full command, which the rate limit is expressed against.
    """

    def __init__(self, design: LQGDesign, actuator: Actuator, settings: MPCSettings, max_control_moment: float) -> None:
        from scipy.linalg import solve_discrete_are

        if actuator.rate_limit is not None and actuator.time_constant == 0:
            raise ValueError(
                "MPCDesign plans within the rate limit of a lagged actuator; this actuator has a rate limit and no lag "
                "(time_constant = 0): give it a lag or no rate limit"
            )
        a, b, r = design.A, design.B, design.control_weight
        terminal = solve_discrete_are(a, b, design.Q, np.array([[r]]))
        blocks = -(-settings.horizon // settings.block)
        # z_k = phi_k z_0 + gamma_k U, k = 0 ... horizon
        phi, gamma = [np.eye(len(a))], [np.zeros((len(a), blocks))]
        hessian, cross = np.zeros((blocks, blocks)), np.zeros((blocks, len(a)))
        for k in range(settings.horizon):
            step_gamma = a @ gamma[-1]
            step_gamma[:, k // settings.block] += b[:, 0]
            phi.append(a @ phi[-1])
            gamma.append(step_gamma)
            weight = terminal if k == settings.horizon - 1 else design.Q
            hessian += step_gamma.T @ weight @ step_gamma
            hessian[k // settings.block, k // settings.block] += r
            cross += step_gamma.T @ weight @ phi[-1]
        rows, states = [], []
        if actuator.rate_limit is not None:
            # the lag's moment follows the model's states (augmented_plant); block j's command
            # reaches the lag `delay` steps after it is issued
            moment = design.model_states
            for j in range(blocks):
                k = j * settings.block + actuator.delay
                if k > settings.horizon:
                    break
                row = -gamma[k][moment].copy()
                row[j] += 1.0
                rows.append(row)
                states.append(phi[k][moment])
        self.blocks, self.cross, self._settings = blocks, cross, settings
        limit = 0.0 if actuator.rate_limit is None else actuator.rate_limit
        self.rate = limit * actuator.time_constant / max_control_moment
        self.rate_states = np.array(states).reshape(len(states), len(a))
        constraints = np.vstack([np.eye(blocks), np.array(rows).reshape(len(rows), blocks)])
        self._constraints = len(constraints)
        self._program = (2.0 * hessian, constraints)
        self._solver: Any = None  # made at the first plan: OSQP's solver cannot be pickled to a worker

    def __getstate__(self) -> dict:
        return {**self.__dict__, "_solver": None}

    def _setup(self) -> Any:
        """OSQP's solver of the program."""
        import osqp
        import scipy.sparse as sparse

        hessian, constraints = self._program
        solver = osqp.OSQP()
        # rho adapted every 25 iterations: OSQP's default interval is timed by the clock, which
        # would make the commands depend on the machine's load
        solver.setup(
            P=sparse.csc_matrix(np.triu(hessian)), q=np.zeros(self.blocks), A=sparse.csc_matrix(constraints),
            l=-np.ones(len(constraints)), u=np.ones(len(constraints)), verbose=False, warm_starting=True,
            polishing=False, eps_abs=self._settings.tolerance, eps_rel=self._settings.tolerance,
            max_iter=self._settings.iterations, adaptive_rho_interval=25, rho=INITIAL_RHO,
        )  # fmt: skip
        return solver

    def plan(
        self, state: np.ndarray, start: tuple[np.ndarray, np.ndarray] | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """The planned ``(blocks,)`` commands from the ``(states,)`` estimate ``state``, and the
        program's ``(constraints,)`` dual solution; ``start``: a primal and dual solution to
        start from (a plan of the step before), or ``None`` to start from zero."""
        if self._solver is None:
            self._solver = self._setup()
        solver = self._solver
        moment = self.rate_states @ state
        lower = np.concatenate([-np.ones(self.blocks), moment - self.rate])
        upper = np.concatenate([np.ones(self.blocks), moment + self.rate])
        solver.update(q=2.0 * self.cross @ state, l=lower, u=upper)
        # each solve from the same rho: the value adapted in the last solve (another plate's or
        # episode's) would make this plan depend on it
        solver.update_settings(rho=INITIAL_RHO)
        primal, dual = start or (np.zeros(self.blocks), np.zeros(self._constraints))
        solver.warm_start(x=primal, y=dual)
        result = solver.solve(raise_error=False)
        status = result.info.status
        if status not in USABLE_STATUSES or not np.all(np.isfinite(result.x)):
            raise PlanningError(f"MPC: OSQP found no usable plan (status {status!r})")
        return np.asarray(result.x), np.asarray(result.y)


class GainScheduledMPC(GainScheduledLQG):
    """Model predictive control on each design of a gain schedule, blended as the
    gain-scheduled LQG blends its designs, on their Kalman estimates (:mod:`agents.mpc`).

    ``schedule``: designs whose cost is planned on (the phased loop's, of the score's control
    weight: the limits, not a control weight, keep this plan within the actuator's reach);
    ``actuator``: the actuator they model; ``settings``: the horizon, blocking and solver
    (:class:`MPCSettings`); ``max_control_moment``: the moment coefficient of a full command
    (the env's default). ``observations`` and ``plates`` are the gain-scheduled LQG's.
    Each plate and design starts its plan from its own plan of the step before (zero at a
    reset), so that a plate's commands do not depend on the other plates or episodes.
    """

    name = "gain_scheduled_mpc"

    def __init__(
        self,
        schedule: GainSchedule,
        actuator: Actuator,
        observations: tuple[str, ...] = OUTPUTS,
        settings: MPCSettings | None = None,
        max_control_moment: float = EnvConfig.max_control_moment,
        plates: int = 1,
    ) -> None:
        super().__init__(schedule, observations, "measured", plates)
        self.settings = settings or MPCSettings()
        self.programs = [
            MPCDesign(design, actuator, self.settings, max_control_moment) for row in schedule.designs for design in row
        ]
        self._starts: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def reset_plates(self, plates: np.ndarray, infos: list[dict | None] | None = None) -> None:
        super().reset_plates(plates, infos)
        for plate in np.flatnonzero(np.asarray(plates, dtype=bool)):
            for design in range(len(self.programs)):
                self._starts.pop((int(plate), design), None)

    def commands(self, observations: np.ndarray) -> np.ndarray:
        self.estimate(observations)
        weights = self.design_weights
        commands = np.zeros(self.plates)
        for plate in range(self.plates):
            for design in np.flatnonzero(weights[plate] > 0):
                key = (plate, int(design))
                plan = self.programs[design].plan(self.state[plate, design], self._starts.get(key))
                self._starts[key] = plan
                commands[plate] += weights[plate, design] * plan[0][0]
        return commands
