"""The gust's channel of the identified models, the Dryden shaping filter and the gust-aware LQG,
and the phased loop."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.signal import lfilter, ss2tf

from agents.baselines import SCHEDULE_LENGTH, SCHEDULE_WEIGHTS, tier_channels, tier_schedule
from agents.controllers import SETTLED_PITCH, SETTLED_STEPS, UNSETTLED_PITCH, GainScheduledLQG, PhasedLQG
from agents.headroom import RedesignedLQG
from agents.linear_model import OUTPUTS, identify
from agents.lqg import design_lqg, dryden_filter
from flutter_env import Flow, InitialState, Simulation
from flutter_env.envs.observer import OBSERVATION_SCALES
from flutter_env.envs.tiers import TIERS
from flutter_env.params import OneMinusCosineGust, Turbulence

N_ELEMENTS = 20
STEP = 2.0 / N_ELEMENTS  # semichords per step


@pytest.mark.slow  # three UVLM runs near the ground and in free air: 5 s
@pytest.mark.parametrize("height", [None, 0.5])
def test_the_gust_channel_predicts_the_response_to_another_gust(height):
    """Identified from a half-chord gust pulse, the channel predicts the UVLM's response to a
    1 - cos gust four times as long (another shape, its front GUST_PREVIEW ahead of the plate)."""
    from agents.linear_model import GUST_PREVIEW

    model = identify(2.2, height, length=SCHEDULE_LENGTH, gust=True)
    steps, gradient = 300, 1.0
    gust = OneMinusCosineGust(angle=1e-3, gradient_length=gradient, start=2.0 * GUST_PREVIEW)
    sim = Simulation(None, Flow(reduced_speed=2.2, height=height, n_elements=N_ELEMENTS,
                                initial=InitialState(theta=0.0), gust=gust))  # fmt: skip
    scales = np.array([OBSERVATION_SCALES[name] for name in OUTPUTS])
    measured, predicted, x = [], [], np.zeros(model.A.shape[0])
    for k in range(steps):
        sim.step(0.0)
        measured.append(np.array(sim.state) / scales / 1e-3)
        behind = (k + 0.5) * STEP / 2.0  # chords of the gust past the reference point, mid-step
        w = 0.5 * (1.0 - math.cos(math.pi * behind / gradient)) if behind <= 2.0 * gradient else 0.0
        x = model.A @ x + model.gust_input[:, 0] * w
        predicted.append(model.C @ x)
    measured, predicted = np.array(measured), np.array(predicted)
    error = np.sqrt(np.mean((predicted - measured) ** 2, axis=0) / np.mean(measured**2, axis=0))
    assert np.all(error < 0.05), error


def test_the_dryden_filter_has_the_dryden_spectrum_and_the_turbulence_intensity():
    turbulence = Turbulence(intensity=0.02, scale_length=4.0)
    a, b, c = dryden_filter(turbulence, STEP)
    scale = 2.0 * turbulence.scale_length  # semichords
    for omega in (0.01, 0.05, 0.2, 1.0):  # rad per semichord, well below Nyquist (31)
        response = c @ np.linalg.solve(np.exp(1j * omega * STEP) * np.eye(2) - a, b)
        one_sided = 2.0 * STEP / (2.0 * math.pi) * abs(response.item()) ** 2
        u = scale * omega
        dryden = turbulence.intensity**2 * scale / math.pi * (1 + 3 * u**2) / (1 + u**2) ** 2
        assert one_sided == pytest.approx(dryden, rel=0.03), omega
    # its output over a long draw has the turbulence's RMS
    numerator, denominator = ss2tf(a, b, c, np.zeros((1, 1)))
    w = lfilter(numerator[0], denominator, np.random.default_rng(0).normal(size=200_000))
    assert np.std(w) == pytest.approx(turbulence.intensity, rel=0.05)


def test_a_gust_aware_design_keeps_the_feedback_and_adds_feedforward_on_the_estimated_gust():
    """Separation: the gust cannot be moved by the moment and costs nothing itself, so the
    regulator's gains on the plant's states are the design's without it; its gains on the gust's
    states are the feedforward, and the filter estimates those states from the plate's motion."""
    settings = TIERS["disturbed"].settings
    _, measured = tier_channels("disturbed")
    model = identify(2.2, None, length=SCHEDULE_LENGTH, gust=True)
    arguments = (settings["actuator"], settings["sensors"], measured, SCHEDULE_WEIGHTS)
    plain, aware = design_lqg(model, *arguments), design_lqg(model, *arguments, turbulence=settings["gust"])
    size = plain.A.shape[0]
    assert aware.A.shape[0] == size + 2  # the Dryden filter's two states
    np.testing.assert_allclose(aware.K[:, :size], plain.K, rtol=1e-6, atol=1e-9)
    assert np.linalg.norm(aware.K[:, size:]) > 0.01 * np.linalg.norm(plain.K)
    assert np.linalg.norm(aware.M[size:]) > 0
    with pytest.raises(ValueError, match="gust channel"):
        design_lqg(replace(model, gust_input=None), *arguments, turbulence=settings["gust"])
    with pytest.raises(ValueError, match="no turbulence"):
        tier_schedule("realistic", gust_aware=True)


def test_the_phased_loop_regulates_once_settled_and_returns_on_a_large_pitch(monkeypatch, rng):
    from agents import baselines

    # the tier's grid cut to four points (the full one takes seconds per schedule)
    monkeypatch.setattr(baselines, "schedule_speeds", lambda tier: (2.1, 2.3))
    monkeypatch.setattr(baselines, "SCHEDULE_HEIGHTS", (None, 0.5))
    observations, _ = tier_channels("realistic")
    regulation = RedesignedLQG("realistic", observations, control_weight=0.1)
    reference = tier_schedule("realistic")
    phased = PhasedLQG(GainScheduledLQG(reference, observations), regulation)
    twins = GainScheduledLQG(reference, observations), GainScheduledLQG(regulation.schedule, observations)
    scale = OBSERVATION_SCALES["theta"]
    quiet, regulating, switches = 0, False, 0
    for step in range(600):
        # settled at first, a pitch beyond the escape threshold at step 300
        pitch = 1.2 * UNSETTLED_PITCH if step == 300 else rng.normal(0.0, 0.2 * SETTLED_PITCH)
        obs = np.array([rng.normal(0.0, 0.01), pitch / scale, rng.normal(0.0, 0.05), 2.2, 0.7], dtype=np.float32)
        commands = [twin.commands(obs)[0] for twin in twins]
        action = phased.predict(obs)[0]
        for twin in twins:
            twin.applied(np.array([action]))
        quiet = quiet + 1 if abs(pitch) < SETTLED_PITCH else 0
        if regulating and abs(pitch) > UNSETTLED_PITCH:
            regulating = False
        elif quiet >= SETTLED_STEPS:
            regulating, switches = True, switches + (not regulating)
        assert action == pytest.approx(np.clip(commands[regulating], -1.0, 1.0), abs=1e-6), step
    assert switches == 2 and phased.regulating[0]
    # the two loops differ, so the comparison above tells which one acted
    gains = [np.ravel([d.K for row in schedule.designs for d in row]) for schedule in (reference, regulation.schedule)]
    assert not np.allclose(*gains)
    with pytest.raises(ValueError, match="as many plates"):
        PhasedLQG(GainScheduledLQG(reference, observations, plates=2), regulation)
