"""Many plates advanced together: compiled calls that step the simulations of a batch, in
parallel over plates on threads (the batched vector env's engine; nothing of RL here).

The plates' configurations, states and work areas live in numba typed Lists that persist between
steps (passing them costs 3 us; unboxing 16 plates' NamedTuples afresh cost 110 us a step, all of
it under the GIL), and a slot is replaced only when its plate's objects change (a reset, a grown
wake). On threads, the plates are split into contiguous chunks, two per thread; each chunk is one
compiled call that releases the GIL for its whole duration (numba's parallel loops take only
arrays and scalars, not the typed states, so the threads are Python's, each running machine
code). The calling thread is one of the ``num_threads``: it and ``num_threads - 1`` workers take
the chunks in turn, so a core that runs slow (a shared machine) takes fewer, and between its
chunks the calling thread finishes (the Python around the physics) those already computed.

Each plate keeps its own state, wake, histories and failures: the compiled kernel is the same
:func:`flutter_env.coupled.step` the single simulation calls, and the Python around it is the
simulation's own (``Simulation._begin_step`` / ``_end_step``), so a plate stepped in a batch
takes exactly the trajectory, to the bit, that it takes alone.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from numba import njit, typeof, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.typed import List

from flutter_env import coupled
from flutter_env.simulation import Simulation, SimulationError

__all__ = ["SimulationBatch", "step_batch"]

# chunks of plates per thread: with more than one, a slow core takes fewer of them and the calling
# thread finishes the first chunks' plates while the others compute the rest (16 plates on 2
# threads, two runs of 15 alternating rounds: 13,800 / 13,678 steps/s with 2, against 12,896 /
# 12,978 with 1, 13,239 / 13,121 with 3 and 13,325 / 13,245 with 4)
CHUNKS_PER_THREAD = 2


@njit(cache=True, nogil=True)
def step_batch(configs, states, works, controls, active, status, iterations, start, stop) -> None:
    """Step plates ``start:stop`` (``configs[i], states[i], works[i]``: typed Lists of one length)
    with ``controls[i]`` wherever ``active[i]``; write each status and corrector iteration count."""
    for i in range(start, stop):
        if active[i]:
            status[i], iterations[i] = coupled.step(configs[i], states[i], works[i], controls[i])


@intrinsic
def _fetch_add(typingctx, counters, index, value):
    """``counters[index] += value`` as one atomic operation (sequentially consistent) on an int64
    array; returns the value before. Threads in machine code share work through it without the GIL."""
    if not (isinstance(counters, types.Array) and counters.dtype == types.int64 and counters.ndim == 1):
        return None
    if not (isinstance(index, types.Integer) and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        array_type, index_type, value_type = signature.args
        array = context.make_array(array_type)(context, builder, args[0])
        where = context.cast(builder, args[1], index_type, types.intp)
        pointer = cgutils.get_item_pointer(context, builder, array_type, array, [where], wraparound=False)
        return builder.atomic_rmw("add", pointer, context.cast(builder, args[2], value_type, types.int64), "seq_cst")

    return types.int64(counters, index, value), codegen


@njit(cache=True, nogil=True)
def step_chunks(configs, states, works, controls, active, status, iterations, bounds, claimed, computed, limit) -> int:
    """Step chunks of plates (chunk ``c``: plates ``bounds[c]:bounds[c + 1]``), each taken from
    the shared count ``claimed[0]`` of chunks taken, at most ``limit`` of them; ``computed[c]``
    becomes 1 once chunk ``c`` is stepped. Returns the number of chunks this call stepped."""
    count = 0
    while count < limit:
        c = _fetch_add(claimed, 0, 1)
        if c >= bounds.shape[0] - 1:
            break
        step_batch(configs, states, works, controls, active, status, iterations, bounds[c], bounds[c + 1])
        _fetch_add(computed, c, 1)
        count += 1
    return count


@njit(cache=True)
def is_computed(computed, c) -> bool:
    """Whether chunk ``c`` is stepped (an atomic read of :func:`step_chunks`' flag)."""
    return _fetch_add(computed, c, 0) == 1


@njit(cache=True)
def _store(items, index, item) -> None:
    items[index] = item


class SimulationBatch:
    """Step a fixed number of free (not prescribed-motion) simulations together.

    Parameters
    ----------
    size : int
        Number of plates; the simulations themselves are passed to each :meth:`step`, so a
        plate may be replaced (reset) between steps.
    num_threads : int
        Threads the batch uses (at most the cores, ``os.cpu_count()``).
    """

    def __init__(self, size: int, num_threads: int = 1) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"SimulationBatch: size must be a positive integer, got {size!r}")
        limit = os.cpu_count() or 1
        if isinstance(num_threads, bool) or not isinstance(num_threads, int) or not 1 <= num_threads <= limit:
            raise ValueError(f"SimulationBatch: num_threads must lie in [1, {limit}] (the cores), got {num_threads!r}")
        self.size = size
        self.num_threads = num_threads
        self._status = np.zeros(size, dtype=np.int64)
        self._iterations = np.zeros(size, dtype=np.int64)
        self._lists: tuple | None = None  # typed Lists of configs, states, works
        self._stored: list[tuple] = []  # the Python objects each slot holds
        self._setters: tuple | None = None
        self._pool: ThreadPoolExecutor | None = None
        # with threads, more chunks than threads (see CHUNKS_PER_THREAD)
        chunks = 1 if num_threads == 1 else CHUNKS_PER_THREAD * num_threads
        # chunk c is plates bounds[c]:bounds[c + 1] (none empty)
        self._bounds = np.unique(np.linspace(0, size, chunks + 1).round().astype(np.int64))
        self._chunk_kernel = None
        self._is_computed = None

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        # machine code, native lists and threads are made again on arrival
        state.update(_chunk_kernel=None, _is_computed=None, _pool=None, _lists=None, _stored=[], _setters=None)
        return state

    def _sync(self, simulations: Sequence[Simulation]) -> tuple:
        """The typed Lists, with every slot whose plate's objects changed stored again."""
        objects = [(sim.config, sim._state, sim._work) for sim in simulations]
        if self._lists is None:
            first = objects[0]
            self._lists = tuple(List.empty_list(typeof(item)) for item in first)
            for triple in objects:
                for items, item in zip(self._lists, triple):
                    items.append(item)
            self._setters = tuple(coupled.compiled(_store, items, 0, item) for items, item in zip(self._lists, first))
            self._stored = objects
            return self._lists
        for i, (new, old) in enumerate(zip(objects, self._stored)):
            for k in range(3):
                if new[k] is not old[k]:
                    self._setters[k](self._lists[k], i, new[k])
            self._stored[i] = new
        return self._lists

    def close(self) -> None:
        """Stop the worker threads (they are started again by the next step)."""
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    def step(
        self,
        simulations: Sequence[Simulation],
        controls: np.ndarray,
        active: np.ndarray | None = None,
        on_finish: Callable[[int, SimulationError | None], None] | None = None,
    ) -> list[SimulationError | None]:
        """Advance each active simulation one step with its control moment.

        ``controls`` (shape ``(size,)``) are control moment coefficients; ``active`` (bool,
        ``(size,)``, default all) says which plates step. Every control is checked before any
        plate moves. Returns, per plate, the ``SimulationError`` its step raised (the plate is
        then halted, as after a failed :meth:`Simulation.step`) or ``None``. ``on_finish(i,
        error)`` is called for each active plate as soon as its step is recorded, in the calling
        thread, while other plates may still be computing (it must not touch them).
        """
        if len(simulations) != self.size:
            raise ValueError(f"SimulationBatch.step: {len(simulations)} simulations for a batch of {self.size}")
        controls = np.asarray(controls, dtype=np.float64)
        if controls.shape != (self.size,):
            raise ValueError(f"SimulationBatch.step: controls must have shape ({self.size},), got {controls.shape}")
        if any(sim.motion is not None for sim in simulations):
            raise ValueError("SimulationBatch.step: prescribed-motion simulations step alone")
        active = np.ones(self.size, dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        checked = np.array([sim._begin_step(c) if on else 0.0 for sim, c, on in zip(simulations, controls, active)])
        configs, states, works = self._sync(simulations)
        args = (configs, states, works, checked, active, self._status, self._iterations)
        failures: list[BaseException] = []

        def finish_chunk(a: int, b: int) -> list[SimulationError | None]:
            errors = [self._finish(simulations[i], i, checked, active) for i in range(a, b)]
            for i in range(a, b):
                if on_finish is not None and active[i] and not failures:
                    try:
                        on_finish(i, errors[i - a])
                    except BaseException as exc:  # noqa: BLE001 (raised once every plate is recorded)
                        failures.append(exc)
            return errors

        errors = self._step_chunks(args, finish_chunk)
        if failures:
            raise failures[0]
        return errors

    def _step_chunks(self, args: tuple, finish_chunk: Callable[[int, int], list]) -> list[SimulationError | None]:
        """Step the chunks on the calling thread and up to ``num_threads - 1`` workers, each taking
        the next free one in machine code (so a worker needs the GIL only to start and to end);
        between its own chunks the calling thread finishes, in order, those already stepped."""
        n_chunks = self._bounds.shape[0] - 1
        claimed = np.zeros(1, dtype=np.int64)
        computed = np.zeros(n_chunks, dtype=np.int64)
        shared = (*args, self._bounds, claimed, computed)
        if self._chunk_kernel is None:
            self._chunk_kernel = coupled.compiled(step_chunks, *shared, 1)
            self._is_computed = coupled.compiled(is_computed, computed, 0)
        n_workers = min(self.num_threads, n_chunks) - 1  # a single chunk is the calling thread's
        if self._pool is None and n_workers > 0:
            self._pool = ThreadPoolExecutor(n_workers, thread_name_prefix="flutter-batch")
        workers = [self._pool.submit(self._chunk_kernel, *shared, n_chunks) for _ in range(n_workers)]
        errors: list[SimulationError | None] = []
        finished = 0

        def finish_computed() -> None:
            nonlocal finished
            while finished < n_chunks and self._is_computed(computed, finished):
                errors.extend(finish_chunk(int(self._bounds[finished]), int(self._bounds[finished + 1])))
                finished += 1

        while self._chunk_kernel(*shared, 1):  # one chunk more stepped here
            finish_computed()
        for worker in workers:
            worker.result()
        finish_computed()
        return errors

    def _finish(self, sim: Simulation, i: int, checked: np.ndarray, active: np.ndarray) -> SimulationError | None:
        if not active[i]:
            return None
        try:
            sim._end_step(float(checked[i]), int(self._status[i]), int(self._iterations[i]))
        except SimulationError as err:
            return err
        return None
