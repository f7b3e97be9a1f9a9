"""The ``dask`` back-end of :mod:`backends`: tasks as futures on a Dask cluster.

Without an address, a ``distributed.LocalCluster`` of worker processes (one thread each)
is started here and shut down by :meth:`DaskBackend.close`; with one, the client attaches
to that running scheduler (``dask scheduler``, with workers from ``dask worker``). A
worker plugin, registered before the first tasks and run again on every worker that
joins later, checks that the worker runs the same package sources, numpy and numba as
this process (else the results could differ) and, when asked, warms the fast engine up
(:func:`backend_base.warm_up_worker`). Imports ``distributed``; :mod:`backends` imports this
module only when the ``dask`` back-end is asked for (an optional heavy dependency).
"""

from __future__ import annotations

import logging
import os

from distributed import Client, LocalCluster, as_completed
from distributed.diagnostics.plugin import WorkerPlugin

from floating_bridge_twin.analysis.backend_base import (Backend, progress_bar, runtime_identity,
                                                        warm_up_worker, worker_info)
from floating_bridge_twin.core.errors import BackendError

__all__ = ['DaskBackend', 'WorkerSetup']


class WorkerSetup(WorkerPlugin):
    """On each worker: refuse a worker whose :func:`runtime_identity` differs from the
    client's; with ``warm_up``, :func:`warm_up_worker` (numba cache ``cache_dir``)."""

    name = 'floating-bridge-twin-setup'
    idempotent = False          # registering again replaces it and runs setup again

    def __init__(self, identity: dict, warm_up: bool, cache_dir: str | None):
        self.identity = identity
        self.warm_up = warm_up
        self.cache_dir = cache_dir

    def setup(self, worker) -> None:
        mine = runtime_identity()
        diff = {k: (v, mine.get(k)) for k, v in self.identity.items() if mine.get(k) != v}
        if diff:
            raise BackendError(
                f'dask worker {worker.address}: not the client\'s code, so its results could '
                'differ: ' + '; '.join(f'{k} client {a} worker {b}' for k, (a, b) in
                                       sorted(diff.items())))
        if self.warm_up:
            warm_up_worker(self.cache_dir)


class DaskBackend(Backend):
    """Tasks on a Dask cluster: the scheduler at ``address`` (``tcp://HOST:PORT``), or a
    LocalCluster of ``workers`` processes (default: all cores) started here.
    ``cache_dir``: the workers' numba cache (a LocalCluster's workers get it as
    ``NUMBA_CACHE_DIR`` in their environment)."""

    name = 'dask'

    def __init__(self, address: str | None = None, *, workers: int | None = None,
                 cache_dir: str | None = None, timeout_s: float = 30.0):
        self.cache_dir = None if cache_dir is None else os.path.abspath(cache_dir)
        self._cluster = None
        self._setup: tuple | None = None
        where = address or 'a new LocalCluster'
        try:
            if address is None:
                env = {'NUMBA_CACHE_DIR': self.cache_dir} if self.cache_dir else {}
                self._cluster = LocalCluster(
                    n_workers=workers or os.cpu_count() or 1, threads_per_worker=1,
                    processes=True, dashboard_address=None, silence_logs=logging.ERROR,
                    env=env)
                self.client = Client(self._cluster, timeout=timeout_s)
            else:
                self.client = Client(address, timeout=timeout_s)
                self.client.wait_for_workers(1, timeout=timeout_s)
        except (OSError, TimeoutError) as err:
            self.close()
            raise BackendError(f'backend dask: {where}: no scheduler with a worker within '
                               f'{timeout_s:g} s ({type(err).__name__}: {err})') from err
        self.address = self.client.scheduler.address

    def _prepare(self, warm_up: bool) -> None:
        """Register :class:`WorkerSetup` (once per kind of setup)."""
        want = (warm_up, self.cache_dir)
        if self._setup == want or (self._setup and self._setup[0] and not warm_up):
            return
        self.client.register_plugin(WorkerSetup(runtime_identity(), warm_up, self.cache_dir))
        self._setup = want

    def workers_info(self) -> dict:
        """Worker address -> its :func:`warm_up_worker` result (None if not warmed up)."""
        return self.client.run(worker_info)

    def map(self, fn, tasks, *, warm_up=False, desc='tasks', progress=None) -> list:
        tasks = list(tasks)
        self._prepare(warm_up)
        futs = self.client.map(fn, tasks, pure=False)
        try:
            with progress_bar(len(futs), desc, progress) as bar:
                for f in as_completed(futs):
                    if f.status == 'error':
                        f.result()                  # raises the task's own exception
                    bar.update(1)
            return self.client.gather(futs)
        finally:
            self.client.cancel([f for f in futs if not f.done()])

    def close(self) -> None:
        client = getattr(self, 'client', None)
        if client is not None:
            client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None
