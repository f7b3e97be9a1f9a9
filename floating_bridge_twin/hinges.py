"""Hinges with free play: the Moreau-Jean velocity projection (physics.md section 5).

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

from .errors import NumericalError

__all__ = ['project_velocity']


def project_velocity(cho, v_free: np.ndarray, a: np.ndarray, alpha0: float, dt: float,
                     *, tol: float = 1e-12, max_iter: int | None = None):
    """Project v_free (n,) onto the hinge-velocity box in the Mq metric.

    cho: scipy ``cho_factor`` of Mq (n, n). a: (N-1,) hinge angles (rad). Returns
    ``(v_next (n,), side (N-1,) int8, impulse (N-1,))``: side +1/-1 for a hinge held at
    its upper/lower stop after the step, 0 otherwise; impulse: stop impulses in N m s
    (generalised), zero for free hinges.
    """
    h = a.shape[0]
    vH = v_free[2:]
    lo = (-alpha0 - a) / dt - vH
    hi = (alpha0 - a) / dt - vH
    side = np.zeros(h, dtype=np.int8)
    impulse = np.zeros(h)
    scale = tol * max(1.0, float(np.max(np.abs(vH))) if h else 1.0, alpha0 / dt)
    if h == 0 or (np.all(lo <= scale) and np.all(hi >= -scale)):
        return v_free.copy(), side, impulse
    n = v_free.shape[0]
    cols: dict[int, np.ndarray] = {}

    def column(i: int) -> np.ndarray:
        c = cols.get(i)
        if c is None:
            e = np.zeros(n)
            e[2 + i] = 1.0
            c = cho_solve(cho, e)
            cols[i] = c
        return c

    y = np.clip(0.0, lo, hi)
    active = {int(i): (1 if y[i] > 0 else -1) for i in np.flatnonzero(y != 0.0)}
    # a hinge whose box is a single point is active at it
    for i in np.flatnonzero(hi - lo <= scale):
        active.setdefault(int(i), 1)
    max_iter = max_iter or (4 * h + 20)
    lam = np.zeros(0)
    for _ in range(max_iter):
        A = np.array(sorted(active), dtype=np.intp)
        if A.size:
            bA = np.where(np.array([active[i] for i in A]) > 0, hi[A], lo[A])
            Pcols = np.stack([column(i)[2:] for i in A], axis=1)     # (h, |A|) = P[:, A]
            lam = np.linalg.solve(Pcols[A], bA)
            ystar = Pcols @ lam
            ystar[A] = bA
        else:
            lam = np.zeros(0)
            ystar = np.zeros(h)
        free = np.ones(h, dtype=bool)
        free[A] = False
        viol_lo = free & (ystar < lo - scale)
        viol_hi = free & (ystar > hi + scale)
        if not (viol_lo.any() or viol_hi.any()):
            y = ystar
            if A.size == 0:
                break
            sides = np.array([active[i] for i in A])
            wrong = np.where(sides > 0, lam, -lam)     # upper needs lam <= 0, lower lam >= 0
            point = (hi[A] - lo[A]) <= scale
            wrong[point] = -np.inf
            k = int(np.argmax(wrong))
            if wrong[k] <= 1e-14 * max(1.0, float(np.max(np.abs(lam)))):
                break
            del active[int(A[k])]
            continue
        # step from y toward ystar until the first blocking bound
        d = ystar - y
        with np.errstate(divide='ignore', invalid='ignore'):
            t_lo = np.where(viol_lo & (d < 0), (lo - y) / d, np.inf)
            t_hi = np.where(viol_hi & (d > 0), (hi - y) / d, np.inf)
        t_all = np.minimum(t_lo, t_hi)
        j = int(np.argmin(t_all))
        t = float(np.clip(t_all[j], 0.0, 1.0))
        y = y + t * d
        active[j] = 1 if t_hi[j] <= t_lo[j] else -1
    else:
        raise NumericalError(f'hinge stop projection did not converge in {max_iter} iterations '
                             f'({len(active)} hinges at stops)')
    e = np.zeros(n)
    if A.size:
        e[2 + A] = lam
        impulse[A] = lam
        side[A] = np.array([active[i] for i in A], dtype=np.int8)
    v_next = v_free + cho_solve(cho, e) if A.size else v_free.copy()
    return v_next, side, impulse
