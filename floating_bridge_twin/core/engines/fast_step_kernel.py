"""The fast engine's step kernel (numba, ``cache=True``): one Moreau-Jean step,
``v_free = v + Mq^-1 (dt (Q - C) + p_kink)``, the hinge projection of v_free, then
``q += dt v_next`` (docs/physics.md sections 5-6), from :mod:`fast_loads`,
:mod:`fast_sweep` and :mod:`fast_qp` on one :func:`fast_layout.workspace`.
"""

from __future__ import annotations

from numba import njit

from floating_bridge_twin.core.engines.fast_common import advance_positions, no_stops, stop_bounds
from floating_bridge_twin.core.engines.fast_layout import (
    NOT_PD, OK, P_ALPHA0, W_ANX, W_ANZ, W_D, W_DG, W_HI, W_IMP, W_LO,
    W_LAM, W_NX, W_NZ, W_OM, W_P, W_TAU, W_TH, W_U, W_VF, W_VNX, W_VNZ, W_X, W_ZERO,
    workspace)
from floating_bridge_twin.core.engines.fast_loads import loads
from floating_bridge_twin.core.engines.fast_qp import project
from floating_bridge_twin.core.engines.fast_sweep import inverse_diagonal, sweep

__all__ = ['step_kernel', 'step_in_workspace']


@njit(cache=True)
def step_kernel(par, q, dq, warm, veh, dt, q_out, dq_out, side_out, imp_out, stats):
    """One Moreau-Jean step (same physics as :func:`reference.step`); writes q_out,
    dq_out (n,), side_out (N-1,) int8, imp_out (N-1,) N m s; adds the QP's sweeps to
    stats (2,) int64 (PDAS, primal); veh (K, 5) the vehicle table (:func:`loads`).
    Returns a status code."""
    wf, w6, w3, wb, wi = workspace(q.shape[0])
    return step_in_workspace(par, q, dq, warm, veh, dt, q_out, dq_out, side_out, imp_out,
                             stats, wf, w6, w3, wb, wi)


@njit(cache=True)
def step_in_workspace(par, q, dq, warm, veh, dt, q_out, dq_out, side_out, imp_out, stats,
                      wf, w6, w3, wb, wi):
    """:func:`step_kernel` on a given :func:`fast_layout.workspace` of this n (reused
    from step to step or member to member: it first clears the two parts a step reads
    before writing, the prescribed-joint flags and row W_ZERO, so a reused workspace
    gives a fresh one's result bit for bit). Returns a status code."""
    n = q.shape[0]
    N = n - 1
    for i in range(n):
        wb[0, i] = False
        wf[W_ZERO, i] = 0.0
    th = wf[W_TH, :N]
    om = wf[W_OM, :N]
    nx = wf[W_NX]
    nz = wf[W_NZ]
    Ilink = w6[0]
    S = w3[0]
    tau = wf[W_TAU]
    imp = wf[W_IMP]
    loads(par, q, dq, veh, dt, True, th, om, nx, nz, Ilink, S, tau, imp,
          wf[W_VNX], wf[W_VNZ], wf[W_ANX], wf[W_ANZ], w3[3, :N], w3[4, :N])
    p = wf[W_P]
    for i in range(n):
        p[i] = dt * tau[i] + imp[i]
    presc = wb[0]
    x = wf[W_X]
    U = w3[2]
    D = wf[W_D]
    if not sweep(Ilink, S, p, presc, p, x, wf[W_LAM], w6[1], w3[1], U, D, wf[W_U]):
        return NOT_PD
    vf = wf[W_VF]
    for i in range(n):
        vf[i] = dq[i] + x[i]
    alpha0 = par[P_ALPHA0]
    if alpha0 >= 0.0 and N > 1:
        # diag(Mq^-1) (the QP's multiplier weights, ~20 % of a free step) only when a stop
        # can act: the test project() begins with, on the same bounds (no warm-started
        # stop held and y = 0 feasible: v_next = vf, bit for bit as project returns it)
        h = n - 2
        _, inside = stop_bounds(vf, q[2:], alpha0, dt, warm, 1e-12, wf[W_LO, :h],
                                wf[W_HI, :h])
        if inside:
            no_stops(vf, dq_out, side_out, imp_out)
        else:
            dg = wf[W_DG]
            inverse_diagonal(S, U, D, dg)
            invD = dg[2:]
            st = project(Ilink, S, vf, q[2:], alpha0, dt, warm, invD, side_out, imp_out,
                         dq_out, 1e-12, 12, stats, wf, w6, w3, wb, wi)
            if st != OK:
                return st
    else:
        no_stops(vf, dq_out, side_out, imp_out)
    return advance_positions(q, dq_out, dt, q_out)
