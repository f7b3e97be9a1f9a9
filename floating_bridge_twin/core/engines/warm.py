"""Compile (or load from numba's cache) every fast kernel once, before a real-time tick needs it.

:func:`warm_up` runs the step of :mod:`fast`, the compiled crossing of :mod:`fast_crossing`,
the O(N) helpers and the ensembles (:mod:`ensemble`; with ``bem=True`` also
:mod:`fast_bem` and :mod:`ensemble_bem`) on a tiny bridge. It stands above all of them
(they import none of it), so the engine modules import each other in one direction only.
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.engines import ensemble, ensemble_bem, fast, fast_bem
from floating_bridge_twin.core.engines.fast_crossing import CompiledCrossing
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

__all__ = ['warm_up']


def warm_up(*, bem: bool = False) -> None:
    """Compile (or load from numba's cache) every kernel once, on a tiny bridge, with
    the argument types the node and ``simulate`` pass (the step, the compiled crossing
    loop of :mod:`fast_crossing`, the O(N) helpers; ``test/test_fast_crossing.py``
    checks that a run adds no signature after it); ``bem=True`` also the
    ``hydro.model: bem`` step and its ensemble (:mod:`fast_bem`, :mod:`fast_bem_ensemble`; loading its cache takes a few seconds,
    so a coefficient-model process does not pay it)."""
    m = BridgeModel(pontoons=3, vehicle_footprint=0.0, hinge_play=1e-3)
    s = equilibrium_state(m, vehicle_x=-0.001, vehicle_speed=10.0)
    for _ in range(3):
        fast.step(m, s)
    n = m.n_coordinates
    run = CompiledCrossing(m, s.copy(), node_x=np.arange(n) * m.pontoon_length,
                           half_footprint_m=0.0, accumulation=np.zeros(n),
                           accumulation_time=np.full(n, np.nan), minimum=np.full(n, np.inf),
                           maximum=np.full(n, -np.inf), t_hist=np.empty(3),
                           x_hist=np.empty(3), d_hist=np.empty((3, n)), keep_history=True)
    run.advance(1, 3)
    fast.rhs(m, s.q, s.dq)
    fast.solve_mass(m, s.q, np.ones(m.n_coordinates))
    fast.project_velocity(m, s.q, s.dq + 1.0, pdas_rounds=0)
    fast.inverse_mass_diagonal(m, s.q)
    ensemble.warm_up()
    if bem:
        fast_bem.warm_up()
        ensemble_bem.warm_up()
