"""Many plates advanced together: compiled calls that step the simulations of a batch, in
parallel over plates on threads (the batched vector env's engine; nothing of RL here).

The plates' configurations, states and work areas live in numba typed Lists that persist between
steps (passing them is cheap; unboxing the plates' NamedTuples afresh at every step cost a large
share of a step, all of it under the GIL), and a slot is replaced only when its plate's objects
change (a reset, a grown wake). On threads, the plates are split into contiguous chunks
(``CHUNKS_PER_THREAD`` per thread, one plate each at 16 plates on 2 threads); each chunk is
stepped in one compiled call that holds no GIL (the threads are Python's, each running machine
code; a numba ``prange`` loop over the plates and a plain thread pool were measured against this
scheduler, see docs/design.md). The calling thread is one of the ``num_threads``: it and
``num_threads - 1`` workers claim the chunks in turn, so a core that runs slow (a shared machine)
takes fewer, and between its chunks the calling thread finishes (the Python around the physics)
those already computed.

The workers never take the GIL while steps follow each other: each waits for the next step in
machine code, polling a shared word that holds the step's generation and its next unclaimed
chunk, for ``WAIT_POLLS`` polls (about a millisecond, longer than the policy's forward pass
between two steps of training) before it sleeps on an event: waking a sleeping thread costs a
sizeable share of a step, and polling costs nothing a step needs. A sleeping worker
is woken by the next step and joins it when it can; chunks it does not reach are the calling
thread's. What a worker raises is raised again in the calling thread.

Each plate keeps its own state, wake, histories and failures: the compiled kernel is the same
:func:`flutter_env.coupled.step` the single simulation calls, and the Python around it is the
simulation's own (``Simulation.begin_step`` / ``end_step``), so a plate stepped in a batch
takes exactly the trajectory, to the bit, that it takes alone.
"""

from __future__ import annotations

import os
import threading
import weakref
from collections.abc import Callable, Sequence

import numpy as np
from numba import njit, typeof, types
from numba.core import cgutils
from numba.extending import intrinsic
from numba.typed import List

from flutter_env import coupled
from flutter_env.simulation import Simulation, SimulationError

__all__ = ["SimulationBatch", "step_batch"]

# chunks of plates per thread: with more than one, a slow core takes fewer of them and the calling
# thread finishes the first chunks' plates while the others compute the rest; small chunks share
# best (8 was measured faster than 2 and 4 at 16 plates on 2 threads)
CHUNKS_PER_THREAD = 8

# the words of sync: generation << CHUNK_BITS | next chunk to claim; the stop flag; a worker's failure
CLAIM, STOP, FAILED = 0, 1, 2
CHUNK_BITS = 24  # up to 16 million chunks; the generation (steps of the batch) has 39 bits
CHUNK_MASK = (1 << CHUNK_BITS) - 1

# polls of a waiting worker before it sleeps: about a millisecond on a current core
WAIT_POLLS = 2_000_000
# a worker steps as many chunks as it can claim
ANY_NUMBER = np.iinfo(np.int64).max


def _element_pointer(context, builder, array_type, array_value, index_type, index_value):
    array = context.make_array(array_type)(context, builder, array_value)
    where = context.cast(builder, index_value, index_type, types.intp)
    return cgutils.get_item_pointer(context, builder, array_type, array, [where], wraparound=False)


def _int64_array_and_index(array, index) -> bool:
    return (
        isinstance(array, types.Array)
        and array.dtype == types.int64
        and array.ndim == 1
        and isinstance(index, types.Integer)
    )


@intrinsic
def _load(typingctx, array, index):
    """``array[index]`` read atomically (sequentially consistent) from an int64 array."""
    if not _int64_array_and_index(array, index):
        return None

    def codegen(context, builder, signature, args):
        pointer = _element_pointer(context, builder, signature.args[0], args[0], signature.args[1], args[1])
        return builder.load_atomic(pointer, "seq_cst", 8)

    return types.int64(array, index), codegen


@intrinsic
def _store(typingctx, array, index, value):
    """``array[index] = value`` as one atomic write (sequentially consistent) to an int64 array."""
    if not (_int64_array_and_index(array, index) and isinstance(value, types.Integer)):
        return None

    def codegen(context, builder, signature, args):
        pointer = _element_pointer(context, builder, signature.args[0], args[0], signature.args[1], args[1])
        builder.store_atomic(context.cast(builder, args[2], signature.args[2], types.int64), pointer, "seq_cst", 8)
        return context.get_dummy_value()

    return types.none(array, index, value), codegen


@intrinsic
def _compare_exchange(typingctx, array, index, expected, value):
    """``array[index] = value`` if it still holds ``expected``, as one atomic operation
    (sequentially consistent) on an int64 array; whether it did."""
    if not (_int64_array_and_index(array, index) and isinstance(expected, types.Integer)):
        return None
    if not isinstance(value, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        pointer = _element_pointer(context, builder, signature.args[0], args[0], signature.args[1], args[1])
        old = context.cast(builder, args[2], signature.args[2], types.int64)
        new = context.cast(builder, args[3], signature.args[3], types.int64)
        pair = builder.cmpxchg(pointer, old, new, "seq_cst", "seq_cst")
        return builder.extract_value(pair, 1)

    return types.boolean(array, index, expected, value), codegen


@njit(cache=True, nogil=True)
def claim(sync, generation, n_chunks) -> int:
    """The next unclaimed chunk of step ``generation``, taken for the caller alone; -1 when all
    are taken or that step is over (a late worker takes nothing of the next one)."""
    while True:
        word = _load(sync, CLAIM)
        chunk = word & CHUNK_MASK
        if word >> CHUNK_BITS != generation or chunk >= n_chunks:
            return -1
        if _compare_exchange(sync, CLAIM, word, word + 1):
            return chunk


@njit(cache=True, nogil=True, inline="always")
def step_batch(configs, states, works, controls, active, status, iterations, start, stop) -> None:
    """Step plates ``start:stop`` (``configs[i], states[i], works[i]``: typed Lists of one length)
    with ``controls[i]`` wherever ``active[i]``; write each status and corrector iteration count."""
    for i in range(start, stop):
        if active[i]:
            status[i], iterations[i] = coupled.step(configs[i], states[i], works[i], controls[i], np.bool_(False))


@njit(cache=True, nogil=True)
def serve(
    configs, states, works, controls, active, status, iterations, bounds, sync, computed, mine, polls, most
) -> int:
    """Claim and step the chunks of every step whose generation is newer than ``mine[0]`` until
    ``polls`` polls in a row find none, ``most`` chunks are stepped or the stop flag is set;
    returns how many it stepped. A stepped chunk ``c`` is marked: ``computed[c] = generation``.

    ``mine`` (int64, ``(2,)``) is the caller's own: the last generation seen, and the chunk it
    is stepping (-1 between chunks; an error leaves it set). A worker's loop and the calling
    thread's one chunk at a time (``polls = most = 1``) are this one kernel, because each entry
    point compiles the whole step again (seconds).
    """
    n_chunks = bounds.shape[0] - 1
    idle = stepped = 0
    while idle < polls and stepped < most and _load(sync, STOP) == 0:
        generation = _load(sync, CLAIM) >> CHUNK_BITS
        if generation == mine[0]:
            idle += 1
            continue
        mine[0] = generation
        c = claim(sync, generation, n_chunks)
        while c >= 0:
            mine[1] = c
            step_batch(configs, states, works, controls, active, status, iterations, bounds[c], bounds[c + 1])
            _store(computed, c, generation)
            mine[1] = -1
            stepped += 1
            c = claim(sync, generation, n_chunks) if stepped < most else -1
        idle = 0
    return stepped


@njit(cache=True)
def publish(sync, generation) -> None:
    """Open step ``generation`` to the workers (an atomic write, after every input of the step)."""
    _store(sync, CLAIM, generation << CHUNK_BITS)


@njit(cache=True)
def is_computed(computed, c, generation) -> bool:
    """Whether chunk ``c`` of step ``generation`` is stepped."""
    return _load(computed, c) == generation


@njit(cache=True, nogil=True)
def wait_computed(computed, c, generation, sync) -> bool:
    """Wait until chunk ``c`` of step ``generation`` is stepped (it is claimed, so it will be,
    unless its worker raised: then ``False``)."""
    while _load(computed, c) != generation:
        if _load(sync, FAILED) != 0:
            return False
    return True


@njit(cache=True, nogil=True)
def end_early(sync, computed, generation, own) -> int:
    """End step ``generation`` now: the chunks nobody has claimed stay unstepped, and those in
    flight are waited for (unless a worker raised), but for chunk ``own`` (the caller's, or -1).
    Returns ``k``: chunks ``0 .. k - 1`` were claimed."""
    n_chunks = computed.shape[0]
    while True:
        word = _load(sync, CLAIM)
        if _compare_exchange(sync, CLAIM, word, (generation << CHUNK_BITS) | n_chunks):
            break
    taken = min(word & CHUNK_MASK, n_chunks)
    for c in range(taken):
        if c != own and not wait_computed(computed, c, generation, sync):
            break
    return taken


@njit(cache=True)
def _store_item(items, index, item) -> None:
    items[index] = item


def _work(kernel: Callable, shared: tuple, sync: np.ndarray, wake: threading.Event, seen: int, failures: list) -> None:
    """A worker thread: machine-code waits (:func:`serve`) between sleeps on ``wake``; what the
    kernel raises goes to the calling thread through ``failures`` and the failure flag."""
    mine = np.array([seen, -1], dtype=np.int64)
    try:
        while not sync[STOP]:
            kernel(*shared, mine, WAIT_POLLS, ANY_NUMBER)
            wake.clear()  # a step opened from here on sets it again; one opened before is in the word
            if sync[CLAIM] >> CHUNK_BITS == mine[0]:
                wake.wait()
    except BaseException as error:  # noqa: BLE001 (raised again in the calling thread)
        failures.append(error)
        sync[FAILED] = 1


def _stop(sync: np.ndarray, wake: threading.Event, threads: list[threading.Thread]) -> None:
    """Stop the workers and wait for them (waking each again: another may clear the event)."""
    sync[STOP] = 1
    for thread in threads:
        while thread is not threading.current_thread() and thread.is_alive():  # a collection may run on a worker
            wake.set()
            thread.join(0.01)
    threads.clear()


class SimulationBatch:
    """Step a fixed number of free (not prescribed-motion) simulations together.

    Parameters
    ----------
    size : int
        Number of plates; the simulations themselves are passed to each :meth:`step`, so a
        plate may be replaced (reset) between steps.
    num_threads : int
        Threads the batch uses (at most the cores, ``os.cpu_count()``). The workers wait for the
        next step on their cores for about a millisecond after each (see the module's docstring).
    """

    # what is made anew on arrival rather than pickled: machine code, native lists and threads
    _NOT_PICKLED = (
        "_kernels", "_lists", "_stored", "_setters", "_generation", "_wake", "_threads", "_failures", "_finalizer"
    )  # fmt: skip

    def __init__(self, size: int, num_threads: int = 1) -> None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"SimulationBatch: size must be a positive integer, got {size!r}")
        limit = os.cpu_count() or 1
        if isinstance(num_threads, bool) or not isinstance(num_threads, int) or not 1 <= num_threads <= limit:
            raise ValueError(f"SimulationBatch: num_threads must lie in [1, {limit}] (the cores), got {num_threads!r}")
        self.size = size
        self.num_threads = num_threads
        # what the threads share: every array lives as long as the batch, as the typed Lists do
        self._controls = np.zeros(size)
        self._active = np.zeros(size, dtype=np.bool_)
        self._status = np.zeros(size, dtype=np.int64)
        self._iterations = np.zeros(size, dtype=np.int64)
        self._recorded = np.zeros(size, dtype=np.bool_)
        # with threads, more chunks than threads (see CHUNKS_PER_THREAD)
        chunks = 1 if num_threads == 1 else CHUNKS_PER_THREAD * num_threads
        # chunk c is plates bounds[c]:bounds[c + 1] (none empty)
        self._bounds = np.unique(np.linspace(0, size, chunks + 1).round().astype(np.int64))
        self._computed = np.zeros(self._bounds.shape[0] - 1, dtype=np.int64)
        self._sync = np.zeros(3, dtype=np.int64)
        self._mine = np.zeros(2, dtype=np.int64)  # the calling thread's generation and chunk (serve)
        self._start_afresh()

    def _start_afresh(self) -> None:
        """No typed Lists, machine code or workers yet; the step count and the shared words at 0."""
        self._sync[:] = 0
        self._computed[:] = 0
        self._generation = 0
        self._lists: tuple | None = None  # typed Lists of configs, states, works
        self._stored: list[tuple] = []  # the Python objects each slot holds
        self._setters: tuple | None = None
        self._kernels: tuple | None = None
        self._wake = threading.Event()
        self._threads: list[threading.Thread] = []
        self._failures: list[BaseException] = []
        # the workers stop with the batch, even one never closed (they hold no reference to it)
        self._finalizer = weakref.finalize(self, _stop, self._sync, self._wake, self._threads)

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in self._NOT_PICKLED}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._start_afresh()

    def typed_lists(self, simulations: Sequence[Simulation]) -> tuple:
        """The typed Lists the compiled batch step runs on (each plate's config, dynamic state and
        work area), with every slot whose plate's objects changed stored again."""
        if self._lists is None:
            self._stored = [(sim.config, sim.dynamic_state, sim.work_area) for sim in simulations]
            first = self._stored[0]
            self._lists = tuple(List.empty_list(typeof(item)) for item in first)
            for triple in self._stored:
                for items, item in zip(self._lists, triple):
                    items.append(item)
            self._setters = tuple(
                coupled.compiled(_store_item, items, 0, item) for items, item in zip(self._lists, first)
            )
            return self._lists
        setters = self._setters
        assert setters is not None  # made with the lists
        for i, sim in enumerate(simulations):
            old = self._stored[i]
            if sim.dynamic_state is not old[1] or sim.work_area is not old[2] or sim.config is not old[0]:
                new = (sim.config, sim.dynamic_state, sim.work_area)
                for k in range(3):
                    if new[k] is not old[k]:
                        setters[k](self._lists[k], i, new[k])
                self._stored[i] = new
        return self._lists

    def close(self) -> None:
        """Stop the worker threads (they are started again by the next step)."""
        _stop(self._sync, self._wake, self._threads)

    def step(
        self,
        simulations: Sequence[Simulation],
        controls: np.ndarray | Sequence[float],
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
        self._controls[:] = [
            sim.begin_step(c) if on else 0.0 for sim, c, on in zip(simulations, controls.tolist(), active.tolist())
        ]
        self._active[:] = active
        self._recorded[:] = False
        lists = self.typed_lists(simulations)
        failures: list[BaseException] = []

        def finish_chunk(c: int) -> list[SimulationError | None]:
            a, b = int(self._bounds[c]), int(self._bounds[c + 1])
            errors = [self._finish(simulations, i) for i in range(a, b)]
            for i in range(a, b):
                if on_finish is not None and active[i] and not failures:
                    try:
                        on_finish(i, errors[i - a])
                    except BaseException as exc:  # noqa: BLE001 (raised once every plate is recorded)
                        failures.append(exc)
            return errors

        errors = self._step_chunks(lists, finish_chunk, simulations)
        if failures:
            raise failures[0]
        return errors

    def _step_chunks(
        self, lists: tuple, finish_chunk: Callable[[int], list], simulations: Sequence[Simulation]
    ) -> list[SimulationError | None]:
        """Open the next step to the workers, claim and step chunks here too, and between them
        finish, in order, the chunks already stepped. Interrupted (an exception here or in a
        worker), the step ends at once, every plate stepped is recorded and every plate a failed
        worker left half-stepped is halted, so that no thread touches a plate after this returns."""
        arrays = (*lists, self._controls, self._active, self._status, self._iterations, self._bounds)
        shared = (*arrays, self._sync, self._computed)  # a worker's
        if self._kernels is None:
            serve_kernel = coupled.compiled(serve, *shared, self._mine, 0, 0)
            self._kernels = (
                serve_kernel,  # the calling thread's
                serve_kernel,  # the workers'
                coupled.compiled(is_computed, self._computed, 0, 0),
                coupled.compiled(wait_computed, self._computed, 0, 0, self._sync),
            )
        step_one, serve_kernel, computed, wait = self._kernels
        n_chunks = self._computed.shape[0]
        n_workers = min(self.num_threads, n_chunks) - 1  # a single chunk is the calling thread's
        self._threads[:] = [thread for thread in self._threads if thread.is_alive()]  # none survive a fork
        if not self._threads:
            self._sync[STOP] = 0  # after a close
        while len(self._threads) < n_workers:
            thread = threading.Thread(
                target=_work,
                args=(serve_kernel, shared, self._sync, self._wake, self._generation, self._failures),
                name="flutter-batch",
                daemon=True,  # a batch left open does not keep the interpreter from exiting
            )
            thread.start()
            self._threads.append(thread)
        self._generation += 1
        generation = self._generation
        publish(self._sync, generation)
        if n_workers > 0 and not self._wake.is_set():
            self._wake.set()
        errors: list[SimulationError | None] = []
        finished = 0
        mine = self._mine
        mine[1] = -1  # the chunk this thread is stepping
        try:
            while finished < n_chunks:
                mine[0] = generation - 1  # so that it takes a chunk of this step, if one is left
                if step_one(*shared, mine, 1, 1) == 0 and not wait(self._computed, finished, generation, self._sync):
                    raise self._failures.pop()  # a worker raised
                while finished < n_chunks and computed(self._computed, finished, generation):
                    errors.extend(finish_chunk(finished))
                    finished += 1
        except BaseException:
            self._end_early(generation, simulations, int(mine[1]))
            raise
        return errors

    def _end_early(self, generation: int, simulations: Sequence[Simulation], own: int) -> None:
        taken = end_early(self._sync, self._computed, generation, own)
        for c in range(taken):
            stepped = self._computed[c] == generation
            for i in range(int(self._bounds[c]), int(self._bounds[c + 1])):
                if stepped:
                    self._finish(simulations, i)
                elif self._active[i]:  # left half-stepped by an error in its kernel
                    simulations[i].halt(SimulationError("interrupted", "an error interrupted this plate's step"))
        if self._sync[FAILED]:
            self.close()  # the failed worker is gone; the next step starts the workers anew
            self._sync[FAILED] = 0

    def _finish(self, simulations: Sequence[Simulation], i: int) -> SimulationError | None:
        """Record plate ``i``'s step (once)."""
        if not self._active[i] or self._recorded[i]:
            return None
        self._recorded[i] = True
        try:
            simulations[i].end_step(float(self._controls[i]), int(self._status[i]), int(self._iterations[i]))
        except SimulationError as err:
            return err.with_traceback(None)  # its frames hold the batch's simulations: not kept
        return None
