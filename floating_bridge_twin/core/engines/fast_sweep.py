"""The fast engine's articulated-body sweeps (numba, ``cache=True``): ``Mq^-1 tau`` in O(N)
without forming Mq, its hybrid-dynamics variant for joints held at a prescribed
velocity (the hinges at a stop), and ``diag(Mq^-1)``.

Link inertias, joint motion vectors and forces are those of :mod:`fast_loads`
(planar spatial algebra in world coordinates, docs/physics.md section 3).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ['sweep', 'sweep_from', 'inverse_diagonal']


@njit(cache=True)
def sweep(Ilink, S, tau, presc, val, x, lam, IAs, pAs, U, D, u):
    """Articulated-body (hybrid-dynamics) solve of ``Mq x = tau + E_A^T lam``, O(N).

    Joints with ``presc[i]`` have prescribed ``x[i] = val[i]`` and unknown generalised
    force ``lam[i]``; the others have force ``tau[i]`` (lam 0). A prescribed joint passes
    its child's articulated inertia through rigidly. Work arrays IAs (n, 6), pAs (n, 3),
    U (n, 3), D (n,) (the reciprocal pivots 1/D_i, so that the forward pass multiplies
    instead of dividing, which is faster), u (n,). Returns False when an articulated
    pivot is not positive and finite (Mq not positive definite).
    """
    return sweep_from(Ilink, S, tau, presc, val, x, lam, IAs, pAs, U, D, u, S.shape[0] - 1)


@njit(cache=True)
def sweep_from(Ilink, S, tau, presc, val, x, lam, IAs, pAs, U, D, u, start):
    """:func:`sweep` whose backward pass starts at joint ``start``: the joints above it
    keep what the last sweep on these arrays left (valid when their presc, val and tau
    are unchanged), and joint start + 1 must then be prescribed (its articulated
    inertia and bias force come back from IAs, pAs). ``start = n - 1``: a full sweep."""
    n = S.shape[0]
    c0 = c1 = c2 = c3 = c4 = c5 = 0.0
    p0 = p1 = p2 = 0.0
    if start < n - 1:
        j = start + 1
        c0, c1, c2, c3, c4, c5 = IAs[j, 0], IAs[j, 1], IAs[j, 2], IAs[j, 3], IAs[j, 4], IAs[j, 5]
        s0 = S[j, 0]
        s1 = S[j, 1]
        s2 = S[j, 2]
        qd = val[j]
        p0 = pAs[j, 0] + (c0 * s0 + c1 * s1 + c2 * s2) * qd
        p1 = pAs[j, 1] + (c1 * s0 + c3 * s1 + c4 * s2) * qd
        p2 = pAs[j, 2] + (c2 * s0 + c4 * s1 + c5 * s2) * qd
    for i in range(start, -1, -1):
        A0 = Ilink[i, 0] + c0
        A1 = Ilink[i, 1] + c1
        A2 = Ilink[i, 2] + c2
        A3 = Ilink[i, 3] + c3
        A4 = Ilink[i, 4] + c4
        A5 = Ilink[i, 5] + c5
        s0 = S[i, 0]
        s1 = S[i, 1]
        s2 = S[i, 2]
        U0 = A0 * s0 + A1 * s1 + A2 * s2
        U1 = A1 * s0 + A3 * s1 + A4 * s2
        U2 = A2 * s0 + A4 * s1 + A5 * s2
        if presc[i]:
            IAs[i, 0] = A0
            IAs[i, 1] = A1
            IAs[i, 2] = A2
            IAs[i, 3] = A3
            IAs[i, 4] = A4
            IAs[i, 5] = A5
            pAs[i, 0] = p0
            pAs[i, 1] = p1
            pAs[i, 2] = p2
            qd = val[i]
            c0, c1, c2, c3, c4, c5 = A0, A1, A2, A3, A4, A5
            p0 += U0 * qd
            p1 += U1 * qd
            p2 += U2 * qd
        else:
            Dd = s0 * U0 + s1 * U1 + s2 * U2
            if not (Dd > 0.0) or not math.isfinite(Dd):
                return False
            uu = tau[i] - (s0 * p0 + s1 * p1 + s2 * p2)
            U[i, 0] = U0
            U[i, 1] = U1
            U[i, 2] = U2
            r = 1.0 / Dd
            D[i] = r
            u[i] = uu
            c0 = A0 - U0 * U0 * r
            c1 = A1 - U0 * U1 * r
            c2 = A2 - U0 * U2 * r
            c3 = A3 - U1 * U1 * r
            c4 = A4 - U1 * U2 * r
            c5 = A5 - U2 * U2 * r
            k = uu * r
            p0 += U0 * k
            p1 += U1 * k
            p2 += U2 * k
    a0 = a1 = a2 = 0.0
    for i in range(n):
        s0 = S[i, 0]
        s1 = S[i, 1]
        s2 = S[i, 2]
        if presc[i]:
            qd = val[i]
            a0 += s0 * qd
            a1 += s1 * qd
            a2 += s2 * qd
            f0 = IAs[i, 0] * a0 + IAs[i, 1] * a1 + IAs[i, 2] * a2 + pAs[i, 0]
            f1 = IAs[i, 1] * a0 + IAs[i, 3] * a1 + IAs[i, 4] * a2 + pAs[i, 1]
            f2 = IAs[i, 2] * a0 + IAs[i, 4] * a1 + IAs[i, 5] * a2 + pAs[i, 2]
            lam[i] = s0 * f0 + s1 * f1 + s2 * f2
            x[i] = qd
        else:
            qd = (u[i] - (U[i, 0] * a0 + U[i, 1] * a1 + U[i, 2] * a2)) * D[i]
            lam[i] = 0.0
            x[i] = qd
            a0 += s0 * qd
            a1 += s1 * qd
            a2 += s2 * qd
    return True


@njit(cache=True)
def inverse_diagonal(S, U, D, out):
    """``out[i] = (Mq^-1)_ii`` (n,) in O(N) from a free :func:`sweep`'s U and D (1/D_i).

    With the force propagator ``P_i = 1 - U_i s_i^T / D_i`` and the apparent inverse
    inertia of link i, ``Omega_i = P_i^T Omega_(i-1) P_i + s_i s_i^T / D_i``
    (``Omega_-1 = 0``, the world), a unit force on joint i gives
    ``(Mq^-1)_ii = 1/D_i + U_i^T Omega_(i-1) U_i / D_i^2``.
    """
    n = S.shape[0]
    O = np.zeros((3, 3))
    T = np.empty((3, 3))
    Pm = np.empty((3, 3))
    for i in range(n):
        r = D[i]
        uOu = 0.0
        for a in range(3):
            for b in range(3):
                uOu += U[i, a] * O[a, b] * U[i, b]
        out[i] = r + uOu * r * r
        for a in range(3):
            for b in range(3):
                Pm[a, b] = (1.0 if a == b else 0.0) - U[i, a] * S[i, b] * r
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += O[a, c] * Pm[c, b]
                T[a, b] = acc
        for a in range(3):
            for b in range(3):
                acc = 0.0
                for c in range(3):
                    acc += Pm[c, a] * T[c, b]
                O[a, b] = acc + S[i, a] * S[i, b] * r
