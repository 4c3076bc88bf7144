"""Aggregates over cases and seeds (rliable): reproducible intervals that contain their estimates,
and the vectorised probability of improvement equal to rliable's own (few bootstrap replications:
the properties tested do not depend on their number)."""

import numpy as np
import pytest

from agents.aggregates import aggregate, difference, improvement, performance_profile

REPS = 200


@pytest.fixture(scope="module")
def scores():
    rng = np.random.default_rng(7)
    return {
        "reference": rng.normal(0.60, 0.05, (3, 12)),
        "better": rng.normal(0.70, 0.05, (3, 12)),
        "worse": rng.normal(0.40, 0.05, (6, 12)),
    }


def test_the_vectorised_improvement_is_rliables(scores):
    from rliable import metrics

    for x, y in (("better", "reference"), ("worse", "reference"), ("reference", "reference")):
        assert improvement(scores[x], scores[y]) == pytest.approx(
            metrics.probability_of_improvement(scores[x], scores[y]), abs=1e-12
        )
    tied = np.zeros((3, 4))
    assert improvement(tied, tied) == 0.5 == metrics.probability_of_improvement(tied, tied)


def test_aggregates_rank_and_bound_and_repeat(scores):
    state = np.random.get_state()
    found = aggregate(scores, "reference", REPS)
    assert np.random.get_state()[1].tolist() == state[1].tolist()  # the global generator is left as it was
    assert found == aggregate(scores, "reference", REPS)  # same scores, same intervals, bit for bit
    for agg in found.values():
        for interval in (agg.iqm, agg.mean, agg.median):
            assert interval.low <= interval.value <= interval.high
    assert found["worse"].iqm.high < found["reference"].iqm.low < found["reference"].iqm.high < found["better"].iqm.low
    assert found["better"].probability_of_improvement.low > 0.5 > found["worse"].probability_of_improvement.high
    assert found["reference"].probability_of_improvement is None
    assert (found["worse"].runs, found["worse"].cases) == (6, 12)


def test_a_controllers_intervals_do_not_move_when_others_are_evaluated_beside_it(scores):
    alone = aggregate({"better": scores["better"]}, reps=REPS)["better"]
    beside = aggregate({"worse": scores["worse"], "reference": scores["reference"], "better": scores["better"]},
                       reps=REPS)["better"]  # fmt: skip
    assert (alone.iqm, alone.mean, alone.median) == (beside.iqm, beside.mean, beside.median)
    thresholds = np.linspace(0.0, 1.0, 11)
    profile = performance_profile({"better": scores["better"]}, thresholds, REPS)["better"]
    np.testing.assert_array_equal(profile, performance_profile(scores, thresholds, REPS)["better"])


def test_the_iqm_leaves_out_the_outer_quarters():
    matrix = np.array([[0.0, 1.0, 1.0, 100.0]])  # one outlier each way
    assert aggregate({"x": matrix}, reps=REPS)["x"].iqm.value == pytest.approx(1.0)


def test_the_difference_interval_excludes_zero_only_for_a_real_gap(scores):
    gap = difference(scores["better"], scores["reference"], REPS)
    assert gap.low > 0 and gap.value == pytest.approx(
        aggregate({"b": scores["better"]}, reps=REPS)["b"].iqm.value
        - aggregate({"r": scores["reference"]}, reps=REPS)["r"].iqm.value
    )
    same = difference(scores["reference"], scores["reference"], REPS)
    assert same.low <= 0 <= same.high


def test_performance_profiles_fall_from_one_to_zero(scores):
    thresholds = np.linspace(0.0, 1.0, 11)
    profiles = performance_profile(scores, thresholds, REPS)
    for name, (profile, low, high) in profiles.items():
        assert profile[0] == 1.0 and profile[-1] == 0.0 and np.all(np.diff(profile) <= 0), name
        assert np.all(low <= profile + 1e-12) and np.all(profile <= high + 1e-12)


def test_a_non_finite_score_is_refused():
    with pytest.raises(ValueError, match="finite"):
        aggregate({"x": np.array([[0.5, np.nan]])}, reps=REPS)
