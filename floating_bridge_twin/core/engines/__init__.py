"""Step engines: ``reference`` (dense, Mq by the homogeneous matrix method) and ``fast``
(numba, O(N), its kernels in the ``fast_*`` modules), same physics, behind one
``step(model, state)`` that follows ``model.engine``; both end a step with
:func:`commit`. Importing this package or ``reference`` does not import numba.
"""

from __future__ import annotations

import sys
import time
from importlib import import_module

from floating_bridge_twin.core.engines.kernel_cache import (COEFFICIENT_MODULES, cache_ready,
                                                          drop_stale_cache)
from floating_bridge_twin.core.engines.state_commit import commit

__all__ = ['step', 'commit', 'ENGINES', 'ensure_loaded']

#: ``solver.engine`` value -> module (under this package) whose ``step`` takes the step.
ENGINES = {'reference': 'reference', 'fast': 'fast'}
_STEP: dict = {}

drop_stale_cache()


#: The notice printed (stderr) before the fast kernels compile on first use.
COMPILE_NOTICE = ('floating_bridge_twin: compiling the fast engine (numba, first use after '
                  'an install or an edit; 10-35 s, cached for later runs) ...')


def _load(engine: str):
    mod = import_module(f'{__name__}.{ENGINES[engine]}')
    if engine == 'fast' and cache_ready(modules=COEFFICIENT_MODULES) is False:
        # every kernel compiles now, in one go, under a one-line notice (stderr); the
        # check leaves out the bem kernels, which warm.warm_up() does not compile (with them
        # in, a process that never ran bem water printed the notice and ran the whole
        # warm-up at every start)
        t0 = time.perf_counter()
        sys.stderr.write(COMPILE_NOTICE)
        sys.stderr.flush()
        try:
            from floating_bridge_twin.core.engines.warm import warm_up   # numba: at first use
            warm_up()
        finally:
            sys.stderr.write(f' done in {time.perf_counter() - t0:.1f} s\n')
            sys.stderr.flush()
    _STEP[engine] = mod.step
    return mod.step


def ensure_loaded(engine: str) -> None:
    """Import the engine ``engine`` names now, as its first step would (for ``fast``:
    the kernels compile, or load from numba's cache, under the one-line notice)."""
    if engine not in _STEP:
        _load(engine)


def step(model, state, dt: float | None = None):
    """Advance ``state`` in place by one fixed step dt (s, default ``model.dt``) with the
    engine ``model.engine`` names; returns the state. The engine's module is imported on
    its first step (so a reference-only run never imports numba)."""
    fn = _STEP.get(model.engine)
    if fn is None:
        fn = _load(model.engine)
    return fn(model, state, dt)
