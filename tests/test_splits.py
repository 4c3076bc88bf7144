"""The fixed splits: no training draw can produce a validation or test case, and the test split
has what it promises."""

import itertools

import pytest

from agents.splits import SPLITS, TEST, VALIDATION, Case, can_be_drawn, split_cases
from flutter_env import Plate
from flutter_env.envs.tiers import TIERS, make_tier


def _all_cases():
    return [(split, tier, case) for split, tiers in SPLITS.items() for tier, cases in tiers.items() for case in cases]


@pytest.mark.parametrize("tier", list(TIERS))
def test_no_training_draw_produces_a_validation_or_test_case(tier):
    """Draw the training env's resets and compare: no (V, H) of a case with the Table 1 plate and
    the tier's own hardware and air is ever drawn, and the predicate (which enumerates every
    draw of the envelope) agrees."""
    env = make_tier(tier, **{**TIERS[tier].envelope, "start": "disturbance"})
    draws = {(info["reduced_speed"], info["height"]) for info in (env.reset(seed=s)[1] for s in range(200))}
    for split in SPLITS:
        for case in split_cases(split, tier):
            assert not can_be_drawn(case, tier), case
            ordinary = case.plate == Plate() and case.hardware.nominal and case.turbulence is None
            if ordinary:
                assert (case.reduced_speed, case.height) not in draws, case
    # and the predicate is not always false: a draw of the envelope is recognised as one
    v, h = next(iter(draws))
    assert can_be_drawn(Case("drawn", "envelope", v, h, (0,)), tier)


@pytest.mark.parametrize("tier", list(TIERS))
def test_the_test_split_has_thirty_cases_outside_cases_plates_and_hardware(tier):
    cases = TEST[tier]
    fluttering = [c for c in cases if c.category != "no_flutter"]
    assert len(fluttering) >= 30
    outside = [c for c in cases if c.category == "outside"]
    assert 0.15 <= len(outside) / len(fluttering) <= 0.25  # about a fifth
    assert len({c.plate for c in cases if c.plate != Plate()}) >= 3
    hardware = [c.hardware for c in cases if not c.hardware.nominal]
    assert any(h.extra_delay == 3 for h in hardware)
    if tier != "ideal":  # the ideal tier's actuator has no rate limit or lag, its sensors no noise
        assert {h.rate_limit_factor for h in hardware} >= {0.7} and {h.time_constant_factor for h in hardware} >= {2.0}
        assert {h.noise_factor for h in hardware} >= {3.0}
    if tier == "disturbed":
        assert max(c.turbulence or 0.0 for c in cases) == pytest.approx(0.03)
    envelope = TIERS[tier].training_arguments()
    (v0, v1), (h0, h1) = envelope["speed_range"], envelope["height_range"]
    for c in outside:
        assert not (v0 <= c.reduced_speed <= v1) or (c.height is not None and not h0 <= c.height <= h1), c


def test_seeds_are_fixed_and_never_shared():
    seeds = [seed for _, _, case in _all_cases() for seed in case.seeds]
    assert len(seeds) == len(set(seeds))
    assert all(len(c.seeds) == 3 for cases in TEST.values() for c in cases)
    assert all(len(c.seeds) == 2 for cases in VALIDATION.values() for c in cases)


def test_validation_and_test_cases_differ():
    for tier in TIERS:
        key = lambda c: (c.reduced_speed, c.height, c.plate, c.hardware, c.turbulence)  # noqa: E731
        assert not {key(c) for c in VALIDATION[tier]} & {key(c) for c in TEST[tier]}


def test_a_case_builds_its_plate_hardware_and_turbulence():
    case = next(c for c in TEST["disturbed"] if c.turbulence == 0.03)
    assert make_tier("disturbed", **case.env_overrides("disturbed")).gust.intensity == 0.03
    lag = next(c for c in TEST["realistic"] if c.hardware.time_constant_factor == 2.0)
    env = make_tier("realistic", **lag.env_overrides("realistic"))
    assert env.actuator.time_constant == 2 * TIERS["realistic"].settings["actuator"].time_constant
    noisy = next(c for c in TEST["realistic"] if c.hardware.noise_factor == 3.0)
    sensors = make_tier("realistic", **noisy.env_overrides("realistic")).sensors
    assert sensors.noise["theta"] == pytest.approx(3 * TIERS["realistic"].settings["sensors"].noise["theta"])
    with pytest.raises(ValueError, match="has none"):
        case.env_overrides("realistic")  # turbulence on a tier in still air


@pytest.mark.parametrize("split, tier", [("train", "ideal"), ("validation", "nope")])
def test_unknown_split_or_tier_is_named(split, tier):
    with pytest.raises(ValueError, match=split if split == "train" else tier):
        split_cases(split, tier)


@pytest.mark.slow
@pytest.mark.parametrize("tier", ["realistic", "hard"])
def test_every_case_flutters_or_decays_as_its_category_says(tier, tmp_path_factory, monkeypatch):
    """Each case's open loop, from the tier's auto start: the "no_flutter" cases decay (a
    disturbance start), every other case flutters (a developed cycle or a switch-on state), and
    none is refused (the cases where the open loop strikes within two cycles start too)."""
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(tmp_path_factory.getbasetemp() / "lco-cache"))
    for case in itertools.chain(VALIDATION[tier], TEST[tier]):
        env = make_tier(tier, **case.env_overrides(tier))
        start = env.reset(seed=0, options={"reduced_speed": case.reduced_speed, "height": case.height})[1]["start"]
        assert (start == "disturbance") == (case.category == "no_flutter"), (case, start)
