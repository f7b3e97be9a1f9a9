"""What every compute back-end shares: the :class:`Backend` interface, the workers'
warm-up of the fast engine under a machine lock (:func:`warm_up_worker`, :func:`worker_info`),
the identity a worker must share with the client (:func:`runtime_identity`) and the tqdm
progress bar. :mod:`backends` (local processes, :func:`backends.make_backend`) and
:mod:`dask_backend` both build on it (``backends`` re-exports these names), so neither
imports the other at module level.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import sys
import tempfile
from pathlib import Path
from typing import Callable, Iterable

from floating_bridge_twin.core.errors import BackendError

__all__ = ['Backend', 'progress_bar', 'warm_up_worker', 'worker_info', 'runtime_identity',
           'use_cache_dir']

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


def use_cache_dir(path: str | os.PathLike) -> str:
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
    """Compile or load the fast engine's kernels in this process (``warm.warm_up``) from
    their cache directory (``cache_dir``, else numba's default:
    :func:`kernel_cache.numba_cache_dir`), under the machine lock of that directory
    while it holds no kernels of today's sources; returns and keeps
    :func:`runtime_identity` with the cache directory and pid."""
    global _WORKER_INFO
    if cache_dir is not None:
        use_cache_dir(cache_dir)
    from floating_bridge_twin.core.engines import kernel_cache
    where = kernel_cache.numba_cache_dir()
    lock = (contextlib.nullcontext() if _cache_is_warm(where, kernel_cache)
            else _machine_lock(where))
    with lock:
        kernel_cache.drop_stale_cache(cache_dir=where)
        from floating_bridge_twin.core.engines.warm import warm_up
        warm_up()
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
