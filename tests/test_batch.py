"""The batched engine (flutter_env.batch): every plate stepped as alone, whatever the threads, errors
and interrupts; its workers and their shutdown."""

import gc
import pickle
import threading
import time

import gymnasium as gym
import numpy as np
import pytest

import flutter_env  # noqa: F401
from flutter_env import Flow, InitialState, Simulation
from flutter_env.envs import PlateFlutterGroundEnv
from flutter_env.envs.vector import PlateFlutterGroundVectorEnv
from flutter_env.simulation import SimulationError

pytestmark = pytest.mark.usefixtures("cold_cache")


def test_batch_records_every_plate_when_a_callback_raises():
    # the calling thread reports chunks while the workers compute: an error there must not leave
    # the other plates stepped but unrecorded
    from flutter_env.batch import SimulationBatch

    envs = [PlateFlutterGroundEnv(start="disturbance") for _ in range(8)]
    for i, env in enumerate(envs):
        env.reset(seed=i)
    batch = SimulationBatch(8, num_threads=2)
    seen = []

    def report(i, error):
        seen.append(i)
        if i == 1:
            raise RuntimeError("callback failed at plate 1")

    with pytest.raises(RuntimeError, match="plate 1"):
        batch.step([env.sim for env in envs], np.zeros(8), on_finish=report)
    assert seen == [0, 1]  # no further reports once one failed
    assert [env.sim.step_count for env in envs] == [1] * 8
    assert [env.sim.history.s[-1] for env in envs] == [0.1] * 8  # the new level recorded (s = 2 / N_el)
    batch.step([env.sim for env in envs], np.zeros(8))  # and the batch steps on
    assert [env.sim.step_count for env in envs] == [2] * 8
    batch.close()


def test_concurrent_threads_claim_each_chunk_once():
    # the batch's threads share a step's chunks through one word in machine code (the step's
    # generation and its next chunk): two threads claiming two million chunks must take each
    # exactly once (a plain load and store repeats some), and a thread late from a step takes
    # nothing of the next
    from concurrent.futures import ThreadPoolExecutor

    from numba import njit

    from flutter_env.batch import claim, publish

    @njit(nogil=True)
    def claim_all(sync, generation, taken):
        c = claim(sync, generation, taken.shape[0])
        while c >= 0:
            taken[c] += 1
            c = claim(sync, generation, taken.shape[0])

    sync, taken = np.zeros(2, dtype=np.int64), np.zeros(2_000_000, dtype=np.int64)
    claim_all(np.zeros(2, dtype=np.int64), 1, np.zeros(1, dtype=np.int64))  # compiled before the race
    publish(sync, 7)
    with ThreadPoolExecutor(2) as pool:
        list(pool.map(lambda _: claim_all(sync, 7, taken), range(2)))
    assert np.all(taken == 1)
    publish(sync, 8)
    assert claim(sync, 7, taken.shape[0]) == -1  # step 7 is over
    assert claim(sync, 8, taken.shape[0]) == 0


def _new_batch_threads(before: set) -> set:
    """The batch worker threads alive now that were not in ``before`` (other tests' may linger)."""
    return {t for t in threading.enumerate() if t.name == "flutter-batch"} - before


def test_batch_workers_stop_on_close_and_with_an_unclosed_batch():
    from flutter_env.batch import SimulationBatch

    before = _new_batch_threads(set())
    envs = gym.make_vec("PlateFlutterGround-v0", num_envs=4, num_threads=2, start="disturbance")
    envs.reset(seed=0)
    envs.step(np.zeros((4, 1)))
    (worker,) = _new_batch_threads(before)
    envs.close()
    assert not worker.is_alive()
    plates = [PlateFlutterGroundEnv(start="disturbance") for _ in range(4)]
    for env in plates:
        env.reset(seed=0)
    unclosed = SimulationBatch(4, num_threads=2)
    unclosed.step([env.sim for env in plates], np.zeros(4))
    (worker,) = _new_batch_threads(before)
    del unclosed  # never closed: its workers end with it
    gc.collect()
    worker.join(5.0)  # the collection stopped it
    assert not worker.is_alive()


def test_an_error_in_a_worker_reaches_the_calling_thread():
    # a worker that raises after claiming a chunk must not leave the calling thread waiting
    from flutter_env import batch as engine

    plates = [PlateFlutterGroundEnv(start="disturbance") for _ in range(4)]
    for env in plates:
        env.reset(seed=0)
    sims = [env.sim for env in plates]
    before = _new_batch_threads(set())
    batch = engine.SimulationBatch(4, num_threads=2)
    batch.step(sims, np.zeros(4))
    batch.close()
    _, _, is_computed, wait = batch._kernels

    def failing_worker(*args):
        *shared, mine, _, _ = args
        sync = shared[8]
        while sync[engine.CLAIM] >> engine.CHUNK_BITS == mine[0]:  # the next step opens
            time.sleep(1e-4)
        engine.claim(sync, mine[0] + 1, 4)
        raise FloatingPointError("worker failed")

    batch._kernels = (lambda *args: 0, failing_worker, is_computed, wait)  # the caller steps none
    with pytest.raises(FloatingPointError, match="worker failed"):
        batch.step(sims, np.zeros(4))
    assert _new_batch_threads(before) == set()  # the failed worker is gone
    batch.close()


def test_plates_an_error_left_half_stepped_are_halted():
    # an error raised in the calling thread's own kernel: its plates are neither recorded nor
    # waited for, but halted, so they cannot step on from a half-made level
    from flutter_env import batch as engine

    sims = [Simulation(flow=Flow(reduced_speed=1.9, height=0.5)) for _ in range(2)]
    batch = engine.SimulationBatch(2)
    batch.step(sims, np.zeros(2))
    _, serve, is_computed, wait = batch._kernels

    def failing_kernel(*args):
        *shared, mine, _, _ = args
        mine[1] = engine.claim(shared[8], mine[0] + 1, 1)  # the chunk it steps, when the error comes
        raise ZeroDivisionError("division by zero")

    batch._kernels = (failing_kernel, serve, is_computed, wait)
    with pytest.raises(ZeroDivisionError):
        batch.step(sims, np.zeros(2))
    assert all(sim.failed for sim in sims)
    with pytest.raises(SimulationError, match="an error interrupted this plate's step"):
        batch.step(sims, np.zeros(2))


def test_an_interrupted_batch_step_records_every_plate_it_stepped():
    # an exception in the calling thread (a KeyboardInterrupt) ends the step at once: every plate
    # already stepped, here or on the worker, is recorded, so the plates continue as alone
    from flutter_env.batch import SimulationBatch

    def plates() -> list[Simulation]:
        return [
            Simulation(flow=Flow(reduced_speed=1.9, height=0.5, initial=InitialState(theta=0.05))) for _ in range(4)
        ]

    sims, alone = plates(), plates()
    batch = SimulationBatch(4, num_threads=2)
    finish = batch._finish

    def interrupted_once(simulations, i):
        if i == 2 and not interrupted:
            interrupted.append(i)
            raise KeyboardInterrupt
        return finish(simulations, i)

    interrupted: list[int] = []
    batch._finish = interrupted_once
    controls = np.array([0.01, -0.02, 0.03, 0.0])
    with pytest.raises(KeyboardInterrupt):
        batch.step(sims, controls)
    assert [sim.step_count for sim in sims[:3]] == [1, 1, 1]  # plate 3 is stepped if it was claimed in time
    assert [len(sim.history.s) for sim in sims] == [sim.step_count + 1 for sim in sims]  # and all recorded
    batch.step(sims, controls)
    batch.close()
    for sim, reference, control in zip(sims, alone, controls):
        for _ in range(sim.step_count):
            reference.step(control)
        np.testing.assert_array_equal(sim.dynamic_state.integrator.y, reference.dynamic_state.integrator.y)


def test_a_pickled_threaded_batch_steps_as_the_original():
    envs = PlateFlutterGroundVectorEnv(num_envs=4, num_threads=2, start="disturbance")
    envs.reset(seed=3)
    envs.step(np.full((4, 1), 0.3))
    clone = pickle.loads(pickle.dumps(envs))
    actions = np.linspace(-1, 1, 4).reshape(4, 1)
    for _ in range(5):
        first, second = envs.step(actions), clone.step(actions)
    np.testing.assert_array_equal(first[0], second[0])
    envs.close()
    clone.close()


def test_thread_count_does_not_change_the_trajectory():
    runs = []
    for threads in (1, 2):
        envs = gym.make_vec("PlateFlutterGround-v0", num_envs=4, num_threads=threads, start="disturbance")
        runs.append(_vector_rollout_n(envs, 60, pause_every=20))  # pauses: the worker falls asleep
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)


def _vector_rollout_n(envs, steps: int, pause_every: int = 0) -> list[np.ndarray]:
    obs, _ = envs.reset(seed=21)
    rows = [obs]
    rng = np.random.default_rng(0)
    for k in range(steps):
        if pause_every and k % pause_every == pause_every - 1:
            time.sleep(0.02)
        obs, reward, *_ = envs.step(rng.uniform(-1, 1, (envs.num_envs, 1)))
        rows.append(np.concatenate([obs.ravel(), reward]))
    envs.close()
    return rows
