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
- dense Cholesky and the reference's hinge QP (:func:`hinges.project_velocity`).

So the step costs O(N^2) assembly and an O(N^3) factorisation: fine at N = 15 (the
reference bridge), not at N = 1000; the memory force itself is O(N) (benchmarks/README.md).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy.linalg import LinAlgError, cho_factor, cho_solve

from floating_bridge_twin.core.engines.fast_layout import P_L, P_MOVING_MASS, P_FOOT
from floating_bridge_twin.core.engines.fast_loads import loads

__all__ = ['dense_mass', 'dof_jacobian', 'memory_force', 'advance', 'bem_step', 'warm_up']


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


@njit(cache=True)
def memory_force(blocks, gz, dt, out):
    """Explicit step-mean memory force out (2N,) ``-(1/dt) Re sum C g z`` from the pontoon
    blocks (N, 2R+1, 2, 2, r) complex and gz = g z (2N, r) complex (N, N m)."""
    N = blocks.shape[0]
    W = blocks.shape[1]
    R = (W - 1) // 2
    r = blocks.shape[4]
    for i in range(N):
        f0 = 0.0
        f1 = 0.0
        lo = max(0, R - i)
        hi = min(W, N - i + R)
        for d in range(lo, hi):
            j = i + d - R
            for b in range(2):
                row = 2 * j + b
                for p in range(r):
                    zr = gz[row, p]
                    f0 += (blocks[i, d, 0, b, p] * zr).real
                    f1 += (blocks[i, d, 1, b, p] * zr).real
        out[2 * i] = -f0 / dt
        out[2 * i + 1] = -f1 / dt


@njit(cache=True)
def advance(z, e, g, u, out):
    """Radiation state after a step: ``out = e z + g u`` ((2N, r) complex; u (2N,))."""
    m, r = z.shape
    for j in range(m):
        for p in range(r):
            out[j, p] = e[p] * z[j, p] + g[p] * u[j]


def bem_step(model, par, state, q, dq, warm, dt):
    """One step of the fast engine under ``bem``: ``(q_next, v_next, side, imp, z_next)`` or
    raises :class:`NumericalError` (nothing of the state changed)."""
    from floating_bridge_twin.core.errors import NumericalError
    from floating_bridge_twin.core.hinges import project_velocity
    N = model.pontoons
    n = N + 1
    vx, vv, va, vm = (float(state.vehicle_x), float(state.vehicle_speed),
                      float(state.vehicle_accel), float(state.vehicle_mass))
    x_next = vx + vv * dt + 0.5 * va * dt * dt
    point_mm = par[P_MOVING_MASS] > 0.5 and par[P_FOOT] <= 0.0 and vm > 0.0
    landing = bool(point_mm and vx < 0.0 <= x_next)
    th, om = np.empty(N), np.empty(N)
    nx, nz = np.empty(n), np.empty(n)
    vnx, vnz, anx, anz = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    Ilink, S = np.empty((n, 6)), np.empty((n, 3))
    tau, imp = np.empty(n), np.empty(n)
    loads(par, q, dq, vx, vv, va, vm, landing, x_next, True, th, om, nx, nz, Ilink, S, tau,
          imp, vnx, vnz, anx, anz, np.empty((N, 3)), np.empty((N, 3)))
    Mq = np.empty((n, n))
    dense_mass(Ilink, S, Mq)
    G = np.empty((2 * N, n))
    gd = np.empty(2 * N)
    dof_jacobian(par, model.draft - model.hinge_height, th, om, nx, nz, anz, G, gd)
    rad = model.radiation
    e, g, h, D0, band = rad.discrete(dt)
    z = rad.zero_state() if state.radiation is None else state.radiation
    F = np.empty(2 * N)
    memory_force(rad.blocks, g[None, :] * z, dt, F)
    u = G @ dq
    Mq += G.T @ (rad.A_inf + D0) @ G
    p = dt * (tau + G.T @ (-rad.A_inf @ gd + F - D0 @ u / dt)) + imp
    try:
        cho = cho_factor(Mq, lower=False, check_finite=True)
    except (LinAlgError, ValueError) as err:
        raise NumericalError(f'mass matrix not positive definite or not finite at t = '
                             f'{state.t:.6f} s (fast engine, bem)') from err
    v_free = dq + cho_solve(cho, p)
    if model.has_stops and N > 1:
        v_next, side, stop_imp = project_velocity(cho, v_free, q[2:], model.hinge_play, dt,
                                                  warm=warm)
    else:
        v_next, side, stop_imp = v_free, np.zeros(max(N - 1, 0), np.int8), np.zeros(max(N - 1, 0))
    q_next = q + dt * v_next
    if not (np.all(np.isfinite(q_next)) and np.all(np.isfinite(v_next))):
        raise NumericalError(f'non-finite state after the step at t = {state.t:.6f} s '
                             f'(fast engine, bem)')
    z_next = np.empty_like(z)
    advance(z, e, g, G @ v_next, z_next)
    return q_next, v_next, side, stop_imp, z_next


def warm_up() -> None:
    """Compile (or load from numba's cache) the kernels of this module on tiny arrays."""
    N, r = 2, 2
    S = np.ones((N + 1, 3))
    dense_mass(np.ones((N + 1, 6)), S, np.empty((N + 1, N + 1)))
    par = np.zeros(32)
    par[P_L] = 1.0
    dof_jacobian(par, -0.5, np.zeros(N), np.zeros(N), np.zeros(N + 1), np.zeros(N + 1),
                 np.zeros(N + 1), np.empty((2 * N, N + 1)), np.empty(2 * N))
    z = np.zeros((2 * N, r), complex)
    memory_force(np.zeros((N, 3, 2, 2, r), complex), z, 1e-3, np.empty(2 * N))
    advance(z, np.ones(r, complex), np.ones(r, complex), np.zeros(2 * N), np.empty_like(z))
