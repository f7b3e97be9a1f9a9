"""The fast engine's hinge projection (numba, ``cache=True``): the Moreau-Jean QP of
:func:`hinges.project_velocity` (docs/physics.md section 5), solved in the metric of Mq
by hybrid-dynamics sweeps, each O(N) however many hinges are at a stop.

A working set of hinges held at a bound (``side`` +1 upper, -1 lower, 0 free) is one
hybrid sweep (:func:`_hybrid`): the held hinges' velocity changes are prescribed and
their stop impulses come out as the sweep's joint forces. :func:`_pdas` (primal-dual
active set, warm-started from the last step's sides) and :func:`_primal` (the exact
primal active-set method, its fallback) search the set; :func:`project` runs both.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_common import no_stops, stop_bounds
from floating_bridge_twin.core.engines.fast_layout import (
    NOT_PD, OK, QP_FAIL, W_D, W_HI, W_LAM, W_LO, W_U, W_VAL, W_X, W_Y, W_ZERO)
from floating_bridge_twin.core.engines.fast_sweep import sweep_from

__all__ = ['project']


@njit(cache=True)
def _hybrid(Ilink, S, side, lo, hi, zero, presc, val, x, lam, IAs, pAs, U, D, u,
            changed=-1):
    """Velocity change x (n,) and stop impulses lam with hinges ``side != 0`` held at
    their bound (hi for +1, lo for -1) and no other impulse. ``changed`` >= 0: only that
    hinge's side differs from the last call on these arrays (same lo, hi), so only its
    presc and val are set and the backward pass restarts just above it (at the first
    prescribed joint beyond it), not at the tip."""
    h = side.shape[0]
    n = S.shape[0]
    if changed >= 0:
        k = changed
        presc[k + 2] = side[k] != 0
        val[k + 2] = hi[k] if side[k] > 0 else lo[k]
    else:
        for k in range(h):
            presc[k + 2] = side[k] != 0
            val[k + 2] = hi[k] if side[k] > 0 else lo[k]
    start = n - 1
    if changed >= 0:
        j = changed + 3                 # first joint above the changed one
        while j < n and not presc[j]:
            j += 1
        if j < n:
            start = j - 1
    return sweep_from(Ilink, S, zero, presc, val, x, lam, IAs, pAs, U, D, u, start)


@njit(cache=True)
def _pdas_test(cur, new, x, lam, lo, hi, point, invD, scale):
    """The PDAS multiplier test on a hybrid solve (x, lam) (n,) with sides ``cur``:
    writes the next sides into new (h,) int8; True when they equal ``cur`` (then x, lam
    satisfy the QP's optimality conditions: the set is the solution's)."""
    h = cur.shape[0]
    same = True
    for k in range(h):
        test = x[k + 2] - invD[k] * lam[k + 2]
        nk = 0
        if test > hi[k] + scale:
            nk = 1
        elif test < lo[k] - scale:
            nk = -1
        if point[k]:
            nk = cur[k] if cur[k] != 0 else 1
        new[k] = nk
        if nk != cur[k]:
            same = False
    return same


@njit(cache=True)
def _pdas(Ilink, S, cur, new, lo, hi, point, invD, scale, rounds, zero, presc, val, x, lam,
          IAs, pAs, U, D, u, stats):
    """Primal-dual active set from the sides ``cur`` (h,) int8, at most ``rounds`` O(N)
    sweeps. Returns 1 when the set is a fixed point (x, lam then solve the QP), 0 when
    the rounds ran out or the method thrashes (more than half the hinges change side in
    a round, or the number changing did not fall in two rounds running: with every
    hinge at a stop it flips them all, round after round, and the rounds left would
    be wasted), -1 when Mq is not positive definite."""
    h = cur.shape[0]
    last = h + 1
    grew = 0
    for _ in range(rounds):
        stats[0] += 1
        if not _hybrid(Ilink, S, cur, lo, hi, zero, presc, val, x, lam, IAs, pAs, U, D, u):
            return -1
        if _pdas_test(cur, new, x, lam, lo, hi, point, invD, scale):
            return 1
        changes = 0
        for k in range(h):
            if cur[k] != new[k]:
                changes += 1
            cur[k] = new[k]
        grew = grew + 1 if changes >= last else 0
        if grew >= 2 or (changes > 8 and 2 * changes > h):
            return 0
        last = changes
    return 0


@njit(cache=True)
def _primal(Ilink, S, cur, y, lo, hi, scale, zero, presc, val, x, lam, IAs, pAs, U, D, u,
            stats):
    """Exact primal active-set method (monotone, as hinges._primal) from a feasible
    start: y (h,) inside [lo, hi] with every hinge of the working set ``cur`` (h,) int8
    at its bound. One change of the working set per O(N) sweep. Returns 1 when solved
    (x, lam, cur then hold the solution), 0 when the rounds ran out, -1 when Mq is not
    positive definite. Each round changes one hinge, so its sweep's backward pass
    restarts at that hinge (:func:`_hybrid`).
    """
    h = cur.shape[0]
    max_iter = 4 * h + 20
    changed = -1
    for _ in range(max_iter):
        stats[1] += 1
        if not _hybrid(Ilink, S, cur, lo, hi, zero, presc, val, x, lam, IAs, pAs, U, D, u,
                       changed):
            return -1
        jbest = -1
        tbest = np.inf
        upper_best = True
        for k in range(h):
            if cur[k] != 0:
                continue
            ys = x[k + 2]
            dv = ys - y[k]
            t_lo = np.inf
            t_hi = np.inf
            if ys < lo[k] - scale and dv < 0:
                t_lo = (lo[k] - y[k]) / dv
            if ys > hi[k] + scale and dv > 0:
                t_hi = (hi[k] - y[k]) / dv
            t = min(t_lo, t_hi)
            if t < tbest:
                tbest = t
                jbest = k
                upper_best = t_hi <= t_lo
        if jbest < 0:
            any_active = False
            lmax = 0.0
            for k in range(h):
                y[k] = x[k + 2]
                if cur[k] != 0:
                    any_active = True
                    lmax = max(lmax, abs(lam[k + 2]))
            if not any_active:
                return 1
            kw = -1
            wbest = -np.inf
            for k in range(h):
                if cur[k] == 0:
                    continue
                wr = lam[k + 2] if cur[k] > 0 else -lam[k + 2]
                if hi[k] - lo[k] <= scale:
                    wr = -np.inf
                if kw < 0 or wr > wbest:
                    wbest = wr
                    kw = k
            thr = 1e-14 * max(1.0, lmax)
            if wbest <= thr:
                return 1
            cur[kw] = 0
            changed = kw
            continue
        tc = min(max(tbest, 0.0), 1.0)
        for k in range(h):
            y[k] = y[k] + tc * (x[k + 2] - y[k])
        cur[jbest] = 1 if upper_best else -1
        changed = jbest
    return 0


@njit(cache=True)
def project(Ilink, S, vf, a, alpha0, dt, warm, invD, side, imp, vnext, tol, pdas_rounds,
            stats, wf, w6, w3, wb, wi):
    """Moreau-Jean hinge projection of vf (n,) in the Mq metric (the QP of
    :func:`hinges.project_velocity`; its solution is unique, Mq being positive definite).

    1. Primal-dual active set (:func:`_pdas`, the reference's multiplier test weighted
       by ``invD`` (h,) = diag(Mq^-1) of the hinges, :func:`inverse_diagonal`) from the
       warm start, at most ``pdas_rounds`` (12 in a step): one round when the last
       step's stops still hold.
    2. If that has not converged: the exact primal active-set method (:func:`_primal`,
       started cold, as the reference's fallback), one hinge released or held per round.
    With every hinge at a stop PDAS thrashes (hinges flip between their stops, even
    from a set two hinges off the solution) and the primal method changes one hinge per
    round, so the rounds grow with N (about N^0.4); the alternatives measured against
    this are in benchmarks/README.md. ``pdas_rounds=0`` runs only step 2. Every round
    is one O(N) sweep; ``stats`` (2,) int64 += (PDAS sweeps, primal sweeps). ``wf, w6, w3, wb, wi``: a
    :func:`fast_layout.workspace` (its rows W_X .. W_Y, IAs, pAs, U and wb, wi are overwritten; vf,
    invD must not be views of those rows).
    Returns a status code; fills side (h,) int8, imp (h,) N m s, vnext (n,)."""
    n = vf.shape[0]
    h = n - 2
    lo = wf[W_LO, :h]
    hi = wf[W_HI, :h]
    scale, inside = stop_bounds(vf, a, alpha0, dt, warm, tol, lo, hi)
    if h == 0 or inside:
        no_stops(vf, vnext, side, imp)
        return OK
    zero = wf[W_ZERO]
    presc = wb[0]
    val = wf[W_VAL]
    x = wf[W_X]
    lam = wf[W_LAM]
    IAs = w6[1]
    pAs = w3[1]
    U = w3[2]
    D = wf[W_D]
    u = wf[W_U]
    point = wb[1, :h]
    cur = wi[0, :h]
    new = wi[1, :h]
    presc[0] = False
    presc[1] = False
    for k in range(h):
        point[k] = (hi[k] - lo[k]) <= scale
        cur[k] = warm[k]
        if point[k] and cur[k] == 0:
            cur[k] = 1
    res = _pdas(Ilink, S, cur, new, lo, hi, point, invD, scale, pdas_rounds, zero, presc, val,
                x, lam, IAs, pAs, U, D, u, stats)
    if res < 0:
        return NOT_PD
    if res == 0:
        # primal fallback, cold: y = the feasible point nearest 0, violated bounds active
        y = wf[W_Y, :h]
        for k in range(h):
            y[k] = min(max(0.0, lo[k]), hi[k])
            cur[k] = 0
            if y[k] != 0.0:
                cur[k] = -1 if y[k] > 0 else 1
            if point[k] and cur[k] == 0:
                cur[k] = 1
        res = _primal(Ilink, S, cur, y, lo, hi, scale, zero, presc, val, x, lam, IAs, pAs, U,
                      D, u, stats)
        if res < 0:
            return NOT_PD
        if res == 0:
            return QP_FAIL
    for k in range(h):
        side[k] = cur[k]
        imp[k] = lam[k + 2] if cur[k] != 0 else 0.0
    for i in range(n):
        vnext[i] = vf[i] + x[i]
    return OK
