"""The LCO cache: faults are recovered, never turned into another result; missing cycles are remembered."""

import shutil
import threading
import warnings
from pathlib import Path

import numpy as np
import pytest

from flutter_env import SolverSettings, WakeSettings
from flutter_env.envs import PlateFlutterGroundEnv, lco_cache
from flutter_env.envs.lco_cache import NoLimitCycle, developed_lco

# a coarse plate: each recomputation takes a fraction of a second
POINT = dict(plate=None, reduced_speed=1.95, height=0.5, n_elements=10, wake=WakeSettings(), solver=SolverSettings())


def lco(**changes):
    from flutter_env import Plate

    args = {**POINT, "plate": Plate(), **changes}
    return developed_lco(**args)


@pytest.fixture
def cache(tmp_path, monkeypatch):
    folder = tmp_path / "lco-cache"
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(folder))
    return folder


@pytest.fixture(scope="module")
def reference_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("reference")


@pytest.fixture(scope="module")
def reference(reference_cache):
    """The cycle computed from scratch (into an empty cache folder, ``reference_cache``)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("FLUTTER_ENV_CACHE", str(reference_cache))
    try:
        return lco()
    finally:
        mp.undo()


def same_cycle(a, b) -> None:
    assert a.period == b.period and a.pitch_amplitude == b.pitch_amplitude
    np.testing.assert_array_equal(a.snapshot.state.wake.x, b.snapshot.state.wake.x)
    np.testing.assert_array_equal(a.snapshot.state.integrator.y, b.snapshot.state.integrator.y)
    np.testing.assert_array_equal(a.snapshot.level, b.snapshot.level)


def test_a_cached_cycle_is_the_computed_one(cache, reference):
    first = lco()
    (path,) = cache.glob("lco-*.npz")
    second = lco()
    same_cycle(first, reference)
    same_cycle(second, reference)
    assert not list(cache.glob("*.tmp"))


def _truncate(path):
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


def _garbage(path):
    path.write_bytes(b"not a zip file at all")


def _foreign(path):
    np.savez(path.open("wb"), something=np.arange(3))


def _old_format(path):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["format"] = np.array(1)
    np.savez(path.open("wb"), **arrays)


def _wrong_dtype(path):
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["state.wake.count"] = arrays["state.wake.count"].astype(float)
    np.savez(path.open("wb"), **arrays)


SLOW = pytest.mark.slow  # each variant recomputes a cycle: two of them run with the slow tests


@pytest.mark.parametrize(
    "damage",
    [_truncate, _garbage, pytest.param(_foreign, marks=SLOW), pytest.param(_old_format, marks=SLOW), _wrong_dtype],
)
def test_a_damaged_file_is_reported_moved_aside_and_recomputed(cache, reference, reference_cache, damage):
    (written,) = reference_cache.glob("lco-*.npz")  # the file the reference's computation wrote
    cache.mkdir()
    path = Path(shutil.copy(written, cache))
    damage(path)
    with pytest.warns(RuntimeWarning, match=path.name) as record:
        result = lco()
    assert len([w for w in record if "unusable" in str(w.message)]) == 1
    same_cycle(result, reference)
    assert (cache / (path.name + ".bad")).exists()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # reported once: the rewritten file loads cleanly
        same_cycle(lco(), reference)


def test_an_unwritable_cache_location_warns_and_keeps_the_result_for_the_process(tmp_path, monkeypatch, reference):
    blocker = tmp_path / "a-file"
    blocker.write_text("a file where the cache folder should be")
    monkeypatch.setenv("FLUTTER_ENV_CACHE", str(blocker / "lco-cache"))
    with pytest.warns(RuntimeWarning, match="could not write"):
        result = lco()
    same_cycle(result, reference)
    with pytest.warns(RuntimeWarning, match="could not write"), pytest.raises(NoLimitCycle):
        lco(reduced_speed=1.7)  # a missing cycle is kept too

    def no_second_run(*args, **kwargs):
        raise AssertionError("recomputed a cycle this process computed already")

    monkeypatch.setattr(lco_cache, "settle", no_second_run)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # kept in memory: no second attempt, no second warning
        same_cycle(lco(), reference)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(NoLimitCycle, match="decays") as second:
            lco(reduced_speed=1.7)
    # raised afresh each time: the kept one raised again would chain its tracebacks, holding
    # every frame (and simulation) of every reset that met it
    with pytest.raises(NoLimitCycle, match="decays") as third:
        lco(reduced_speed=1.7)
    assert third.value is not second.value and len(third.traceback) == len(second.traceback)


def test_a_fifo_in_place_of_a_cache_file_is_moved_aside_not_read(cache, reference, reference_cache):
    import os

    (written,) = reference_cache.glob("lco-*.npz")
    cache.mkdir()
    fifo = cache / written.name
    os.mkfifo(fifo)  # np.load would block on it forever
    with pytest.warns(RuntimeWarning, match="not a regular file"):
        same_cycle(lco(), reference)
    assert (cache / (written.name + ".bad")).exists()


def test_concurrent_writers_do_not_collide(tmp_path):
    """Two writers of one cache file, forced to be writing at the same time (a barrier inside the
    write): the file is then one of the two whole writes, never a mix or a half, and no temporary
    file is left behind."""
    path = tmp_path / "lco-key.npz"
    errors = []
    both_writing = threading.Barrier(2, timeout=10)

    def writer(value: int) -> None:
        def write(handle):
            np.savez(handle, value=np.full(100_000, value))
            both_writing.wait()  # each has written its temporary file; neither has renamed it

        try:
            lco_cache._write(path, write)
        except Exception as err:  # pragma: no cover - the failure this test looks for
            errors.append(err)

    threads = [threading.Thread(target=writer, args=(v,)) for v in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    with np.load(path) as data:
        values = data["value"]
    assert values.size == 100_000 and len(set(values.tolist())) == 1  # whole, and one writer's
    assert not list(tmp_path.glob("*.tmp"))


def test_a_missing_cycle_is_remembered(cache, monkeypatch):
    with pytest.raises(NoLimitCycle) as first:
        lco(reduced_speed=1.7)
    assert first.value.reason == "decays" and list(cache.glob("*.none.json"))

    def no_second_run(*args, **kwargs):
        raise AssertionError("recomputed a parameter set known to have no limit cycle")

    monkeypatch.setattr(lco_cache, "settle", no_second_run)
    with pytest.raises(NoLimitCycle) as second:
        lco(reduced_speed=1.7)
    # recalled, not recomputed, and in the same words: outputs do not depend on the cache's state
    assert second.value.reason == "decays" and str(second.value) == str(first.value)


@pytest.mark.slow
def test_the_cycle_respects_the_contact_clearance(cache):
    # the H = 0.5 cycle comes within about 0.28 c of the ground: a 0.3 c clearance has no cycle
    with pytest.raises(NoLimitCycle) as err:
        PlateFlutterGroundEnv(contact_clearance=0.3).reset(seed=0)
    assert err.value.reason == "ground" and "disturbance" in str(err.value)
    env = PlateFlutterGroundEnv(contact_clearance=0.1)
    env.reset(seed=0)
    for _ in range(300):
        *_, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated and info["clearance"] > 0.1
