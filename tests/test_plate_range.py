"""Domain randomisation of the plate: the drawn plate is the one flown, from its own start."""

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

from flutter_env import InitialState, Plate
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.actuation import TRAINING_HARDWARE
from flutter_env.envs.lco_cache import developed_lco
from flutter_env.envs.plate_range import RANDOMISED_PARAMETERS, TRAINING_PLATES, PlateRange

# a point where Table 1's plate and the heavier one both develop an LCO, with different periods
POINT = {"reduced_speed": 2.4, "height": None}


START = {"initial_state": InitialState(h=0.005, theta=0.03)}  # a fixed start: only the plate is drawn


def _trajectory(env: PlateFlutterGroundEnv, seed: int) -> tuple[Plate | None, list[float]]:
    _, info = env.reset(seed=seed, options=START)
    pitches = [env.step(np.array([np.sin(0.2 * k)], np.float32))[-1]["theta"] for k in range(30)]
    return info.get("plate"), pitches


def test_each_reset_flies_the_plate_it_draws_inside_the_range_and_the_seed_fixes_it():
    env = PlateFlutterGroundEnv(plate_range=TRAINING_PLATES)
    draws = [_trajectory(env, seed) for seed in range(4)]
    plates = [plate for plate, _ in draws]
    assert len(set(plates)) == 4
    for plate in plates:
        assert plate is not None and plate.a == Plate().a  # the elastic axis is not drawn
        for name, (low, high) in TRAINING_PLATES.ranges.items():
            assert low <= getattr(plate, name) <= high
    assert env.plate == env.sim.plate == plates[-1]
    for plate, pitches in draws[:2]:  # as an env built with that plate flies it, step for step
        assert _trajectory(PlateFlutterGroundEnv(plate=plate), 0)[1] == pitches
    assert _trajectory(PlateFlutterGroundEnv(), 0)[1] != draws[0][1]  # which Table 1's plate does not
    again = PlateFlutterGroundEnv(plate_range=TRAINING_PLATES)
    assert [_trajectory(again, seed) for seed in range(4)] == draws  # same seed, same plate, bit for bit


def test_a_drawn_plate_starts_from_its_own_limit_cycle(shared_cache):
    heavy = Plate(mu=25.0)
    env = PlateFlutterGroundEnv(start="lco", plate_range=PlateRange(mu=(25.0, 25.0)), **POINT)
    _, info = env.reset(seed=0)
    config = env.config
    own = developed_lco(heavy, 2.4, None, config.n_elements, config.wake, config.solver)
    nominal = developed_lco(Plate(), 2.4, None, config.n_elements, config.wake, config.solver)
    assert own.period != nominal.period  # so the check below tells the two starts apart
    assert info["plate"] == heavy and info["cycle_steps"] == own.period


def test_the_plate_range_leaves_the_hardware_draws_as_they_were():
    hardware_only = PlateFlutterGroundEnv(start="disturbance", hardware_range=TRAINING_HARDWARE)
    both = PlateFlutterGroundEnv(start="disturbance", hardware_range=TRAINING_HARDWARE, plate_range=TRAINING_PLATES)
    for seed in range(3):
        assert hardware_only.reset(seed=seed)[1]["hardware"] == both.reset(seed=seed)[1]["hardware"]


def test_the_training_plates_span_the_other_plates_of_the_validation_and_test_splits():
    from agents.splits import SPLITS

    others = {case.plate for split in ("validation", "test") for cases in SPLITS[split].values() for case in cases}
    others.discard(Plate())
    assert len(others) >= 4  # the splits fly other plates, so the range has something to span
    for plate in [*others, Plate()]:
        for name in RANDOMISED_PARAMETERS:
            low, high = getattr(TRAINING_PLATES, name)
            assert low < getattr(plate, name) < high, f"{plate}: {name} not inside {low, high}"


def test_the_batched_vector_env_draws_each_plates_plate_as_a_single_env_does():
    kwargs = dict(start="disturbance", plate_range=TRAINING_PLATES)
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=3, max_episode_steps=30, **kwargs)
    _, infos = envs.reset(seed=3)
    single = [PlateFlutterGroundEnv(**kwargs).reset(seed=3 + i)[1]["plate"] for i in range(3)]
    assert list(infos["plate"]) == single
    assert [env.sim.plate for env in envs.unwrapped.envs] == single
    envs.close()


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: PlateRange(mu=(25.0, 20.0)), "PlateRange.mu must be a finite .low, high. pair"),
        (lambda: PlateRange(sigma=(0.5, float("nan"))), "PlateRange.sigma"),
        (lambda: PlateRange(r2=0.3), "PlateRange.r2"),
        (lambda: PlateRange(x0=(0.1, True)), "PlateRange.x0 must be a finite .low, high. pair of numbers"),
        (lambda: PlateFlutterGroundEnv(plate_range={"mu": (18.0, 25.0)}), "plate_range must be a PlateRange"),
        (lambda: PlateFlutterGroundEnv(plate_range=PlateRange(x0=(0.1, 0.6))), r"corner \{'x0': 0.6\}"),
        (lambda: PlateFlutterGroundEnv(plate_range=PlateRange(mu=(-1.0, 20.0))), r"corner \{'mu': -1.0\}"),
    ],
)
def test_a_bad_plate_range_is_refused_naming_it(make, message):
    with pytest.raises((ValueError, TypeError), match=message):
        make()


def test_a_range_given_as_a_list_is_kept_as_a_pair_of_floats():
    drawn = PlateRange(mu=[18, 25])
    assert drawn.mu == (18.0, 25.0) and isinstance(drawn.mu, tuple) and hash(drawn) == hash(PlateRange(mu=(18, 25)))


def test_a_degenerate_range_draws_the_same_stream_as_any_other():
    nominal = dataclasses.replace(TRAINING_PLATES, sigma=None, r2=None)
    env = PlateFlutterGroundEnv(start="disturbance", plate_range=nominal)
    full = PlateFlutterGroundEnv(start="disturbance", plate_range=TRAINING_PLATES)
    a, b = env.reset(seed=5)[1], full.reset(seed=5)[1]
    assert (a["plate"].mu, a["plate"].x0) == (b["plate"].mu, b["plate"].x0)
    assert a["plate"].sigma == Plate().sigma and b["plate"].sigma != Plate().sigma
    assert a["theta"] == b["theta"]  # the disturbance drawn after the plate is the same
