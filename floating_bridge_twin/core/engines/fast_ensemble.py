"""The fast engine's ensemble kernel (numba, ``cache=True``): M bridges of one topology,
each with its own state, vehicles and parameter vector, advanced by one step in one
compiled call. Each member takes exactly the step of :func:`fast_step_kernel.step_kernel`
(:func:`fast_step_kernel.step_in_workspace` on one workspace allocated per call, not per
member), then its vehicles move as :func:`floating_bridge_twin.core.engines.commit` moves
them; a member whose step fails keeps its state and reports its status code.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_layout import OK, workspace
from floating_bridge_twin.core.engines.fast_step_kernel import step_in_workspace

__all__ = ['ensemble_kernel']


@njit(cache=True)
def ensemble_kernel(par, q, dq, side, imp, veh, nveh, t, steps, dt, status, stats):
    """One step dt (s) of every member, in place: par (M, N_PARAMS); q, dq (M, n);
    side (M, N-1) int8 (read as the warm start, then the new sides); imp (M, N-1) N m s;
    veh (M, K, 5) vehicle tables (rows ``0..nveh[m]-1`` real), each row advanced by
    ``x += v dt + a dt^2 / 2``, ``v += a dt``; t (M,) s, steps (M,) int64. Writes the
    status code of each member into status (M,) int8 (0: stepped; else untouched); adds
    the QP sweeps to stats (2,) int64. Returns the number of failed members."""
    M, n = q.shape
    h = side.shape[1]
    wf, w6, w3, wb, wi = workspace(n)
    q_out = np.empty(n)
    dq_out = np.empty(n)
    side_out = np.empty(h, dtype=np.int8)
    imp_out = np.empty(h)
    failed = 0
    for m in range(M):
        k = nveh[m]
        st = step_in_workspace(par[m], q[m], dq[m], side[m], veh[m, :k], dt, q_out, dq_out,
                               side_out, imp_out, stats, wf, w6, w3, wb, wi)
        status[m] = st
        if st != OK:
            failed += 1
            continue
        for i in range(n):
            q[m, i] = q_out[i]
            dq[m, i] = dq_out[i]
        for j in range(h):
            side[m, j] = side_out[j]
            imp[m, j] = imp_out[j]
        for r in range(k):
            x = veh[m, r, 0]
            v = veh[m, r, 1]
            a = veh[m, r, 2]
            veh[m, r, 0] = x + v * dt + 0.5 * a * dt * dt
            veh[m, r, 1] = v + a * dt
        t[m] = t[m] + dt
        steps[m] += 1
    return failed
