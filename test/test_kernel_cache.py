"""The fast kernels' numba cache is dropped when any kernel source changes.

Proves :func:`kernel_cache.drop_stale_cache` deletes every cached ``fast_*`` kernel
(``.nbi`` index and ``.nbc`` data) when one ``fast_*.py`` source changes, keeps them when
nothing changed, leaves other cache files alone, and that the package's own cache
directory carries the stamp of today's sources after import.
"""

from pathlib import Path

from floating_bridge_twin.core.engines import kernel_cache as kc


def _tree(tmp_path: Path) -> tuple[Path, Path]:
    src = tmp_path / 'engines'
    cache = src / '__pycache__'
    cache.mkdir(parents=True)
    (src / 'fast_a.py').write_text('def a():\n    return 1\n')
    (src / 'fast_b.py').write_text('def b():\n    return 2\n')
    return src, cache


def _cached(cache: Path) -> list[str]:
    for name in ('fast_a.a-1.py311.nbi', 'fast_a.a-1.py311.1.nbc', 'fast_b.b-1.py311.nbi'):
        (cache / name).write_bytes(b'x')
    (cache / 'other.cpython-311.pyc').write_bytes(b'y')
    return sorted(p.name for p in cache.iterdir())


def test_edit_of_one_kernel_module_drops_all_cached_kernels(tmp_path):
    src, cache = _tree(tmp_path)
    kc.drop_stale_cache(src, cache)                 # first sight: stamp written
    _cached(cache)
    assert kc.drop_stale_cache(src, cache) is False
    assert len(list(cache.glob('fast_*.nb*'))) == 3
    (src / 'fast_b.py').write_text('def b():\n    return 3\n')
    assert kc.drop_stale_cache(src, cache) is True
    assert list(cache.glob('fast_*.nb*')) == []
    assert (cache / 'other.cpython-311.pyc').exists()
    assert (cache / kc.STAMP_NAME).read_text() == kc.sources_digest(src)
    _cached(cache)
    assert kc.drop_stale_cache(src, cache) is False  # unchanged sources keep the cache


def test_digest_covers_names_and_bytes(tmp_path):
    src, _ = _tree(tmp_path)
    d0 = kc.sources_digest(src)
    (src / 'fast_a.py').rename(src / 'fast_c.py')
    assert kc.sources_digest(src) != d0
    (src / 'not_a_kernel.py').write_text('x = 1\n')
    d1 = kc.sources_digest(src)
    assert kc.sources_digest(src) == d1


def test_package_cache_is_stamped_with_todays_sources():
    import floating_bridge_twin.core.engines as eng
    src = Path(eng.__file__).resolve().parent
    stamp = src / '__pycache__' / kc.STAMP_NAME
    assert stamp.read_text() == kc.sources_digest(src)


def test_cache_ready_only_with_todays_kernels_of_every_module(tmp_path):
    """cache_ready (which decides the compile notice) is False with no stamp, with a stamp
    of other sources, or with a module lacking a cached kernel for this Python; True once
    the stamp is today's and every fast_*.py module has an index for this Python."""
    import sys
    src, cache = _tree(tmp_path)
    assert kc.cache_ready(src, cache) is False                   # nothing cached
    kc.drop_stale_cache(src, cache)                              # stamp of today's sources
    tag = f'py{sys.version_info.major}{sys.version_info.minor}'
    (cache / f'fast_a.a-1.{tag}.nbi').write_bytes(b'x')
    assert kc.cache_ready(src, cache) is False                   # fast_b not cached
    (cache / 'fast_b.b-1.py27.nbi').write_bytes(b'x')
    assert kc.cache_ready(src, cache) is False                   # another Python's
    (cache / f'fast_b.b-1.{tag}.nbi').write_bytes(b'x')
    assert kc.cache_ready(src, cache) is True
    (src / 'fast_b.py').write_text('def b():\n    return 4\n')
    assert kc.cache_ready(src, cache) is False                   # edited since


def test_numba_cache_dir_follows_numba_cache_dir_variable(tmp_path, monkeypatch):
    """With NUMBA_CACHE_DIR set, numba_cache_dir() is the directory numba's own
    UserProvidedCacheLocator picks for the step kernel (so the staleness check and the
    workers' warm-up see the shared cache), and drop_stale_cache() stamps it there;
    unset, it is the package's __pycache__."""
    import inspect

    import numba
    from numba.core.caching import UserProvidedCacheLocator

    from floating_bridge_twin.core.engines.fast_step_kernel import step_kernel
    src = Path(inspect.getfile(step_kernel.py_func)).parent
    assert kc.numba_cache_dir() == src / '__pycache__'
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path))
    monkeypatch.setattr(numba.config, 'CACHE_DIR', str(tmp_path))
    loc = UserProvidedCacheLocator.from_function(step_kernel.py_func,
                                                 inspect.getfile(step_kernel.py_func))
    assert kc.numba_cache_dir() == Path(loc.get_cache_path())
    assert kc.numba_cache_dir().parent == tmp_path
    kc.drop_stale_cache()
    assert (kc.numba_cache_dir() / kc.STAMP_NAME).read_text() == kc.sources_digest(src)
