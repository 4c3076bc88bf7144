"""Where the sweeps' independent runs go: local processes, or an existing Dask or Ray cluster.

Every sweep dispatches its runs through joblib, so the engine is a joblib backend chosen around
the call (:func:`parallel_backend`): ``loky`` (local processes, the default), ``threading``,
``multiprocessing``, ``dask`` (a Dask ``distributed`` cluster: the scheduler at ``address``, or a
local cluster of this machine's cores) or ``ray`` (a Ray cluster at ``address``, or a local one).
The runs are pure functions of their arguments, so every engine returns the same bits.
Dask and Ray are optional: ``pip install -e ".[distributed]"``.
"""

from __future__ import annotations

import contextlib
import os
import socket
import time
from collections.abc import Iterator

__all__ = ["BACKENDS", "parallel_backend", "require", "run_all", "EngineMissing", "EngineUnreachable"]

BACKENDS = ("loky", "threading", "multiprocessing", "dask", "ray")
INSTALL = 'pip install -e ".[distributed]"'
# How long to wait for a cluster's address to accept a connection: a reachable scheduler answers in
# milliseconds, and without a limit Ray retries a wrong address for minutes.
CONNECT_TIMEOUT_S = 10.0
# How a user starts the cluster that an address should reach (said when none answers).
_START = {"dask": "dask scheduler (then dask worker ADDRESS on each machine)", "ray": "ray start --head"}
_EXAMPLE = {"dask": "tcp://host:8786", "ray": "ray://host:10001"}


def run_all(jobs: list, n_jobs: int = -1, desc: str = "runs", unit: str = "run", log_file=None) -> list:
    """Run joblib ``delayed`` calls on the active backend and return their results in order,
    showing progress as each finishes, in whatever order (:func:`flutter_env.progress.track`: a
    long first run does not hide those done after it). A backend that cannot hand results back
    one by one (Ray's) runs them all at once, and the progress shows at the end."""
    from joblib import Parallel

    from flutter_env.progress import track

    start = time.perf_counter()  # Ray's runs are all done before the first is counted
    tagged: list[tuple] = [
        (_numbered, (i, function, args, kwargs), {}) for i, (function, args, kwargs) in enumerate(jobs)
    ]
    try:
        results = Parallel(n_jobs=n_jobs, return_as="generator_unordered")(tagged)
    except ValueError as err:
        if "return_as" not in str(err):
            raise
        results = Parallel(n_jobs=n_jobs)(tagged)
    found = dict(track(results, len(jobs), desc, unit=unit, log_file=log_file, start=start))
    return [found[i] for i in range(len(jobs))]


def _numbered(index: int, function, args: tuple, kwargs: dict) -> tuple[int, object]:
    """``function(*args, **kwargs)`` with its place in the list of runs (for :func:`run_all`)."""
    return index, function(*args, **kwargs)


class EngineMissing(ImportError):
    """The chosen engine's package is not installed (the message says what to install)."""


class EngineUnreachable(ConnectionError):
    """Nothing answers at the cluster address given (the message names it and how to start one)."""


def require(backend: str, address: str | None = None) -> None:
    """Raise now, before any work, if ``backend``'s package is missing (:class:`EngineMissing`) or
    nothing listens at ``address`` (:class:`EngineUnreachable`)."""
    if backend in ("dask", "ray"):
        _import(backend)
        if address is not None:
            _check_address(backend, address)


def _check_address(backend: str, address: str) -> None:
    """Open and close a TCP connection to a ``host:port`` address (``tcp://``, ``tls://`` and
    ``ray://`` alike); addresses of other kinds (Ray's ``auto``, Dask's ``inproc://``) are left to
    the engine."""
    scheme, separator, rest = address.rpartition("://")
    if (separator and scheme not in ("tcp", "tls", "ray")) or address in ("auto", "local"):
        return
    host, colon, port = rest.rpartition(":")
    if not (colon and host and port.isdigit()):
        raise EngineUnreachable(f"{backend} address {address!r}: expected host:port (e.g. {_EXAMPLE[backend]})")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as err:
        raise _unreachable(backend, address, err.strerror or str(err)) from None


def _unreachable(backend: str, address: str, reason: str) -> EngineUnreachable:
    return EngineUnreachable(
        f"no {backend} cluster answers at {address} ({reason}): check the address, or start one with "
        f"`{_START[backend]}`"
    )


def _import(backend: str):
    try:
        if backend == "dask":
            import distributed

            return distributed
        import ray
        from ray.util.joblib import register_ray

        register_ray()
        return ray
    except ImportError as err:
        package = "dask[distributed]" if backend == "dask" else "ray"
        raise EngineMissing(f"--backend {backend} needs {package} ({err}); install it with {INSTALL}") from None


@contextlib.contextmanager
def parallel_backend(backend: str = "loky", address: str | None = None, workers: int | None = None) -> Iterator[str]:
    """Run joblib calls inside the block on ``backend``; yield a line saying where they run.

    Parameters
    ----------
    backend
        One of :data:`BACKENDS`.
    address
        ``dask``: the scheduler's address (``tcp://host:8786``); ``ray``: the cluster's address
        (``ray://host:10001``, or ``auto`` for a cluster started on this machine). ``None``
        starts a local cluster of ``workers`` processes, stopped at the end of the block.
    workers
        Processes of a local cluster (default: this machine's cores).
    """
    from joblib import parallel_config

    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if address is not None and backend not in ("dask", "ray"):
        raise ValueError(f"an address is for the dask and ray backends, not {backend!r}")
    workers = workers or os.cpu_count() or 1
    require(backend, address)
    if backend == "dask":
        distributed = _import("dask")
        with contextlib.ExitStack() as stack:
            if address is None:
                cluster = stack.enter_context(
                    distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True)
                )
                client = stack.enter_context(distributed.Client(cluster))
                where = f"a local Dask cluster of {workers} processes ({client.dashboard_link})"
            else:
                try:
                    client = stack.enter_context(distributed.Client(address, timeout=CONNECT_TIMEOUT_S))
                except Exception as err:  # a wrong address fails in many ways: refused, silent, another protocol
                    raise _unreachable("dask", address, f"{type(err).__name__}: {err}") from None
                where = f"the Dask cluster at {address} ({len(client.scheduler_info()['workers'])} workers)"
            with parallel_config(backend="dask"):
                yield where
    elif backend == "ray":
        ray = _import("ray")
        started = not ray.is_initialized()
        if started:
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
            else:
                ray.init(address=address, log_to_driver=False)
        try:
            where = f"a local Ray cluster of {workers} CPUs" if address is None else f"the Ray cluster at {address}"
            with parallel_config(backend="ray"):
                yield where
        finally:
            if started:
                ray.shutdown()
    else:
        with parallel_config(backend=backend):
            yield f"joblib's {backend} backend on this machine"
