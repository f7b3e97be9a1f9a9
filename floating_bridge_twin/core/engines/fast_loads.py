"""The fast engine's loads: kinematics, link inertias, joint axes and generalised forces
(numba, ``cache=True``), the content of :func:`dynamics.assemble` in O(N).

Planar spatial algebra in world coordinates at the world origin, exactly the
content of Legnani's W (docs/physics.md section 3): a body velocity is
``V = (omega, vOx, vOz)`` (rad/s, m/s) with the velocity of a world point (x, z) of
the body ``vx = a . V``, ``vz = b . V``, ``a = (z, 1, 0)``, ``b = (-x, 0, 1)``.
Joint motion vectors: heave ``s = (0, 0, 1)``, hinge at node (x_h, z_h)
``s = (1, -z_h, x_h)`` (from ``L = [[0,0,1,-z_h],[0,0,0,0],[-1,0,0,x_h],[0,0,0,0]]``).
A spatial force ``f = (c_y about the origin N m, fx N, fz N)`` has power ``f . V``;
a force (fx, fz) at (x, z) is ``fx a + fz b``. A body's 3x3 inertia at the origin is
``sum m_x a a^T + m_z b b^T + I_c e_w e_w^T`` over (anisotropic) point masses, so the
added heave mass and the moving-mass vehicle are point masses with m_x = 0.
Then ``Mq = sum_k J_k^T I_k J_k`` and ``Mq^-1 tau`` is the articulated-body recursion
of :mod:`fast_sweep`.

Chain layout: link 0 is massless (after the heave joint), link i >= 1 is pontoon
i-1, moved by joints 0..i. Inertias are stored as 6 numbers
``(I00, I01, I02, I11, I12, I22)``.
"""

from __future__ import annotations

import math

from numba import njit

from floating_bridge_twin.core.engines.fast_layout import (
    P_CL, P_CR, P_CTH, P_CX, P_CZ, P_CZD, P_DECK_E, P_DEPTH, P_DI, P_DM, P_G, P_HAS_L,
    P_HAS_R, P_HINGE_H, P_IC, P_KL, P_KR, P_L, P_MASS, P_MOVING_MASS, P_NONLIN, P_RGB, P_ZEQ)

__all__ = ['kinematics', 'loads']

#: Two-point Gauss-Legendre abscissae on [0, 1]: exact for the keel's piecewise-linear
#: depth and its moment.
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
def loads(par, q, dq, veh, dt, with_impulse, th, om, nx, nz, Ilink, S, tau, imp, vnx, vnz,
          anx, anz, f, fi):
    """Link inertias Ilink (n, 6), joint motion vectors S (n, 3), generalised forces
    ``tau = Q - C`` (n,) and the generalised vehicle impulse imp (n,) (kink/landing),
    every term of :func:`dynamics.assemble` and of the reference step
    (:func:`floating_bridge_twin.core.engines.reference.step`).

    veh (K, 5): the vehicle table (:func:`floating_bridge_twin.core.vehicle.vehicle_table`:
    deck abscissa m, speed m/s, along-deck acceleration m/s^2, mass kg, footprint m per
    vehicle); dt (s): the step, for each vehicle's abscissa after it, x_next (kink
    impulses), and whether a point moving mass arrives from the shore in this step
    (``landing``: its load is then taken at x = 0); ``with_impulse``: compute imp (else
    zero, and no vehicle is landing). Work arrays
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
    # vehicles: each row of the table loaded as a lone vehicle, the loads summed
    mm = par[P_MOVING_MASS] > 0.5
    for r in range(veh.shape[0]):
        vx = veh[r, 0]
        vv = veh[r, 1]
        va = veh[r, 2]
        vm = veh[r, 3]
        foot = veh[r, 4]
        if vm > 0.0:
            landing = False
            x_next = 0.0
            if with_impulse:
                x_next = vx + vv * dt + 0.5 * va * dt * dt
                landing = mm and foot <= 0.0 and vx < 0.0 <= x_next
            _vehicle(par, vx, vv, va, vm, foot, landing, x_next, with_impulse, th, om, nx, nz,
                     Ilink, vnx, vnz, anx, anz, f, fi)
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
def _vehicle(par, vx, vv, va, vm, foot, landing, x_next, with_impulse, th, om, nx, nz,
             Ilink, vnx, vnz, anx, anz, f, fi):
    """One vehicle's loads (into f, Ilink) and kink/landing impulse (into fi): deck
    abscissa vx (m), speed vv (m/s), acceleration va (m/s^2), mass vm (kg), footprint
    foot (m); ``landing``/x_next as for :func:`loads`."""
    N = th.shape[0]
    l = par[P_L]
    g = par[P_G]
    mm = par[P_MOVING_MASS] > 0.5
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
