"""The episode scores: recovery, regulation and effort, and the normalised score's properties."""

import math

import numpy as np
import pytest

from agents.scores import (
    COST_FLOOR,
    FAILURE_COST,
    SUCCESS_OFFSET,
    EpisodeRun,
    EpisodeScore,
    normalised_score,
    phase_score,
    score_episode,
)

STEPS, PERIOD = 3000, 2 * np.pi / 0.4


def _run(theta: np.ndarray, termination: str | None = None, moment=0.05, n: int = 20) -> EpisodeRun:
    steps = len(theta) - 1
    return EpisodeRun(
        theta=theta,
        h=0.5 * theta,
        clearance=np.full(steps + 1, np.inf),
        moment=np.broadcast_to(np.asarray(moment, dtype=float), (steps,)).copy(),
        command=np.r_[np.ones(steps // 10), np.zeros(steps - steps // 10)],
        rate_limited=np.r_[np.ones(steps // 4, dtype=bool), np.zeros(steps - steps // 4, dtype=bool)],
        rewards=np.full(steps, 0.5),
        termination=termination,
        start="lco",
        period=None,
        n_elements=n,
        max_control_moment=0.1,
    )


def _decay(offset: float = 0.0, rate: float = 0.02, amplitude: float = 0.2) -> np.ndarray:
    s = np.arange(STEPS + 1) * 0.1
    return offset + amplitude * np.exp(-rate * s) * np.sin(0.4 * s)


def test_recovery_regulation_and_effort_of_a_synthetic_decay():
    score = score_episode(_run(_decay()), STEPS, PERIOD)
    # |theta| < 0.01 for good once 0.2 exp(-0.02 s) < 0.01: s > 149.8, within a quarter period of samples
    assert 149.8 - PERIOD / 4 < score.recovery.cycles_to_suppress * PERIOD < 149.9
    assert score.recovery.cycles_to_settle == score.recovery.cycles_to_suppress
    assert 0.18 < score.recovery.peak_pitch < 0.2 and score.recovery.min_clearance is None  # the first peak
    # the last half (s > 150) holds below 0.01 rad: the regulation window sees only that
    assert score.regulation.rms_pitch < 0.004 and abs(score.regulation.pitch_offset) < 1e-3
    assert score.effort.rms_moment == pytest.approx(0.05) and score.effort.saturation == pytest.approx(0.1)
    assert score.effort.rate_limited == pytest.approx(0.25) and score.success


def test_the_regulation_cost_splits_into_pitch_plunge_and_effort_over_the_same_window():
    steps = 2000
    theta = _decay(rate=0.002)[: steps + 1]
    moment = 0.08 * np.cos(0.3 * np.arange(steps))
    regulation = score_episode(_run(theta, moment=moment), steps, PERIOD).regulation
    # each term from the histories, over the window's steps (the state after each step)
    states, moments = theta[steps // 2 + 1 :], moment[steps // 2 :]
    pitch = np.mean((states / 0.1) ** 2)
    plunge = 0.5 * np.mean((0.5 * states / 0.05) ** 2)  # _run's plunge is half the pitch
    effort = 0.1 * np.mean((moments / 0.1) ** 2)
    assert regulation.pitch_cost == pytest.approx(pitch, rel=1e-9)
    assert regulation.plunge_cost == pytest.approx(plunge, rel=1e-9)
    assert regulation.effort_cost == pytest.approx(effort, rel=1e-6)


def test_a_static_offset_is_kept_apart_and_fails_success():
    score = score_episode(_run(_decay(offset=0.03)), STEPS, PERIOD)
    assert score.regulation.pitch_offset == pytest.approx(0.03, abs=5e-4) and score.regulation.pitch_oscillation < 0.01
    assert score.recovery.cycles_to_settle is not None and score.recovery.cycles_to_suppress is None
    assert not score.success
    just_below = score_episode(_run(_decay(offset=0.8 * SUCCESS_OFFSET)), STEPS, PERIOD)
    assert just_below.success


def test_an_early_end_is_charged_as_the_pitch_limit_for_the_rest_of_the_window():
    theta = np.linspace(0.0, 0.3, 101)  # the plate reached the ground after 100 steps
    score = score_episode(_run(theta, termination="ground"), 2000, 15.0)
    assert score.recovery.ground_strike and score.terminated and not score.success
    assert score.recovery.cycles_to_suppress is None
    assert score.regulation.cost == FAILURE_COST and score.recovery.cost > 0.9 * FAILURE_COST


def test_ending_early_never_pays():
    """The same motion, once ended by the ground and once kept at its last state: the end costs more."""
    theta = 0.25 * np.sin(0.4 * np.arange(401) * 0.1)
    ended = score_episode(_run(theta, termination="ground"), 2000, 15.0)
    held = score_episode(_run(np.r_[theta, np.full(1600, theta[-1])]), 2000, 15.0)
    assert ended.recovery.cost > held.recovery.cost and ended.regulation.cost > held.regulation.cost


def test_the_phase_score_is_logarithmic_in_the_residual_cost():
    """Halving a residual motion (quartering its cost) raises the score by the same amount at any
    level well above the floor: disturbance rejection counts however small the motion is."""
    open_loop = 3.0
    steps = [phase_score(j / 4, open_loop) - phase_score(j, open_loop) for j in (1e-1, 1e-2)]
    assert steps[0] == pytest.approx(steps[1], rel=0.02)
    assert steps[0] == pytest.approx(math.log(4) / math.log((open_loop + COST_FLOOR) / COST_FLOOR), rel=0.01)
    assert phase_score(open_loop, open_loop) == 0 and phase_score(0.0, open_loop) == pytest.approx(1.0)
    assert phase_score(2 * open_loop, open_loop) < 0  # worse than doing nothing


def test_the_normalised_score_sees_the_regulation_window():
    """Two runs with the same recovery, one with ten times the residual pitch in the last half:
    the normalised score tells them apart by a tenth of the range, where the return cannot."""
    s = np.arange(2001) * 0.1
    calm = 0.2 * np.exp(-0.05 * s) * np.sin(0.4 * s) + 0.0005 * np.sin(1.3 * s)
    rough = 0.2 * np.exp(-0.05 * s) * np.sin(0.4 * s) + 0.005 * np.sin(1.3 * s)
    open_loop = score_episode(_run(0.2 * np.sin(0.4 * s), moment=0.0), 2000, 15.7)
    moment = 0.05 * np.exp(-0.05 * s[1:])  # the same effort for both
    a, b = (score_episode(_run(x, moment=moment), 2000, 15.7) for x in (calm, rough))
    assert normalised_score(a, open_loop) - normalised_score(b, open_loop) > 0.1


def test_scores_go_to_json_and_back():
    import json

    score = score_episode(_run(_decay()), STEPS, PERIOD)
    again = EpisodeScore.from_dict(json.loads(json.dumps(score.to_dict())))
    assert again == score
    run = _run(_decay())
    assert EpisodeRun.from_dict(json.loads(json.dumps(run.to_dict()))).theta.tolist() == run.theta.tolist()


def test_a_window_longer_than_the_run_is_refused():
    with pytest.raises(ValueError, match="more than the window"):
        score_episode(_run(_decay()), 100, PERIOD)
