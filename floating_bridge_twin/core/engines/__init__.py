"""Step engines: ``reference`` (dense, Mq by the homogeneous matrix method) and ``fast``
(numba, O(N)), same physics, behind one ``step(model, state)`` that follows
``model.engine``. Importing this package or ``reference`` does not import numba.
"""

from __future__ import annotations

from importlib import import_module

__all__ = ['step', 'ENGINES']

#: ``solver.engine`` value -> module (under this package) whose ``step`` takes the step.
ENGINES = {'reference': 'reference', 'fast': 'fast'}
_STEP: dict = {}


def _load(engine: str):
    fn = import_module(f'{__name__}.{ENGINES[engine]}').step
    _STEP[engine] = fn
    return fn


def step(model, state, dt: float | None = None):
    """Advance ``state`` in place by one fixed step dt (s, default ``model.dt``) with the
    engine ``model.engine`` names; returns the state. The engine's module is imported on
    its first step (so a reference-only run never imports numba)."""
    fn = _STEP.get(model.engine)
    if fn is None:
        fn = _load(model.engine)
    return fn(model, state, dt)
