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

import contextlib
import functools
import hashlib
import multiprocessing
import os
import sys
import tempfile
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Callable, Iterable

from floating_bridge_twin.core.errors import BackendError, InputError

__all__ = ['BACKENDS', 'Backend', 'LocalBackend', 'make_backend', 'parse_address',
           'progress_bar', 'warm_up_worker', 'worker_info', 'runtime_identity']

#: Back-end names (``--backend``).
BACKENDS = ('local', 'dask')
_PKG_DIR = Path(__file__).resolve().parent.parent
#: This process's warm-up result (:func:`warm_up_worker`), read by :func:`worker_info`.
_WORKER_INFO: dict | None = None


def progress_bar(total: int, desc: str, progress: bool | None):
    """A tqdm bar on stderr counting ``total`` tasks; ``progress`` None: shown only when
    stderr is a terminal; True/False: always/never."""
    from tqdm import tqdm
    return tqdm(total=total, desc=desc, unit='run', file=sys.stderr, dynamic_ncols=True,
                disable=None if progress is None else not progress)


def runtime_identity() -> dict:
    """What must be equal on every worker for bit-identical results: a SHA-256 over the
    package's Python sources (names and bytes), and the numpy and numba versions; taken
    once per process (the code it has loaded, not files edited since)."""
    return dict(_identity())


@functools.lru_cache(maxsize=1)
def _identity() -> tuple:
    import numpy
    h = hashlib.sha256()
    for p in sorted(_PKG_DIR.rglob('*.py')):
        if '__pycache__' not in p.parts:
            h.update(p.relative_to(_PKG_DIR).as_posix().encode())
            h.update(p.read_bytes())
    try:
        from importlib.metadata import version
        numba = version('numba')
    except Exception:                                   # noqa: BLE001 - metadata absent
        numba = 'unknown'
    return (('package_sha256', h.hexdigest()), ('numpy', numpy.__version__), ('numba', numba))


def _use_cache_dir(path: str | os.PathLike) -> str:
    """Point numba's cache of this process at ``path`` (``NUMBA_CACHE_DIR``, and numba's
    config if numba is imported); the fast kernels must not be loaded yet from elsewhere."""
    path = os.path.abspath(os.fspath(path))
    current = os.environ.get('NUMBA_CACHE_DIR', '')
    if 'floating_bridge_twin.core.engines.fast' in sys.modules and (
            not current or os.path.abspath(current) != path):
        raise BackendError(
            f'cache_dir: {path!r}: the compiled engine is already loaded in process '
            f'{os.getpid()} (NUMBA_CACHE_DIR={current!r}); give the directory before the '
            'first crossing, or set NUMBA_CACHE_DIR where the worker starts')
    try:
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise BackendError(f'cache_dir: cannot create {path!r}: {err}') from err
    os.environ['NUMBA_CACHE_DIR'] = path
    numba = sys.modules.get('numba')
    if numba is not None:
        numba.config.CACHE_DIR = path
    return path


@contextlib.contextmanager
def _machine_lock(cache_dir: Path):
    """An exclusive lock shared by this machine's processes that use ``cache_dir``
    (a file in the temporary directory; no lock where ``fcntl`` is missing)."""
    try:
        import fcntl
    except ImportError:                                 # not POSIX: no lock
        yield
        return
    tag = hashlib.sha1(str(cache_dir).encode()).hexdigest()[:16]
    with open(Path(tempfile.gettempdir()) / f'floating_bridge_twin-kernels-{tag}.lock',
              'a') as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _cache_is_warm(where: Path, kernel_cache) -> bool:
    """The cache holds kernels of today's sources (then the workers load them side by
    side; a cold cache is compiled by one worker of the machine at a time)."""
    try:
        stamp = (where / kernel_cache.STAMP_NAME).read_text()
    except OSError:
        return False
    src = Path(kernel_cache.__file__).resolve().parent
    return stamp == kernel_cache.sources_digest(src) and any(where.glob('fast_*.nbi'))


def warm_up_worker(cache_dir: str | os.PathLike | None = None) -> dict:
    """Compile or load the fast engine's kernels in this process (``fast.warm_up``) from
    their cache directory (``cache_dir``, else numba's default:
    :func:`kernel_cache.numba_cache_dir`), under the machine lock of that directory
    while it holds no kernels of today's sources; returns and keeps
    :func:`runtime_identity` with the cache directory and pid."""
    global _WORKER_INFO
    if cache_dir is not None:
        _use_cache_dir(cache_dir)
    from floating_bridge_twin.core.engines import kernel_cache
    where = kernel_cache.numba_cache_dir()
    lock = (contextlib.nullcontext() if _cache_is_warm(where, kernel_cache)
            else _machine_lock(where))
    with lock:
        kernel_cache.drop_stale_cache(cache_dir=where)
        from floating_bridge_twin.core.engines import fast
        fast.warm_up()
    _WORKER_INFO = {**runtime_identity(), 'cache_dir': str(where), 'pid': os.getpid()}
    return _WORKER_INFO


def worker_info() -> dict | None:
    """This process's :func:`warm_up_worker` result (None before it ran)."""
    return _WORKER_INFO


class Backend:
    """A place to run tasks: :meth:`map`, then :meth:`close` (or use it as a context)."""

    name = ''

    def map(self, fn: Callable, tasks: Iterable, *, warm_up: bool = False,
            desc: str = 'tasks', progress: bool | None = None) -> list:
        """``[fn(t) for t in tasks]`` on the back-end's workers, in task order; ``fn`` must
        be picklable and pure. ``warm_up``: the fast kernels are ready on every worker
        before its first task. A task's exception is raised here, the rest cancelled."""
        raise NotImplementedError

    def close(self) -> None:
        """Release the workers (a cluster this back-end started is shut down)."""

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class LocalBackend(Backend):
    """This machine's processes: ``workers`` (default: all cores) processes, one task at a
    time each; one worker (or one task) runs in this process."""

    name = 'local'

    def __init__(self, workers: int | None = None, *, cache_dir: str | None = None):
        self.workers = _workers(workers)
        # set here, so the forked workers inherit it with the rest of this process
        self.cache_dir = None if cache_dir is None else _use_cache_dir(cache_dir)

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
