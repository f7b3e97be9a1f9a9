"""Compute back-ends for sweeps and studies: one ``map`` of a pure, picklable function
over a list of tasks, results in task order, whichever machine computed them.

- ``local`` (:class:`LocalBackend`, the default): this machine's processes
  (:class:`concurrent.futures.ProcessPoolExecutor`), or this process for one worker.
- ``dask`` (:class:`floating_bridge_twin.analysis.dask_backend.DaskBackend`): the workers
  of a Dask cluster, a ``distributed.LocalCluster`` started here or a running scheduler
  given by address. ``distributed`` is imported only when this back-end is asked for.

A task is computed by the same function on the same inputs with single-threaded,
fixed-step code, so every back-end returns the same results bit for bit (the Dask
back-end checks that its workers run the same package sources, numpy and numba as
this process). With ``warm_up`` every worker compiles or loads the fast engine's
kernels once before its first task (:func:`warm_up_worker`): the workers of one machine
take turns on a file lock, so a cold numba cache is compiled by one of them and loaded
by the others; ``cache_dir`` gives numba a cache directory (``NUMBA_CACHE_DIR``) shared
by every worker that sees it. A tqdm progress bar on stderr counts finished tasks
(``progress=None``: only on a terminal).
"""

from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait

from floating_bridge_twin.analysis.backend_base import (Backend, progress_bar, runtime_identity,
                                                        use_cache_dir, warm_up_worker,
                                                        worker_info)
from floating_bridge_twin.core.errors import BackendError, InputError

__all__ = ['BACKENDS', 'Backend', 'LocalBackend', 'make_backend', 'parse_address',
           'progress_bar', 'warm_up_worker', 'worker_info', 'runtime_identity']

#: Back-end names (``--backend``).
BACKENDS = ('local', 'dask')


class LocalBackend(Backend):
    """This machine's processes: ``workers`` (default: all cores) processes, one task at a
    time each; one worker (or one task) runs in this process."""

    name = 'local'

    def __init__(self, workers: int | None = None, *, cache_dir: str | None = None):
        self.workers = _workers(workers)
        # set here, so the forked workers inherit it with the rest of this process
        self.cache_dir = None if cache_dir is None else use_cache_dir(cache_dir)

    def map(self, fn, tasks, *, warm_up=False, desc='tasks', progress=None) -> list:
        tasks = list(tasks)
        n = min(self.workers or os.cpu_count() or 1, len(tasks))
        with progress_bar(len(tasks), desc, progress) as bar:
            if n <= 1:
                out = []
                for t in tasks:
                    out.append(fn(t))
                    bar.update(1)
                return out
            # forked workers inherit this process's loaded kernels; spawned ones load
            # them from the cache (initializer)
            forked = multiprocessing.get_start_method() == 'fork'
            if warm_up and forked:
                warm_up_worker()
            ex = ProcessPoolExecutor(max_workers=n, initializer=(
                warm_up_worker if warm_up and not forked else None))
            try:
                futs = [ex.submit(fn, t) for t in tasks]
                pending = set(futs)
                while pending:
                    done, pending = wait(pending, return_when=FIRST_EXCEPTION)
                    bar.update(len(done))
                    for f in done:
                        f.result()                  # raises the first failed task's error
                return [f.result() for f in futs]
            finally:
                ex.shutdown(wait=True, cancel_futures=True)


def _workers(workers) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f'workers: {workers!r} must be a positive integer (processes)')
    return workers


def parse_address(address: str) -> str:
    """``HOST:PORT`` or ``PROTOCOL://HOST:PORT`` of a Dask scheduler as a Dask address
    (``tcp://`` by default); InputError naming ``address`` otherwise."""
    text = str(address).strip()
    proto, sep, rest = text.partition('://')
    if not sep:
        proto, rest = 'tcp', text
    host, _, port = rest.rpartition(':')
    try:
        p = int(port)
    except ValueError:
        p = 0
    if not proto or not host or not 0 < p < 65536:
        raise InputError(f'address: {address!r} is not HOST:PORT of a Dask scheduler '
                         '(for example 10.0.0.5:8786)')
    return f'{proto}://{host}:{p}'


def make_backend(name: str = 'local', *, address: str | None = None,
                 workers: int | None = None, cache_dir: str | None = None,
                 timeout_s: float = 30.0) -> Backend:
    """The back-end ``name`` (:data:`BACKENDS`): ``local`` with ``workers`` processes;
    ``dask`` on the scheduler at ``address`` (waiting up to ``timeout_s`` s for it and a
    worker), or without one on a LocalCluster of ``workers`` processes started here.
    ``cache_dir``: the workers' numba cache directory."""
    if name not in BACKENDS:
        raise InputError(f'backend: {name!r} is not one of {", ".join(BACKENDS)}')
    workers = _workers(workers)
    if name == 'local':
        if address is not None:
            raise InputError(f'address: {address!r} is for --backend dask only')
        return LocalBackend(workers, cache_dir=cache_dir)
    if address is not None:
        address = parse_address(address)
        if workers is not None:
            raise InputError(f'workers: {workers} with address {address}: the cluster '
                             'there has its own workers (start them with `dask worker`)')
    if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise InputError(f'timeout_s: {timeout_s!r} must be a positive number of seconds')
    try:
        from floating_bridge_twin.analysis.dask_backend import DaskBackend
    except ImportError as err:
        raise BackendError(f'backend dask: {err} (pip install dask distributed)') from err
    return DaskBackend(address, workers=workers, cache_dir=cache_dir, timeout_s=timeout_s)
