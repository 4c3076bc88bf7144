"""Property-based: any configuration the env accepts runs; anything it refuses, it refuses at
construction with an error that names the argument (hypothesis draws the arguments)."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.observer import OBSERVATION_SCALES

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.floats(min_value=0.01, max_value=3.0),
    st.integers(-3, 3),
    st.booleans(),
    st.just("1.0"),
)
pairs = st.one_of(st.none(), st.tuples(numbers, numbers), st.tuples(st.floats(0.2, 2.5), st.floats(0.2, 2.5)))
ARGUMENTS = {
    "reduced_speed": st.one_of(numbers, st.floats(1.5, 2.6)),
    "height": st.one_of(st.none(), numbers, st.floats(0.05, 2.0)),
    "n_elements": st.one_of(st.integers(-1, 14), st.booleans(), st.just(4.0)),
    "max_control_moment": numbers,
    "max_pitch": st.one_of(numbers, st.floats(0.1, 1.5)),
    "history_length": st.one_of(st.integers(-1, 4), st.just(2.5)),
    "observations": st.one_of(
        st.lists(st.sampled_from([*OBSERVATION_SCALES, "thta"]), max_size=4).map(tuple), st.just("theta")
    ),
    "speed_range": pairs,
    "height_range": pairs,
    "free_air_probability": st.one_of(numbers, st.floats(0.0, 1.0)),
    "draw_grid": st.one_of(
        pairs.filter(lambda p: p is not None), st.tuples(st.floats(0.005, 0.2), st.floats(0.005, 0.2))
    ),
    "contact_clearance": st.one_of(st.none(), numbers),
    "control": st.one_of(st.booleans(), st.just(1)),
}
configurations = st.fixed_dictionaries({}, optional=ARGUMENTS)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configurations, st.integers(0, 2**31 - 1))
def test_accepted_configurations_run_and_refused_ones_are_named(kwargs, seed):
    try:
        env = PlateFlutterGroundEnv(start="disturbance", **kwargs)
    except (ValueError, TypeError) as err:
        named = [name for name in kwargs if name in str(err)]
        assert named, f"{type(err).__name__}: {err} names none of {sorted(kwargs)}"
        return
    rng = np.random.default_rng(seed)
    for _ in range(2):  # 50 steps, then a reset and 50 more
        obs, _ = env.reset(seed=int(rng.integers(0, 2**31 - 1)))
        assert obs.shape == env.observation_space.shape and np.all(np.isfinite(obs))
        for _ in range(50):
            obs, reward, terminated, _, _ = env.step(rng.uniform(-1, 1, 1).astype(np.float32))
            assert math.isfinite(reward) and np.all(np.isfinite(obs))
            if terminated:
                break
