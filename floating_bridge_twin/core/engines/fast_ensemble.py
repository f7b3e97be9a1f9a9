"""The fast engine's ensemble kernel (numba, ``cache=True``): M bridges of one topology,
each with its own state, vehicles and parameter vector, advanced by one step in one
compiled call. Each member takes exactly the step of :func:`fast_step_kernel.step_kernel`
(:func:`fast_step_kernel.step_in_workspace` on one workspace allocated per call, not per
member), then its vehicles move as :func:`floating_bridge_twin.core.engines.commit` moves
them; a member whose step fails keeps its state and reports its status code.
:func:`predict_kernel` adds the speed prediction's per-step measurements (deck uplift
ahead, per-node accumulation, hinge-stop impacts) for the ensemble advice.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_common import commit_member
from floating_bridge_twin.core.engines.fast_layout import OK, P_L, workspace
from floating_bridge_twin.core.engines.fast_step_kernel import step_in_workspace

__all__ = ['ensemble_kernel', 'predict_kernel']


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
        commit_member(m, k, dt, q, dq, side, imp, veh, t, steps, q_out, dq_out, side_out,
                      imp_out)
    return failed


@njit(cache=True)
def _uplift_ahead(nz, th, N, l, e, lo, hi):
    """:func:`floating_bridge_twin.analysis.detector.deck_uplift_ahead` for one member
    (node heights nz (N+1,), pitches th (N,), deck e above the hinge line): the highest
    deck height (m, not yet minus the unloaded one) over (lo, hi] and where (x m);
    (-inf, nan) when the window misses the bridge. Same candidates, same tie order."""
    lo = max(lo, 0.0)
    hi = min(hi, N * l)
    if not hi > lo:
        return -np.inf, np.nan
    k0 = min(int(lo // l), N - 1)
    k1 = min(int(hi // l), N - 1)
    best = -np.inf
    best_x = np.nan
    if k1 > k0:
        c_prev = e * math.cos(th[k0])
        for j in range(k0 + 1, k1 + 1):
            c = e * math.cos(th[j])
            z = nz[j] + max(c_prev, c)
            if z > best:
                best = z
                best_x = j * l
            c_prev = c
    # the window's ends on their pontoons: the upper, then the lower (ties go inside)
    z = nz[k1] - math.sin(th[k1]) * (hi - k1 * l) + e * math.cos(th[k1])
    if z > best:
        best = z
        best_x = hi
    z = nz[k0] - math.sin(th[k0]) * (lo - k0 * l) + e * math.cos(th[k0])
    if z > best:
        best = z
        best_x = lo
    return best, best_x


@njit(cache=True)
def _grid_weight(g, v):
    """(j, t) of ``StaticTable._weights``: v clipped to the grid g, j the cell
    (``searchsorted(g, v, 'right') - 1``, at most g.size - 2), t its fraction."""
    v = min(max(v, g[0]), g[-1])
    j = 0
    while j + 1 < g.size and g[j + 1] <= v:
        j += 1
    j = min(j, g.size - 2)
    return j, (v - g[j]) / (g[j + 1] - g[j])


@njit(cache=True)
def _assess(q, m, nz, th, N, l, e, kz, xv, lookahead, cls, lim, sign, tbl_x, tbl_nz,
            tbl_th, im, tm, up, z_ref, peak, nzs, ths, out):
    """The quantities of ``crossing.assess`` for member m (node heights nz, pitches th after
    the step), into out (5,): dynamic excess ahead (m; nan without a table, tbl_x.size ==
    0), grade (%), lowest deck end (m), least keel immersion (m), impact (rad/s); returns
    the raw class (``classify``: per quantity the thresholds lim (5, 3) reached, sign (5,)
    +1 worse when bigger, the worst)."""
    k0 = min(max(int(xv // l), 0), N - 1)
    k1 = min(max(int((xv + lookahead) // l), 0), N - 1)
    dmin = np.inf
    kmax = -np.inf
    g = -np.inf
    for k in range(N):
        c = math.cos(th[k])
        s = math.sin(th[k])
        zl = nz[k]
        dmin = min(dmin, zl + e * c, zl - l * s + e * c)
        kmax = max(kmax, zl + kz * c, zl - l * s + kz * c)
        if k0 <= k <= k1:
            g = max(g, abs(100.0 * math.tan(th[k])))
    excess = np.nan
    if tbl_x.size > 0 and -lookahead < xv:
        j, tx = _grid_weight(tbl_x, xv)
        for k in range(N + 1):
            lo = (1 - tx) * tbl_nz[im, j, k] + tx * tbl_nz[im, j + 1, k]
            hi = (1 - tx) * tbl_nz[im + 1, j, k] + tx * tbl_nz[im + 1, j + 1, k]
            nzs[k] = (1 - tm) * lo + tm * hi
        for k in range(N):
            lo = (1 - tx) * tbl_th[im, j, k] + tx * tbl_th[im, j + 1, k]
            hi = (1 - tx) * tbl_th[im + 1, j, k] + tx * tbl_th[im + 1, j + 1, k]
            ths[k] = (1 - tm) * lo + tm * hi
        half = cls[1]
        z, _ = _uplift_ahead(nzs, ths, N, l, e, xv + half, xv + lookahead)
        excess = max(up, 0.0) - max(z - z_ref, 0.0)
    out[0] = excess
    out[1] = g
    out[2] = dmin
    out[3] = -kmax
    out[4] = peak
    worst = 0
    for i in range(5):
        v = out[i]
        if math.isfinite(v):
            c = 0
            for t in range(3):
                if sign[i] * (v - lim[i, t]) >= 0.0:
                    c += 1
            worst = max(worst, c)
    return worst


@njit(cache=True)
def predict_kernel(par, q, dq, side, imp, veh, nveh, t, steps, dt, nsteps, i0, n_total,
                   active, keep, lookahead, z_eq, e, limit, acc, best, best_x, best_t,
                   cls, lim, sign, tbl_x, tbl_nz, tbl_th, tbl_im, tbl_tm, peak, worst,
                   qsave, has_reason, status, stats):
    """``nsteps`` steps dt (s) of every active member (active (M,) bool), steps i0 + 1 ..
    of a prediction of n_total, with the measurements of ``prediction._predict_gen`` after
    each: the largest deck uplift ahead of the lead vehicle over ``(x + footprint/2,
    x + lookahead]`` (m above the unloaded deck height z_eq + e) in best (M,), where
    (best_x m) and when (best_t s); the per-node accumulation acc (M, N+1) (the largest
    node displacement above z_eq while the vehicle's front had not reached the node).

    Crossing classes when ``cls[0] > 0`` (cls = (on, half footprint m, check_every,
    bridge length m, keel height kz m)): every check_every steps and at the last, while
    the vehicle is on the bridge, the class of ``crossing.assess`` (thresholds lim (5, 3),
    signs (5,), the static table tbl_x (nx,) m, tbl_nz (nm, nx, N+1) m, tbl_th (nm, nx, N)
    rad at each member's mass cell tbl_im (M,) and fraction tbl_tm (M,); tbl_x empty: no
    excess) with peak (M,), the largest hinge-stop impact rate since the last check
    (rad/s, the rate before the step of a hinge that came onto a stop); worst (M,) its running maximum and
    qsave (M, 5) the quantities that set it (the first check's, then each rise),
    has_reason (M,) whether a check ran. A member not in ``keep`` stops once decided bad
    (class above normal; without classes best >= limit m). A member whose step fails gets
    its status and stops (its state as before that step). The step and the vehicles'
    advance are :func:`ensemble_kernel`'s."""
    M, n = q.shape
    N = n - 1
    h = side.shape[1]
    wf, w6, w3, wb, wi = workspace(n)
    q_out = np.empty(n)
    dq_out = np.empty(n)
    side_out = np.empty(h, dtype=np.int8)
    imp_out = np.empty(h)
    th = np.empty(N)
    nz = np.empty(N + 1)
    nzs = np.empty(N + 1)
    ths = np.empty(N)
    out = np.empty(5)
    classes = cls[0] > 0.0
    half = cls[1]
    check_every = int(cls[2])
    L = cls[3]
    kz = cls[4]
    z_ref = z_eq + e
    for m in range(M):
        if not active[m]:
            continue
        k = nveh[m]
        l = par[m, P_L]
        for s in range(nsteps):
            i = i0 + s + 1
            st = step_in_workspace(par[m], q[m], dq[m], side[m], veh[m, :k], dt, q_out,
                                   dq_out, side_out, imp_out, stats, wf, w6, w3, wb, wi)
            if st != OK:
                status[m] = st
                active[m] = False
                break
            for j in range(h):
                if side[m, j] == 0 and side_out[j] != 0:
                    peak[m] = max(peak[m], abs(dq[m, j + 2]))
            commit_member(m, k, dt, q, dq, side, imp, veh, t, steps, q_out, dq_out,
                          side_out, imp_out)
            # node heights and pitches (as prediction.py: cumulative sums)
            a_th = 0.0
            zsum = 0.0
            q0 = q[m, 0]
            nz[0] = q0
            for j in range(N):
                a_th += q[m, j + 1]
                th[j] = a_th
                zsum += -l * math.sin(a_th)
                nz[j + 1] = zsum + q0
            xv = veh[m, 0, 0]
            z, zx = _uplift_ahead(nz, th, N, l, e, xv + half, xv + lookahead)
            up = z - z_ref
            if up > best[m]:
                best[m] = up
                best_x[m] = zx
                best_t[m] = i * dt
            front = xv + half
            for j in range(N + 1):
                d = nz[j] - z_eq
                if j * l > front and d > acc[m, j]:
                    acc[m, j] = d
            if classes:
                if (i % check_every == 0 or i == n_total) and xv <= L:
                    c = _assess(q, m, nz, th, N, l, e, kz, xv, lookahead, cls, lim, sign,
                                tbl_x, tbl_nz, tbl_th, tbl_im[m], tbl_tm[m], up, z_ref,
                                peak[m], nzs, ths, out)
                    peak[m] = 0.0
                    if c > worst[m] or not has_reason[m]:
                        worst[m] = max(c, worst[m])
                        has_reason[m] = True
                        for j in range(5):
                            qsave[m, j] = out[j]
                if worst[m] > 0 and not keep[m]:
                    active[m] = False
                    break
            elif best[m] >= limit and not keep[m]:
                active[m] = False
                break
