"""Compiled O(N) kernels of the fast step (numba, ``cache=True``); see :mod:`fast_step`.

Planar spatial algebra in world coordinates at the world origin, exactly the
content of Legnani's W (physics.md section 3): a body velocity is
``V = (omega, vOx, vOz)`` (rad/s, m/s) with the velocity of a world point (x, z) of
the body ``vx = a . V``, ``vz = b . V``, ``a = (z, 1, 0)``, ``b = (-x, 0, 1)``.
Joint motion vectors: heave ``s = (0, 0, 1)``, hinge at node (x_h, z_h)
``s = (1, -z_h, x_h)`` (from ``L = [[0,0,1,-z_h],[0,0,0,0],[-1,0,0,x_h],[0,0,0,0]]``).
A spatial force ``f = (c_y about the origin N m, fx N, fz N)`` has power ``f . V``;
a force (fx, fz) at (x, z) is ``fx a + fz b``. A body's 3x3 inertia at the origin is
``sum m_x a a^T + m_z b b^T + I_c e_w e_w^T`` over (anisotropic) point masses, so the
added heave mass and the moving-mass vehicle are point masses with m_x = 0.
Then ``Mq = sum_k J_k^T I_k J_k`` and ``Mq^-1 tau`` is the articulated-body recursion
(:func:`sweep`), O(N), with the hybrid-dynamics variant for hinges held at a stop.

Chain layout: link 0 is massless (after the heave joint), link i >= 1 is pontoon
i-1, moved by joints 0..i. Inertias are stored as 6 numbers
``(I00, I01, I02, I11, I12, I22)``.

Everything here is pure arithmetic on arrays; no Python objects, no rclpy.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# parameter vector layout (see fast_step.params)
P_L, P_HINGE_H, P_CX, P_CZ, P_DECK_E, P_MASS, P_IC, P_DM, P_DI, P_RGB, P_DEPTH, \
    P_NONLIN, P_CZD, P_CTH, P_KL, P_CL, P_KR, P_CR, P_ZEQ, P_MOVING_MASS, P_FOOT, \
    P_ALPHA0, P_N, P_G, P_HAS_L, P_HAS_R = range(26)
N_PARAMS = 26

#: Rows of a workspace's float matrix ``wf`` (:func:`workspace`), each n = N + 1 long:
#: pitch, pitch rate, node x/z, node velocities, velocity-only node accelerations
#: (N + 1), the sweep's right-hand sides, solutions and pivots, the QP's bounds (N - 1).
(W_TH, W_OM, W_NX, W_NZ, W_VNX, W_VNZ, W_ANX, W_ANZ, W_TAU, W_IMP, W_P, W_X, W_LAM, W_D,
 W_U, W_VF, W_DG, W_ZERO, W_VAL, W_LO, W_HI, W_Y) = range(22)
N_WF = 22

#: status codes of :func:`step_kernel`
OK, NOT_PD, QP_FAIL, NOT_FINITE = 0, 1, 2, 3

_G1 = 0.5 - 0.5 / math.sqrt(3.0)
_G2 = 0.5 + 0.5 / math.sqrt(3.0)


@njit(cache=True)
def _point_force(f, k, x, z, fx, fz):
    f[k, 0] += z * fx - x * fz
    f[k, 1] += fx
    f[k, 2] += fz


@njit(cache=True)
def _vertical_mass(I, k, x, mu):
    """``mu b b^T`` with ``b = (-x, 0, 1)``: a mass that follows only vertically."""
    I[k, 0] += mu * x * x
    I[k, 2] -= mu * x
    I[k, 5] += mu


@njit(cache=True)
def workspace(n):
    """The work arrays of one step for a chain of n = N + 1 coordinates, in five blocks
    (a step allocates nothing else; passing them in from Python was tried and cost more
    in argument unboxing than the allocations it saved): ``(wf (N_WF, n) float, w6
    (2, n, 6) float (link and articulated inertias), w3 (5, n, 3) float (joint axes,
    articulated bias forces, U, pontoon forces f and impulses fi), wb (2, n) bool
    (prescribed joints, QP point hinges), wi (2, n) int8 (QP sides: current, next))``.
    Row W_ZERO stays zero."""
    wf = np.empty((N_WF, n))
    wf[W_ZERO, :] = 0.0
    wb = np.zeros((2, n), dtype=np.bool_)
    return wf, np.empty((2, n, 6)), np.empty((5, n, 3)), wb, np.empty((2, n), dtype=np.int8)


@njit(cache=True)
def kinematics(par, q, dq, th, om, nx, nz, vnx, vnz, anx, anz):
    """Pitch th, rate om (N,); nodes (nx, nz), their velocities and velocity-only
    accelerations (N+1,), by recursion along the chain (m, m/s, m/s^2)."""
    N = th.shape[0]
    l = par[P_L]
    t = 0.0
    w = 0.0
    cx = 0.0
    cz = 0.0
    nx[0] = 0.0
    nz[0] = q[0]
    vnx[0] = 0.0
    vnz[0] = dq[0]
    anx[0] = 0.0
    anz[0] = 0.0
    for k in range(N):
        t += q[k + 1]
        w += dq[k + 1]
        th[k] = t
        om[k] = w
        c = math.cos(t)
        s = math.sin(t)
        dx = l * c
        dz = -l * s
        cx += dx
        cz += dz
        nx[k + 1] = cx
        nz[k + 1] = cz + q[0]
        vnx[k + 1] = vnx[k] + w * dz
        vnz[k + 1] = vnz[k] - w * dx
        anx[k + 1] = anx[k] - w * w * dx
        anz[k + 1] = anz[k] - w * w * dz


@njit(cache=True)
def loads(par, q, dq, vx, vv, va, vm, landing, x_next, with_impulse, th, om, nx, nz,
          Ilink, S, tau, imp, vnx, vnz, anx, anz, f, fi):
    """Link inertias Ilink (n, 6), joint motion vectors S (n, 3), generalised forces
    ``tau = Q - C`` (n,) and the generalised vehicle impulse imp (n,) (kink/landing),
    every term of :func:`dynamics.assemble` and :func:`integrator.step`.

    vx, vv, va, vm: vehicle deck abscissa (m), speed (m/s), along-deck acceleration
    (m/s^2) and mass (kg); ``landing``: a point moving mass arrives from the shore in
    this step (its load is then taken at x = 0); x_next (m): its abscissa after the
    step (for kink impulses); ``with_impulse``: compute imp (else zero). Work arrays
    vnx, vnz, anx, anz (N + 1,) and f, fi (N, 3) (overwritten).
    """
    N = th.shape[0]
    n = N + 1
    l = par[P_L]
    hh = par[P_HINGE_H]
    g = par[P_G]
    mass = par[P_MASS]
    dm = par[P_DM]
    kinematics(par, q, dq, th, om, nx, nz, vnx, vnz, anx, anz)
    for k in range(N):
        for j in range(3):
            f[k, j] = 0.0
            fi[k, j] = 0.0
    Ilink[0, :] = 0.0
    Ic = par[P_IC] + par[P_DI]
    rgb = par[P_RGB]
    depth = par[P_DEPTH]
    nonlin = par[P_NONLIN] > 0.5
    czd = par[P_CZD]
    cth = par[P_CTH]
    for k in range(N):
        c = math.cos(th[k])
        s = math.sin(th[k])
        w = om[k]
        # centroid: rigid mass (isotropic) + added heave mass (vertical only)
        rx = c * par[P_CX] + s * par[P_CZ]
        rz = -s * par[P_CX] + c * par[P_CZ]
        x = nx[k] + rx
        z = nz[k] + rz
        I = Ilink[k + 1]
        I[0] = mass * (x * x + z * z) + Ic + dm * x * x
        I[1] = mass * z
        I[2] = -(mass + dm) * x
        I[3] = mass
        I[4] = 0.0
        I[5] = mass + dm
        acx = anx[k] - w * w * rx
        acz = anz[k] - w * w * rz
        vcz = vnz[k] - w * rx
        # rigid bias and gravity (-m (a_c - g)), added-mass bias, heave damping
        _point_force(f, k, x, z, -mass * acx, -mass * (acz + g) - dm * acz - czd * vcz)
        f[k, 0] -= cth * w
        # buoyancy along the keel: -z_keel(s) = e0 + e1 s, clamp to [0, D] if nonlinear
        e0 = -nz[k] + hh * c
        e1 = s
        b0 = 0.0
        b1 = l
        b2 = l
        npieces = 1
        if nonlin:
            npieces = 3
            if e1 != 0.0:
                u1 = -e0 / e1
                u2 = (depth - e0) / e1
            else:
                u1 = -1.0
                u2 = -1.0
            if u2 < u1:
                u1, u2 = u2, u1
            b1 = min(max(u1, 0.0), l)
            b2 = min(max(u2, 0.0), l)
        for p in range(npieces):
            if npieces == 1:
                lo, hi = 0.0, l
            elif p == 0:
                lo, hi = b0, b1
            elif p == 1:
                lo, hi = b1, b2
            else:
                lo, hi = b2, l
            h = hi - lo
            for gq in range(2):
                sq = lo + h * (_G1 if gq == 0 else _G2)
                d = e0 + e1 * sq
                if nonlin:
                    d = min(max(d, 0.0), depth)
                fz = rgb * d * (0.5 * h)
                xk = nx[k] + c * sq - s * hh
                f[k, 0] -= xk * fz
                f[k, 2] += fz
    # end supports
    zeq = par[P_ZEQ]
    if par[P_HAS_L] > 0.5:
        fz = -par[P_KL] * (nz[0] - zeq) - par[P_CL] * vnz[0]
        _point_force(f, 0, nx[0], nz[0], 0.0, fz)
    if par[P_HAS_R] > 0.5:
        fz = -par[P_KR] * (nz[N] - zeq) - par[P_CR] * vnz[N]
        _point_force(f, N - 1, nx[N], nz[N], 0.0, fz)
    # vehicle
    if vm > 0.0:
        mm = par[P_MOVING_MASS] > 0.5
        foot = par[P_FOOT]
        e = par[P_DECK_E]
        xv = 0.0 if landing else vx
        Lb = N * l
        if foot <= 0.0:
            if 0.0 <= xv <= Lb:
                k = min(int(math.floor(xv / l)), N - 1)
                _vehicle_point(f, Ilink, k, xv - k * l, vm, e, mm, vv, va, g, th, om,
                               nx, nz, vnx, vnz, anx, anz)
        else:
            a = max(xv - 0.5 * foot, 0.0)
            b = min(xv + 0.5 * foot, Lb)
            if b > a:
                k0 = min(int(math.floor(a / l)), N - 1)
                k1 = min(int(math.floor(b / l)), N - 1)
                for k in range(k0, k1 + 1):
                    lo = max(a, k * l)
                    hi = min(b, (k + 1) * l)
                    if hi > lo:
                        h = hi - lo
                        mu = vm * (0.5 * h / foot)
                        for gq in range(2):
                            sq = (lo - k * l) + h * (_G1 if gq == 0 else _G2)
                            _vehicle_point(f, Ilink, k, sq, mu, e, mm, vv, va, g, th, om,
                                           nx, nz, vnx, vnz, anx, anz)
            if mm:
                # mass flux over kinks under the footprint and landing from the shore
                rho_v = vm / foot
                lo = xv - 0.5 * foot
                hi = xv + 0.5 * foot
                for j in range(1, N):
                    xj = j * l
                    if lo < xj < hi:
                        dg = -math.sin(th[j]) + math.sin(th[j - 1])
                        _point_force(f, j - 1, nx[j], nz[j], 0.0, -rho_v * vv * vv * dg)
                if lo < 0.0 < hi:
                    u = vnz[0] - math.sin(th[0]) * vv
                    _point_force(f, 0, nx[0], nz[0], 0.0, -rho_v * vv * u)
        if with_impulse and mm and foot <= 0.0:
            if landing:
                u = vnz[0] - math.sin(th[0]) * vv
                _point_force(fi, 0, nx[0], nz[0], 0.0, -vm * u)
            else:
                k0f = math.floor(vx / l)
                k1f = math.floor(x_next / l)
                if not (k1f == k0f or x_next < 0.0 or vx > Lb):
                    if k1f > k0f:
                        lo_n, hi_n = int(k0f) + 1, int(k1f)
                    else:
                        lo_n, hi_n = int(k1f) + 1, int(k0f)
                    for node in range(max(lo_n, 1), min(hi_n, N - 1) + 1):
                        if vv >= 0:
                            left, right = node - 1, node
                        else:
                            left, right = node, node - 1
                        dg = -math.sin(th[right]) + math.sin(th[left])
                        _point_force(fi, node - 1, nx[node], nz[node], 0.0, -vm * dg * vv)
    # joint motion vectors and projection tau_i = s_i . sum_{k >= b(i)} f_k
    S[0, 0] = 0.0
    S[0, 1] = 0.0
    S[0, 2] = 1.0
    for i in range(1, n):
        S[i, 0] = 1.0
        S[i, 1] = -nz[i - 1]
        S[i, 2] = nx[i - 1]
    F0 = F1 = F2 = 0.0
    G0 = G1 = G2 = 0.0
    for i in range(n - 1, 0, -1):
        k = i - 1
        F0 += f[k, 0]
        F1 += f[k, 1]
        F2 += f[k, 2]
        G0 += fi[k, 0]
        G1 += fi[k, 1]
        G2 += fi[k, 2]
        tau[i] = F0 + S[i, 1] * F1 + S[i, 2] * F2
        imp[i] = G0 + S[i, 1] * G1 + S[i, 2] * G2
    tau[0] = F2
    imp[0] = G2


@njit(cache=True)
def _vehicle_point(f, Ilink, k, sq, mu, e, mm, vv, va, g, th, om, nx, nz, vnx, vnz, anx, anz):
    c = math.cos(th[k])
    s = math.sin(th[k])
    rx = c * sq + s * e
    rz = -s * sq + c * e
    x = nx[k] + rx
    fz = -mu * g
    if mm:
        w = om[k]
        _vertical_mass(Ilink, k + 1, x, mu)
        az = anz[k] - w * w * rz
        fz -= mu * (az - 2.0 * vv * c * w - s * va)
    _point_force(f, k, x, nz[k] + rz, 0.0, fz)


@njit(cache=True)
def sweep(Ilink, S, tau, presc, val, x, lam, IAs, pAs, U, D, u):
    """Articulated-body (hybrid-dynamics) solve of ``Mq x = tau + E_A^T lam``, O(N).

    Joints with ``presc[i]`` have prescribed ``x[i] = val[i]`` and unknown generalised
    force ``lam[i]``; the others have force ``tau[i]`` (lam 0). A prescribed joint passes
    its child's articulated inertia through rigidly. Work arrays IAs (n, 6), pAs (n, 3),
    U (n, 3), D (n,) (the reciprocal pivots 1/D_i, so that the forward pass multiplies:
    it ran 1.7x faster than dividing), u (n,). Returns False when an articulated pivot
    is not positive and finite (Mq not positive definite).
    """
    return _sweep_from(Ilink, S, tau, presc, val, x, lam, IAs, pAs, U, D, u, S.shape[0] - 1)


@njit(cache=True)
def _sweep_from(Ilink, S, tau, presc, val, x, lam, IAs, pAs, U, D, u, start):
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
    return _sweep_from(Ilink, S, zero, presc, val, x, lam, IAs, pAs, U, D, u, start)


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
       started cold, as the reference's fallback; dropping all wrong-signed multipliers
       at once was tried and took 5x more rounds).
    With every hinge at a stop PDAS thrashes (hinges flip between their stops, even
    from a set two hinges off the solution) and the primal method changes one hinge per
    round, so the rounds grow with N (about N^0.4). A Mehrotra interior point on the
    same QP (each iteration one articulated-body factor of Mq + diag(z/s) and two
    solves) was tried: ~20 iterations whatever N, but near-degenerate hinges (free,
    1e-6 rad/s off a bound) delay the identification of the active set, and it was
    0.6-0.9x as fast as this at N = 100..3000 (benchmarks/README.md), so it is not kept.
    ``pdas_rounds=0`` runs only step 2. Every round is one O(N) sweep;
    ``stats`` (2,) int64 += (PDAS sweeps, primal sweeps). ``wf, w6, w3, wb, wi``: a
    :func:`workspace` (its rows W_X .. W_Y, IAs, pAs, U and wb, wi are overwritten; vf,
    invD must not be views of those rows).
    Returns a status code; fills side (h,) int8, imp (h,) N m s, vnext (n,)."""
    n = vf.shape[0]
    h = n - 2
    lo = wf[W_LO, :h]
    hi = wf[W_HI, :h]
    vmax = 0.0
    for k in range(h):
        lo[k] = (-alpha0 - a[k]) / dt - vf[k + 2]
        hi[k] = (alpha0 - a[k]) / dt - vf[k + 2]
        vmax = max(vmax, abs(vf[k + 2]))
    scale = tol * max(1.0, vmax, alpha0 / dt)
    no_warm = True
    inside = True
    for k in range(h):
        if warm[k] != 0:
            no_warm = False
        if lo[k] > scale or hi[k] < -scale:
            inside = False
    if h == 0 or (no_warm and inside):
        for i in range(n):
            vnext[i] = vf[i]
        for k in range(h):
            side[k] = 0
            imp[k] = 0.0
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


@njit(cache=True)
def step_kernel(par, q, dq, warm, vx, vv, va, vm, dt, q_out, dq_out, side_out, imp_out, stats):
    """One Moreau-Jean step (same physics as :func:`integrator.step`); writes q_out,
    dq_out (n,), side_out (N-1,) int8, imp_out (N-1,) N m s; adds the QP's sweeps to
    stats (2,) int64 (PDAS, primal). Returns a status code."""
    n = q.shape[0]
    N = n - 1
    wf, w6, w3, wb, wi = workspace(n)
    x_next = vx + vv * dt + 0.5 * va * dt * dt
    point_mm = par[P_MOVING_MASS] > 0.5 and par[P_FOOT] <= 0.0 and vm > 0.0
    landing = point_mm and vx < 0.0 <= x_next
    th = wf[W_TH, :N]
    om = wf[W_OM, :N]
    nx = wf[W_NX]
    nz = wf[W_NZ]
    Ilink = w6[0]
    S = w3[0]
    tau = wf[W_TAU]
    imp = wf[W_IMP]
    loads(par, q, dq, vx, vv, va, vm, landing, x_next, True, th, om, nx, nz, Ilink, S, tau, imp,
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
        dg = wf[W_DG]
        inverse_diagonal(S, U, D, dg)
        invD = dg[2:]
        st = project(Ilink, S, vf, q[2:], alpha0, dt, warm, invD, side_out, imp_out, dq_out,
                     1e-12, 12, stats, wf, w6, w3, wb, wi)
        if st != OK:
            return st
    else:
        for i in range(n):
            dq_out[i] = vf[i]
        for k in range(N - 1):
            side_out[k] = 0
            imp_out[k] = 0.0
    for i in range(n):
        q_out[i] = q[i] + dt * dq_out[i]
        if not (math.isfinite(q_out[i]) and math.isfinite(dq_out[i])):
            return NOT_FINITE
    return OK
