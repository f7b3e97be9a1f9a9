"""The fast engine under ``hydro.model: bem`` (docs/physics.md sections 10-11).

A_inf couples every pontoon to its neighbours through the water, which the per-body
articulated-body recursion cannot carry (its inertias are per link). This path keeps the
O(N) compiled kernels for everything else and goes dense for the mass matrix:

- forces, link inertias and joint axes by :func:`fast_loads.loads` (O(N));
- ``Mq = sum_k J_k^T I_k J_k`` assembled from them by suffix sums of the link inertias
  (:func:`dense_mass`, O(N^2), independent of the reference's homogeneous-matrix Mq);
- the DOF Jacobian G and the velocity-only DOF accelerations from the compiled node
  kinematics (:func:`dof_jacobian`), ``Mq += G^T (A_inf + D0) G``;
- the memory force from the banded pontoon blocks (:func:`memory_force`, O(N R r)) and
  the radiation state update (:func:`advance`, O(N r));
- dense Cholesky and the hinge QP of :func:`hinges.project_velocity` ported to numba
  (:mod:`fast_dense`), all in one compiled call (:func:`bem_kernel`).

So the step costs O(N^2 R) assembly and an O(N^3) factorisation: fine at N = 15 (the
reference bridge), not at N = 1000; the memory force itself is O(N R r)
(benchmarks/README.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from floating_bridge_twin.core.engines.fast_common import advance_positions, no_stops
from floating_bridge_twin.core.engines.fast_dense import cho_solve_into, cholesky, project_dense
from floating_bridge_twin.core.engines.fast_layout import (
    NOT_FINITE, NOT_PD, OK, P_ALPHA0, P_L, QP_FAIL)
from floating_bridge_twin.core.engines.fast_loads import loads
from floating_bridge_twin.core.vehicle import vehicle_table

__all__ = ['dense_mass', 'dof_jacobian', 'memory_force', 'advance', 'band_weights', 'state_floats',
           'bem_kernel',
           'bem_step', 'warm_up']


@njit(cache=True)
def dense_mass(Ilink, S, out):
    """Mq (n, n) from the link inertias Ilink (n, 6) at the world origin and the joint axes
    S (n, 3): joint i moves links i..N, so ``Mq[i, m] = s_i . (sum_{k >= max(i, m)} I_k) s_m``."""
    n = S.shape[0]
    acc = np.zeros(6)
    for m in range(n - 1, -1, -1):
        for j in range(6):
            acc[j] += Ilink[m, j]
        I00, I01, I02, I11, I12, I22 = acc[0], acc[1], acc[2], acc[3], acc[4], acc[5]
        s0, s1, s2 = S[m, 0], S[m, 1], S[m, 2]
        w0 = I00 * s0 + I01 * s1 + I02 * s2
        w1 = I01 * s0 + I11 * s1 + I12 * s2
        w2 = I02 * s0 + I12 * s1 + I22 * s2
        for i in range(m + 1):
            v = S[i, 0] * w0 + S[i, 1] * w1 + S[i, 2] * w2
            out[i, m] = v
            out[m, i] = v


@njit(cache=True)
def dof_jacobian(par, zeta, th, om, nx, nz, anz, G, gd):
    """G (2N, n) and gd (2N,) of :func:`cummins.dof_jacobian` from the compiled node
    kinematics: the waterplane centre of pontoon k at ``(l/2, zeta)`` in its frame."""
    N = th.shape[0]
    n = N + 1
    hl = 0.5 * par[P_L]
    G[:, :] = 0.0
    for k in range(N):
        c = math.cos(th[k])
        s = math.sin(th[k])
        x = nx[k] + c * hl + s * zeta
        rz = -s * hl + c * zeta
        G[2 * k, 0] = 1.0
        for i in range(1, n):
            f = 0 if i == 1 else i - 1
            if f > k:
                break
            G[2 * k, i] = nx[f] - x
            G[2 * k + 1, i] = 1.0
        gd[2 * k] = anz[k] - om[k] * om[k] * rz
        gd[2 * k + 1] = 0.0


_FM = {'reassoc', 'nsz', 'contract'}     # reassociation of the memory force's sums only
#: Chunk (floats) of a shared row's weights kept in L1 while the rows that share it pass.
_CHUNK = 512


@njit(cache=True, fastmath=_FM)
def _band_row(W, u, R, zf, out, i, stride):
    """Memory force of pontoon i's two DOFs from row u of W (band clipped at the ends)."""
    N = zf.shape[0] // stride
    jlo = max(0, i - R)
    jhi = min(N - 1, i + R)
    k0 = (jlo - (i - R)) * stride
    g0 = jlo * stride
    L = (jhi - jlo + 1) * stride
    # 1-d slices, both DOFs in one pass over the state: the loop vectorises (2-d
    # indexing here ran 20x slower) and reads the state once
    zs = zf[g0:g0 + L]
    w0 = W[u, 0, k0:k0 + L]
    w1 = W[u, 1, k0:k0 + L]
    acc0 = 0.0
    acc1 = 0.0
    for k in range(L):
        acc0 += w0[k] * zs[k]
        acc1 += w1[k] * zs[k]
    out[2 * i] = acc0
    out[2 * i + 1] = acc1


@njit(cache=True, fastmath=_FM)
def memory_force(W, row, R, zf, out):
    """Explicit step-mean memory force out (2N,) ``-(1/dt) Re sum C g z`` (N, N m).

    zf (2N 2r,): the radiation state z (2N, r) complex viewed as interleaved floats (re, im
    of each pole, DOF after DOF); W (U, 2, (2R+1) 2 2r): for each distinct pontoon row the
    weights of its two DOFs on the states of pontoons i-R..i+R, ``-(1/dt) (Re (C g), -Im (C g))``
    interleaved as zf, so each force is a contiguous dot product (vectorised: the
    reassociation of these sums is allowed here and nowhere else); row (N,) int64: the row of
    W of each pontoon (the interior of a long bridge shares one, :func:`band_weights`).
    Consecutive pontoons sharing a row with its full band are done chunk by chunk of the
    row (:data:`_CHUNK` floats), so the shared weights stay in L1 instead of streaming from
    L2 once per pontoon (at N = 1000, R = 14, r = 28: 3.2 ms against 5.0 ms, loaded machine)."""
    N = row.shape[0]
    stride = zf.shape[0] // N                    # floats of state per pontoon (2 DOFs)
    Lf = (2 * R + 1) * stride
    i = 0
    while i < N:
        j = i
        while j + 1 < N and row[j + 1] == row[i]:
            j += 1
        a = max(i, R)                            # rows i..j share W[row[i]]; a..b have
        b = min(j, N - 1 - R)                    # their full band
        if b - a < 4:
            for k in range(i, j + 1):
                _band_row(W, row[k], R, zf, out, k, stride)
        else:
            for k in range(i, a):
                _band_row(W, row[k], R, zf, out, k, stride)
            for k in range(b + 1, j + 1):
                _band_row(W, row[k], R, zf, out, k, stride)
            for k in range(a, b + 1):
                out[2 * k] = 0.0
                out[2 * k + 1] = 0.0
            for c0 in range(0, Lf, _CHUNK):
                c1 = min(Lf, c0 + _CHUNK)
                w0 = W[row[i], 0, c0:c1]
                w1 = W[row[i], 1, c0:c1]
                for k in range(a, b + 1):
                    base = (k - R) * stride
                    zs = zf[base + c0:base + c1]
                    acc0 = 0.0
                    acc1 = 0.0
                    for q in range(c1 - c0):
                        acc0 += w0[q] * zs[q]
                        acc1 += w1[q] * zs[q]
                    out[2 * k] += acc0
                    out[2 * k + 1] += acc1
        i = j + 1


@njit(cache=True)
def advance(z, e, g, u, out):
    """Radiation state after a step: ``out = e z + g u`` ((2N, r) complex; u (2N,))."""
    m, r = z.shape
    for j in range(m):
        for p in range(r):
            out[j, p] = e[p] * z[j, p] + g[p] * u[j]


def band_weights(rad, dt):
    """(W, row) of :func:`memory_force` for step dt (s), cached on the realisation: W (U, 2,
    (2R+1) 2 2r) the distinct pontoon rows of ``-(1/dt) (Re C g, -Im C g)``, row (N,) int64.
    A row equal (bit for bit) to the previous distinct one is shared, so the interior of a
    bridge extended from a shorter database (identical rows, :func:`radiation.build_radiation`)
    costs one row of residues, whatever N."""
    key = ('band', dt)
    hit = rad._disc.get(key)
    if hit is None:
        N, r = rad.n_pontoons, rad.poles.size
        g = rad.discrete(dt)[1]
        Cg = rad.blocks * g                                   # (N, 2R+1, 2, 2, r)
        Cg = np.ascontiguousarray(Cg.transpose(0, 2, 1, 3, 4))   # (N, a, d, b, p)
        w = np.stack([Cg.real, -Cg.imag], axis=-1).reshape(N, 2, -1) * (-1.0 / dt)
        row = np.zeros(N, np.int64)
        keep = [0]
        for i in range(1, N):
            if np.array_equal(w[i], w[keep[-1]]):
                row[i] = len(keep) - 1
            else:
                keep.append(i)
                row[i] = len(keep) - 1
        hit = (np.ascontiguousarray(w[keep]), row)
        rad._disc[key] = hit
    return hit


def state_floats(z):
    """The complex radiation state z (2N, r) as the interleaved floats (2N 2r,) of
    :func:`memory_force` (a view, no copy)."""
    return np.ascontiguousarray(z).view(np.float64).reshape(-1)


@njit(cache=True)
def bem_kernel(par, zeta, q, dq, warm, veh, dt, A_inf, A_eff, D0, W, row, R, z, e, g,
               q_out, dq_out, side, imp_out, z_out):
    """One Moreau-Jean step under ``bem`` (the reference's :func:`reference.step` with
    :func:`cummins.bem_terms`): writes q_out, dq_out (n,), side (N-1,) int8, imp_out
    (N-1,), z_out (2N, r); veh (K, 5) the vehicle table (:func:`fast_loads.loads`);
    W, row, R the memory force's weights (:func:`band_weights`, :func:`memory_force`);
    returns a status code of :mod:`fast_layout`."""
    N = q.shape[0] - 1
    n = N + 1
    m = 2 * N
    th, om = np.empty(N), np.empty(N)
    nx, nz = np.empty(n), np.empty(n)
    vnx, vnz, anx, anz = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    Ilink, S = np.empty((n, 6)), np.empty((n, 3))
    tau, imp = np.empty(n), np.empty(n)
    loads(par, q, dq, veh, dt, True, th, om, nx, nz, Ilink, S, tau,
          imp, vnx, vnz, anx, anz, np.empty((N, 3)), np.empty((N, 3)))
    Mq = np.empty((n, n))
    dense_mass(Ilink, S, Mq)
    G = np.empty((m, n))
    gd = np.empty(m)
    dof_jacobian(par, zeta, th, om, nx, nz, anz, G, gd)
    F = np.empty(m)
    memory_force(W, row, R, z.view(np.float64).reshape(-1), F)
    # DOF force f = F - A_inf gd - D0 u / dt, u = G dq; Mq += G^T A_eff G (BLAS)
    u = np.dot(G, dq)
    f = F - np.dot(A_inf, gd) - np.dot(D0, u) / dt
    Mq += np.dot(G.T, np.dot(A_eff, G))
    p = np.empty(n)
    Gf = np.dot(G.T, f)
    for i in range(n):
        p[i] = dt * (tau[i] + Gf[i]) + imp[i]
    L = np.empty((n, n))
    if not cholesky(Mq, L):
        return NOT_PD
    vf = np.empty(n)
    cho_solve_into(L, p, vf)
    for i in range(n):
        vf[i] += dq[i]
    alpha0 = par[P_ALPHA0]
    if alpha0 >= 0.0 and N > 1:
        st = project_dense(L, vf, q[2:], alpha0, dt, warm, 1e-12, dq_out, side, imp_out)
        if st != OK:
            return st
    else:
        no_stops(vf, dq_out, side, imp_out)
    st = advance_positions(q, dq_out, dt, q_out)
    if st != OK:
        return st
    advance(z, e, g, np.dot(G, dq_out), z_out)
    return OK


#: (id(model), dt) -> (model, its realisation, e, g, D0, A_inf + D0, W, row, zeta): the
#: step's constants, so a step neither re-stats the database nor rebuilds a cache key.
_STEP_CACHE: dict = {}

_MESSAGES = {NOT_PD: 'mass matrix not positive definite or not finite',
             QP_FAIL: 'hinge stop projection did not converge',
             NOT_FINITE: 'non-finite state after the step'}


def bem_step(model, par, state, q, dq, warm, dt):
    """One step of the fast engine under ``bem``: ``(q_next, v_next, side, imp, z_next)`` or
    raises :class:`NumericalError` (nothing of the state changed)."""
    from floating_bridge_twin.core.errors import NumericalError
    N = model.pontoons
    n = N + 1
    hit = _STEP_CACHE.get((id(model), dt))
    if hit is None or hit[0] is not model:
        rad = model.radiation                  # loads and realises once per model
        e, g, h, D0, band = rad.discrete(dt)
        W, row = band_weights(rad, dt)
        if len(_STEP_CACHE) >= 16:
            _STEP_CACHE.clear()
        hit = _STEP_CACHE[(id(model), dt)] = (model, rad, e, g, D0, rad.A_inf + D0, W, row,
                                              model.draft - model.hinge_height)
    _, rad, e, g, D0, A_eff, W, row, zeta = hit
    z = rad.zero_state() if state.radiation is None else np.ascontiguousarray(state.radiation)
    q_out, dq_out = np.empty(n), np.empty(n)
    side, imp = np.empty(max(N - 1, 0), np.int8), np.empty(max(N - 1, 0))
    z_out = np.empty_like(z)
    st = bem_kernel(par, zeta, q, dq, warm,
                    vehicle_table(model, state), dt, rad.A_inf, A_eff, D0, W, row,
                    rad.coupling_range, z, e, g, q_out, dq_out, side, imp, z_out)
    if st:
        raise NumericalError(f'{_MESSAGES.get(st, "step failed")} at t = {state.t:.6f} s '
                             f'(fast engine, bem)')
    return q_out, dq_out, side, imp, z_out


def warm_up_case():
    """A tiny bem case to compile the bem kernels on: three pontoons with a hand-made
    two-pole realisation (no database, no fit). Returns (model, state at equilibrium with
    a vehicle at the start, radiation, dt s, its discrete e, g, D0, band W, row)."""
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.radiation import Radiation
    from floating_bridge_twin.core.state import equilibrium_state
    N, R = 3, 2
    poles = np.array([-1.0 + 3.0j, -0.5 + 1.0j])
    blocks = np.zeros((N, 2 * R + 1, 2, 2, 2), complex)
    blocks[:, R] = np.eye(2)[None, :, :, None] * 1e3
    rad = Radiation(N, R, poles, blocks, np.eye(2 * N) * 1e4, 0.0)
    m = BridgeModel(pontoons=N, hinge_play=1e-3)
    s = equilibrium_state(m, vehicle_x=-0.001, vehicle_speed=10.0)
    dt = m.dt
    e, g, _h, D0, _band = rad.discrete(dt)
    W, row = band_weights(rad, dt)
    return m, s, rad, dt, e, g, D0, W, row


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels of this module on
    :func:`warm_up_case`."""
    from floating_bridge_twin.core.engines.kernel_params import params
    m, s, rad, dt, e, g, D0, W, row = warm_up_case()
    N, R = m.pontoons, rad.coupling_range
    s.dq[2:] = 1.0
    z = rad.zero_state()
    out = (np.empty(N + 1), np.empty(N + 1), np.empty(N - 1, np.int8), np.empty(N - 1),
           np.empty_like(z))
    veh = np.array([[-0.001, 10.0, 0.0, 5e4, 0.0]])
    bem_kernel(params(m), -1.1, s.q, s.dq, np.zeros(N - 1, np.int8), veh, dt, rad.A_inf,
               rad.A_inf + D0, D0, W, row, R, z, e, g, *out)
