"""Dense Cholesky and the hinge QP of docs/physics.md section 5 on it, compiled (numba,
``cache=True``): the fast engine's ``hydro.model: bem`` path, where A_inf couples the
pontoons and the per-link recursion of :mod:`fast_sweep` no longer applies.

A line-by-line port of :func:`hinges.project_velocity` (shortcut, warm-started PDAS,
primal active-set fallback, same tolerances, same ordering of ties), on
``P = (Mq^-1)_HH`` from the factor; the reference engine runs the numpy original, so the
two engines' agreement (test/test_bem.py) checks the port.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_common import no_stops, stop_bounds
from floating_bridge_twin.core.engines.fast_layout import OK, QP_FAIL

__all__ = ['cholesky', 'cho_solve_into', 'project_dense']


@njit(cache=True)
def cholesky(M, L):
    """Lower factor L (n, n) of M = L L^T; False when M is not positive definite or finite."""
    n = M.shape[0]
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not (s > 0.0 and math.isfinite(s)):
            return False
        d = math.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = M[i, j]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
        for i in range(j):
            L[i, j] = 0.0
    return True


@njit(cache=True)
def cho_solve_into(L, b, x):
    """x = (L L^T)^-1 b (x may alias nothing)."""
    n = L.shape[0]
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * x[k]
        x[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = x[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]


@njit(cache=True)
def _equality(P, side, lo, hi, y, lam):
    """y, lam of the equality problem with the hinges of side != 0 held at their bounds."""
    h = lo.shape[0]
    A = np.flatnonzero(side)
    nA = A.size
    for i in range(h):
        y[i] = 0.0
        lam[i] = 0.0
    if nA == 0:
        return
    M = np.empty((nA, nA))
    bA = np.empty(nA)
    for a in range(nA):
        bA[a] = hi[A[a]] if side[A[a]] > 0 else lo[A[a]]
        for c in range(nA):
            M[a, c] = P[A[a], A[c]]
    lamA = np.linalg.solve(M, bA)
    for i in range(h):
        s = 0.0
        for a in range(nA):
            s += P[i, A[a]] * lamA[a]
        y[i] = s
    for a in range(nA):
        y[A[a]] = bA[a]
        lam[A[a]] = lamA[a]


@njit(cache=True)
def _pdas(P, lo, hi, warm, scale, max_iter, y, lam, side):
    h = lo.shape[0]
    for i in range(h):
        side[i] = warm[i]
        if hi[i] - lo[i] <= scale and side[i] == 0:
            side[i] = 1
    new = np.empty(h, np.int8)
    for _ in range(max_iter):
        _equality(P, side, lo, hi, y, lam)
        same = True
        for i in range(h):
            t = y[i] - P[i, i] * lam[i]
            v = 0
            if t > hi[i] + scale:
                v = 1
            elif t < lo[i] - scale:
                v = -1
            if hi[i] - lo[i] <= scale:
                v = side[i] if side[i] != 0 else 1
            new[i] = v
            if v != side[i]:
                same = False
        if same:
            return True
        for i in range(h):
            side[i] = new[i]
    return False


@njit(cache=True)
def _primal(P, lo, hi, scale, max_iter, y, lam, act):
    h = lo.shape[0]
    for i in range(h):
        y[i] = min(max(0.0, lo[i]), hi[i])
        act[i] = 0
        if y[i] != 0.0:
            act[i] = -1 if y[i] > 0 else 1
    for i in range(h):
        if hi[i] - lo[i] <= scale and act[i] == 0:
            act[i] = 1
    ystar = np.empty(h)
    for _ in range(max_iter):
        _equality(P, act, lo, hi, ystar, lam)
        viol = False
        for i in range(h):
            if act[i] == 0 and (ystar[i] < lo[i] - scale or ystar[i] > hi[i] + scale):
                viol = True
        if not viol:
            for i in range(h):
                y[i] = ystar[i]
            nA = 0
            lmax = 0.0
            for i in range(h):
                lmax = max(lmax, abs(lam[i]))
                if act[i] != 0:
                    nA += 1
            if nA == 0:
                return True
            k = -1
            worst = -np.inf
            for i in range(h):
                if act[i] == 0:
                    continue
                w = lam[i] if act[i] > 0 else -lam[i]
                if hi[i] - lo[i] <= scale:
                    w = -np.inf
                if k < 0 or w > worst:
                    k, worst = i, w
            if worst <= 1e-14 * max(1.0, lmax):
                return True
            act[k] = 0
            continue
        j = -1
        tj = np.inf
        upper = False
        for i in range(h):
            dv = ystar[i] - y[i]
            t_lo = np.inf
            t_hi = np.inf
            if act[i] == 0 and ystar[i] < lo[i] - scale and dv < 0:
                t_lo = (lo[i] - y[i]) / dv
            if act[i] == 0 and ystar[i] > hi[i] + scale and dv > 0:
                t_hi = (hi[i] - y[i]) / dv
            t = min(t_lo, t_hi)
            if j < 0 or t < tj:
                j, tj, upper = i, t, t_hi <= t_lo
        step = min(max(tj, 0.0), 1.0)
        for i in range(h):
            y[i] += step * (ystar[i] - y[i])
        act[j] = 1 if upper else -1
    return False


@njit(cache=True)
def project_dense(L, v_free, a, alpha0, dt, warm, tol, v_next, side, impulse):
    """The hinge projection of :func:`hinges.project_velocity` on the factor L of Mq;
    writes v_next (n,), side (N-1,) int8, impulse (N-1,) N m s; returns a status code."""
    n = v_free.shape[0]
    h = a.shape[0]
    lo = np.empty(h)
    hi = np.empty(h)
    scale, inside = stop_bounds(v_free, a, alpha0, dt, warm, tol, lo, hi)
    if h == 0 or inside:
        no_stops(v_free, v_next, side, impulse)
        return OK
    MinvH = np.empty((n, h))
    e = np.zeros(n)
    col = np.empty(n)
    for k in range(h):
        e[k + 2] = 1.0
        cho_solve_into(L, e, col)
        e[k + 2] = 0.0
        MinvH[:, k] = col
    P = np.ascontiguousarray(MinvH[2:, :])
    y = np.empty(h)
    lam = np.empty(h)
    if not _pdas(P, lo, hi, warm, scale, 12, y, lam, side):
        if not _primal(P, lo, hi, scale, 4 * h + 20, y, lam, side):
            return QP_FAIL
    for k in range(h):
        impulse[k] = lam[k] if side[k] != 0 else 0.0
    for i in range(n):
        s = v_free[i]
        for k in range(h):
            s += MinvH[i, k] * impulse[k]
        v_next[i] = s
    return OK
