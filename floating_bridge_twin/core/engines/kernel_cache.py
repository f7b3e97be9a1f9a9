"""Keeps numba's on-disk cache of the fast kernels consistent with their sources.

numba checks a cached kernel only against the file that defines it, not against the
kernels it calls from the other ``fast_*`` modules: after an edit of ``fast_sweep.py``
the cached ``fast_qp`` kernels would still run the old sweep. :func:`drop_stale_cache`
hashes all ``fast_*.py`` sources together and deletes every cached ``fast_*`` kernel
when the hash differs from the one stored beside the cache, so an edit of any kernel
module recompiles all of them. :func:`numba_cache_dir` is the directory numba caches
the kernels in: under ``NUMBA_CACHE_DIR`` when that is set (a cache shared by the
workers of a cluster), else the package's ``__pycache__``. :func:`cache_ready` says
whether the first fast step will load the kernels (about 0.6 s) or compile them
(10-35 s: the engine then prints a one-line notice). Imports no numba (the
reference engine stays numba-free).
"""

from __future__ import annotations

import hashlib
import os
import sys
from pathlib import Path

__all__ = ['drop_stale_cache', 'numba_cache_dir', 'sources_digest', 'cache_ready',
           'STAMP_NAME', 'COEFFICIENT_MODULES', 'BEM_MODULES']

#: The kernel modules the coefficient-water fast engine runs (``warm.warm_up()`` compiles
#: them all); ``hydro.model: bem`` adds :data:`BEM_MODULES` (``warm.warm_up(bem=True)``).
COEFFICIENT_MODULES = ('fast_common', 'fast_crossing', 'fast_ensemble', 'fast_layout', 'fast_loads', 'fast_qp',
                       'fast_step_kernel', 'fast_sweep')
BEM_MODULES = ('fast_bem', 'fast_bem_ensemble', 'fast_dense')

#: File (in the cache directory) holding the digest the cached kernels were built from.
STAMP_NAME = 'fast_kernels.sources.sha256'


def sources_digest(src_dir: Path) -> str:
    """SHA-256 (hex) over the names and bytes of ``src_dir/fast_*.py``, in name order."""
    h = hashlib.sha256()
    for p in sorted(src_dir.glob('fast_*.py')):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def numba_cache_dir(src_dir: Path | None = None) -> Path:
    """Where numba caches the kernels of ``src_dir`` (default: this package): with the
    environment variable ``NUMBA_CACHE_DIR`` set, ``$NUMBA_CACHE_DIR/<dir>_<sha1 of the
    source directory's absolute path>`` (numba's ``UserProvidedCacheLocator``; numba
    reads the variable when it is imported), else ``src_dir/__pycache__``. The hash is of
    the path as imported (numba's ``os.path.abspath`` of the module file, symlinks kept)."""
    sub = os.path.abspath(os.path.dirname(__file__) if src_dir is None else src_dir)
    root = os.environ.get('NUMBA_CACHE_DIR', '')
    if not root:
        return Path(sub) / '__pycache__'
    return Path(root) / f'{os.path.basename(sub)}_{hashlib.sha1(sub.encode()).hexdigest()}'


def drop_stale_cache(src_dir: Path | None = None, cache_dir: Path | None = None) -> bool:
    """Delete the cached ``fast_*`` kernels in ``cache_dir`` (default: :func:`numba_cache_dir`,
    numba's place for them) if the sources changed since they were cached; returns True
    when it deleted. A read-only install (numba then caches in its user directory, and
    the sources cannot change) is left alone."""
    src_dir = Path(__file__).resolve().parent if src_dir is None else Path(src_dir)
    cache_dir = numba_cache_dir(src_dir) if cache_dir is None else Path(cache_dir)
    digest = sources_digest(src_dir)
    stamp = cache_dir / STAMP_NAME
    try:
        if stamp.read_text() == digest:
            return False
    except OSError:
        pass
    dropped = False
    try:
        for f in list(cache_dir.glob('fast_*.nbi')) + list(cache_dir.glob('fast_*.nbc')):
            f.unlink(missing_ok=True)
            dropped = True
        cache_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
    except OSError:
        pass
    return dropped


def cache_ready(src_dir: Path | None = None, cache_dir: Path | None = None,
                modules=None) -> bool | None:
    """True if numba's cache in ``cache_dir`` (default: the package's ``__pycache__``)
    holds kernels of today's sources (the stamp matches) for every ``fast_*.py`` module
    (or every module named in ``modules``, e.g. :data:`COEFFICIENT_MODULES`), for this
    Python (``.py311.nbi``): the first step loads them. False: it compiles.
    The default directory is :func:`numba_cache_dir` (``NUMBA_CACHE_DIR`` honoured).
    None: unknown (a read-only install without ``NUMBA_CACHE_DIR``: numba then caches
    in a directory of its own)."""
    src_dir = Path(__file__).resolve().parent if src_dir is None else Path(src_dir)
    if cache_dir is None:
        if not os.environ.get('NUMBA_CACHE_DIR') and not os.access(src_dir, os.W_OK):
            return None
        cache_dir = numba_cache_dir(src_dir)
    cache_dir = Path(cache_dir)
    try:
        if (cache_dir / STAMP_NAME).read_text() != sources_digest(src_dir):
            return False
    except OSError:
        return False
    tag = f'py{sys.version_info.major}{sys.version_info.minor}'
    names = [p.stem for p in src_dir.glob('fast_*.py')] if modules is None else list(modules)
    return all(any(cache_dir.glob(f'{name}.*.{tag}.nbi')) for name in names)
