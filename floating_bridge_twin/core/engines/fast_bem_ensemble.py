"""The ``hydro.model: bem`` ensemble kernel (numba, ``cache=True``): M bridges of one
topology under the BEM water, each with its own state, radiation memory state, vehicles and
parameter vector, advanced by one step in one compiled call.

Each member takes exactly the step of :func:`fast_bem.bem_kernel` (the same compiled
function, called with the member's own rows), so a member's result is :func:`fast.step`'s
on a State of the model built with that member's parameters, bit for bit
(test/test_ensemble_bem.py). What the members share is what the database fixes: A_inf,
the realisation's discrete-time poles e, g and direct term D0 (so A_inf + D0), the
memory force's banded weights W, row, R, and the waterplane height zeta (the draft; the
database is computed at one draft, so the pontoon mass is shared too). What each member
has of its own: q, dq, the hinge stops, the radiation state z (2N, r) complex, its
vehicles, and its parameter vector (hinge play, damping ratios).

The mass matrix ``Mq(q) + G(q)^T (A_inf + D0) G(q)`` depends on the member's
configuration, so its dense factorisation is per member, and the per-member cost is that
of one bem step (benchmarks/README.md, bench_estimator_bem.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_bem import bem_kernel
from floating_bridge_twin.core.engines.fast_common import commit_member
from floating_bridge_twin.core.engines.fast_layout import OK

__all__ = ['bem_ensemble_kernel']


@njit(cache=True)
def bem_ensemble_kernel(par, zeta, q, dq, side, imp, z, veh, nveh, t, steps, dt, A_inf,
                        A_eff, D0, W, row, R, e, g, status):
    """One step dt (s) of every member, in place: par (M, N_PARAMS); zeta the waterplane
    height in the pontoon frame (m); q, dq (M, n); side (M, N-1) int8 (read as the warm
    start, then the new sides); imp (M, N-1) N m s; z (M, 2N, r) complex the radiation
    states; veh (M, K, 5) vehicle tables (rows ``0..nveh[m]-1`` real, advanced as
    :func:`fast_common.advance_vehicles`); t (M,) s, steps (M,) int64; A_inf, A_eff,
    D0 (2N, 2N), W, row, R, e, g the shared water (:func:`fast_bem.bem_kernel`). Writes
    each member's status code into status (M,) int8 (0: stepped; else its state is
    untouched). Returns the number of failed members."""
    M, n = q.shape
    h = side.shape[1]
    q_out = np.empty(n)
    dq_out = np.empty(n)
    side_out = np.empty(h, dtype=np.int8)
    imp_out = np.empty(h)
    z_out = np.empty_like(z[0])
    failed = 0
    for m in range(M):
        k = nveh[m]
        st = bem_kernel(par[m], zeta, q[m], dq[m], side[m], veh[m, :k], dt, A_inf, A_eff,
                        D0, W, row, R, z[m], e, g, q_out, dq_out, side_out, imp_out, z_out)
        status[m] = st
        if st != OK:
            failed += 1
            continue
        z[m] = z_out
        commit_member(m, k, dt, q, dq, side, imp, veh, t, steps, q_out, dq_out, side_out,
                      imp_out)
    return failed
