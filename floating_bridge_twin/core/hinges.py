"""Hinges with free play: the Moreau-Jean velocity projection (docs/physics.md section 5).

Per step, with every hinge bounded (a plastic, zero-restitution stop)::

    v_next = argmin 1/2 (v' - v_free)^T Mq (v' - v_free)
             s.t. (-alpha0 - a_k)/dt <= v'_k <= (alpha0 - a_k)/dt   (hinge coordinates)

Eliminating the unconstrained coordinates (z1, th1), the problem in the hinge
velocity changes y is ``min 1/2 y^T P^-1 y`` on a box, ``P = (Mq^-1)_HH``. A primal
active-set method solves it exactly: with active set A held at its bounds,
``y_F = P_FA P_AA^-1 y_A`` and the multipliers (the stop impulses, N m s) are
``lambda_A = P_AA^-1 y_A``; an upper stop needs ``lambda <= 0``, a lower one
``lambda >= 0`` (the stop pushes, never pulls). Since the box holds v' = 0's
hinge components whenever |a_k| <= alpha0, the projection never adds kinetic energy.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import cho_solve

from floating_bridge_twin.core.errors import NumericalError

__all__ = ['project_velocity']


def _pdas(P, lo, hi, warm, scale, max_iter=12):
    """Primal-dual active set (semismooth Newton) on the hinge box; warm-started.

    Returns (y, lam, side) or None when it does not settle (caller falls back)."""
    h = lo.shape[0]
    d = np.diag(P)
    side = warm.astype(np.int8).copy()
    point = (hi - lo) <= scale
    side[point & (side == 0)] = 1
    for _ in range(max_iter):
        A = np.flatnonzero(side)
        y = np.zeros(h)
        lam = np.zeros(h)
        if A.size:
            bA = np.where(side[A] > 0, hi[A], lo[A])
            lamA = np.linalg.solve(P[np.ix_(A, A)], bA)
            y = P[:, A] @ lamA
            y[A] = bA
            lam[A] = lamA
        test = y - d * lam
        new = np.zeros(h, dtype=np.int8)
        new[test > hi + scale] = 1
        new[test < lo - scale] = -1
        new[point] = np.where(side[point] != 0, side[point], 1)
        if np.array_equal(new, side):
            return y, lam, side
        side = new
    return None


def _primal(P, lo, hi, scale, max_iter):
    """Primal active-set method (exact, monotone): the fallback of :func:`_pdas`."""
    h = lo.shape[0]
    y = np.clip(0.0, lo, hi)
    # y0 > 0 means y0 = lo (a lower bound is active), y0 < 0 means y0 = hi (upper)
    active = {int(i): (-1 if y[i] > 0 else 1) for i in np.flatnonzero(y != 0.0)}
    for i in np.flatnonzero(hi - lo <= scale):
        active.setdefault(int(i), 1)
    for _ in range(max_iter):
        A = np.array(sorted(active), dtype=np.intp)
        lam = np.zeros(h)
        if A.size:
            sides = np.array([active[i] for i in A])
            bA = np.where(sides > 0, hi[A], lo[A])
            lamA = np.linalg.solve(P[np.ix_(A, A)], bA)
            ystar = P[:, A] @ lamA
            ystar[A] = bA
            lam[A] = lamA
        else:
            ystar = np.zeros(h)
        free = np.ones(h, dtype=bool)
        free[A] = False
        viol_lo = free & (ystar < lo - scale)
        viol_hi = free & (ystar > hi + scale)
        if not (viol_lo.any() or viol_hi.any()):
            y = ystar
            if A.size == 0:
                break
            wrong = np.where(sides > 0, lam[A], -lam[A])   # upper needs lam <= 0
            wrong[(hi[A] - lo[A]) <= scale] = -np.inf
            k = int(np.argmax(wrong))
            if wrong[k] <= 1e-14 * max(1.0, float(np.max(np.abs(lam)))):
                break
            del active[int(A[k])]
            continue
        dvec = ystar - y
        with np.errstate(divide='ignore', invalid='ignore'):
            t_lo = np.where(viol_lo & (dvec < 0), (lo - y) / dvec, np.inf)
            t_hi = np.where(viol_hi & (dvec > 0), (hi - y) / dvec, np.inf)
        t_all = np.minimum(t_lo, t_hi)
        j = int(np.argmin(t_all))
        y = y + float(np.clip(t_all[j], 0.0, 1.0)) * dvec
        active[j] = 1 if t_hi[j] <= t_lo[j] else -1
    else:
        raise NumericalError(f'hinge stop projection did not converge in {max_iter} iterations '
                             f'({len(active)} hinges at stops)')
    side = np.zeros(h, dtype=np.int8)
    for i, sd in active.items():
        side[i] = sd
    return y, lam, side


def project_velocity(cho, v_free: np.ndarray, a: np.ndarray, alpha0: float, dt: float,
                     *, warm: np.ndarray | None = None, tol: float = 1e-12,
                     method: str = 'auto'):
    """Project v_free (n,) onto the hinge-velocity box in the Mq metric.

    cho: scipy ``cho_factor`` of Mq (n, n). a: (N-1,) hinge angles (rad). warm: the
    previous step's stop sides (N-1,) to start from. Returns
    ``(v_next (n,), side (N-1,) int8, impulse (N-1,))``: side +1/-1 for a hinge held at
    its upper/lower stop after the step, 0 otherwise; impulse: the stop impulses
    (generalised, N m s), zero for free hinges. ``method``: 'auto' (primal-dual active
    set, warm-started, with the primal active-set method as fallback) or 'primal'.
    """
    h = a.shape[0]
    n = v_free.shape[0]
    vH = v_free[2:]
    lo = (-alpha0 - a) / dt - vH
    hi = (alpha0 - a) / dt - vH
    scale = tol * max(1.0, float(np.max(np.abs(vH))) if h else 1.0, alpha0 / dt)
    no_warm = warm is None or not np.any(warm)
    if h == 0 or (no_warm and np.all(lo <= scale) and np.all(hi >= -scale)):
        return v_free.copy(), np.zeros(h, dtype=np.int8), np.zeros(h)
    Minv_H = cho_solve(cho, np.eye(n)[:, 2:])        # (n, h): columns of Mq^-1 for hinges
    P = Minv_H[2:]
    res = None
    if method == 'auto':
        res = _pdas(P, lo, hi, np.zeros(h, np.int8) if warm is None else warm, scale)
    if res is None:
        res = _primal(P, lo, hi, scale, 4 * h + 20)
    y, lam, side = res
    impulse = np.where(side != 0, lam, 0.0)
    v_next = v_free + Minv_H @ impulse
    return v_next, side, impulse
