"""Equations of motion ``Mq ddq + C = Q`` by the homogeneous matrix method.

The mathematics is docs/physics.md sections 3-4. Rigid part (Legnani, Part II), with
``S_k = sum_{h >= k} J_0h`` (suffix sums, frame 0):

- ``Mq[i, m] = sum_{h >= max(b_i, b_m)} tr(L_i J_h L_m^T) = <L_i, L_m S_{b_m}>`` for i <= m
  (Frobenius product; b nondecreasing so the max is b_m), one matrix product for all pairs;
- ``C[m] = sum_{h >= b_m} tr((Ht_0h - Hg) J_h L_m^T)`` (gravity of the pontoons included).

Added mass and inertia, the moving-mass vehicle and all external loads (buoyancy,
damping, end supports, vehicle weight) are vertical point forces / point masses
and pitch moments, projected with the Jacobian rows ``j_z[i] = (L_i P)_z`` (1 for
heave, ``x_hinge_i - x_P`` for a hinge moving P) by suffix sums over pontoons.
Tests check the result against the literal pseudo-scalar product
``L_m (x) Phi`` and against finite differences of ``T = tr(W J W^T)/2``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.homogeneous import GRAVITY, H_GRAVITY
from floating_bridge_twin.core.hydro import buoyancy_points, damping_loads
from floating_bridge_twin.core.kinematics import Kinematics, kinematics
from floating_bridge_twin.core.vehicle import load_points, nodes_under_footprint

__all__ = ['mass_matrix', 'bias', 'pseudo_inertias', 'point_mass_matrix', 'project_vertical',
           'VehicleLoad', 'Assembly', 'assemble', 'jacobian_row', 'check_q']


def check_q(model, q, name: str = 'q') -> np.ndarray:
    """Validate a coordinate vector (n,) once at the public boundary."""
    arr = np.asarray(q, dtype=float)
    if arr.shape != (model.n_coordinates,):
        raise InputError(f'{name} must have shape ({model.n_coordinates},) = (z1, th1, a2..aN) '
                         f'for {model.pontoons} pontoons, got shape {arr.shape}')
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputError(f'{name}[{bad}] is not finite ({arr[bad]!r}; m or rad)')
    return arr


def pseudo_inertias(model, kin: Kinematics) -> np.ndarray:
    """``J_0k = M_0k J_kk M_0k^T`` (N, 4, 4): pseudo-inertia of each pontoon in frame 0."""
    return kin.M_0k @ model.J_kk @ np.swapaxes(kin.M_0k, -1, -2)


def _suffix(a: np.ndarray) -> np.ndarray:
    """``out[k] = sum_{h >= k} a[h]`` along axis 0."""
    return np.cumsum(a[::-1], axis=0)[::-1]


def _rigid_mass(kin: Kinematics, J0: np.ndarray) -> np.ndarray:
    n = kin.L.shape[0]
    S = _suffix(J0)[kin.first]                 # (n, 4, 4): S_{b_m}
    B = kin.L @ S                              # L_m S_{b_m}
    G = kin.L.reshape(n, 16) @ B.reshape(n, 16).T   # G[i, m] = <L_i, L_m S_{b_m}>
    U = np.triu(G)
    return U + np.triu(G, 1).T


def _alpha_beta(kin: Kinematics):
    """j_z[i] = alpha_i + beta_i x_P for coordinates moving P: heave (1, 0), hinge (x_h, -1)."""
    n = kin.L.shape[0]
    alpha = np.empty(n)
    beta = np.empty(n)
    alpha[0], beta[0] = 1.0, 0.0
    alpha[1:] = kin.node_x[kin.first[1:]]
    beta[1:] = -1.0
    return alpha, beta


def point_mass_matrix(kin: Kinematics, pontoon: np.ndarray, x_m: np.ndarray,
                      mass_kg: np.ndarray) -> np.ndarray:
    """``sum_p m_p j_p^T j_p`` (n, n) for masses that move only vertically with points
    at world x (P,) on pontoons (P,); by suffix sums of m, m x, m x^2 over pontoons."""
    N = kin.theta.shape[0]
    alpha, beta = _alpha_beta(kin)
    s0 = _suffix(np.bincount(pontoon, mass_kg, minlength=N))[kin.first]
    s1 = _suffix(np.bincount(pontoon, mass_kg * x_m, minlength=N))[kin.first]
    s2 = _suffix(np.bincount(pontoon, mass_kg * x_m * x_m, minlength=N))[kin.first]
    G = (np.outer(alpha, alpha * s0) + np.outer(alpha, beta * s1)
         + np.outer(beta, alpha * s1) + np.outer(beta, beta * s2))
    return np.triu(G) + np.triu(G, 1).T


def project_vertical(kin: Kinematics, pontoon: np.ndarray, x_m: np.ndarray, fz_n: np.ndarray,
                     tau_n_m: np.ndarray | None = None) -> np.ndarray:
    """Generalised forces (n,) of vertical forces fz (P,) N at world x (P,) m on pontoons
    (P,), plus optional pitch moments tau (N,) N m about +y on each pontoon.

    ``Q_0 = sum f``; ``Q_i = sum_{k_p >= b_i} f_p (x_h,i - x_p) (+ sum_{k >= b_i} tau_k)``.
    """
    N = kin.theta.shape[0]
    F = _suffix(np.bincount(pontoon, fz_n, minlength=N))
    X = _suffix(np.bincount(pontoon, fz_n * x_m, minlength=N))
    f = kin.first[1:]
    Q = np.empty(N + 1)
    Q[0] = F[0]
    Q[1:] = kin.node_x[f] * F[f] - X[f]
    if tau_n_m is not None:
        Q[1:] += _suffix(tau_n_m)[f]
    return Q


def jacobian_row(kin: Kinematics, pontoon: int, x_m: float) -> np.ndarray:
    """``j_z`` (n,): d z_P / d q of a point at world x on pontoon ``pontoon`` (0-based)."""
    alpha, beta = _alpha_beta(kin)
    j = alpha + beta * x_m
    j[kin.first > pontoon] = 0.0
    return j


def mass_matrix(model, q, *, added: bool = True) -> np.ndarray:
    """The (N+1, N+1) mass matrix at coordinates q (n,): rigid by the homogeneous matrix
    method, plus added heave mass and added pitch inertia unless ``added=False``
    (kg, kg m, kg m^2 entries by coordinate units). No vehicle mass."""
    q = check_q(model, q)
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length)
    return _mass(model, kin, added)


def _mass(model, kin: Kinematics, added: bool) -> np.ndarray:
    J0 = pseudo_inertias(model, kin)
    Mq = _rigid_mass(kin, J0)
    if added:
        N = kin.theta.shape[0]
        xc = (kin.M_0k @ np.append(model.centroid_in_pontoon, 1.0))[:, 0]
        Mq += point_mass_matrix(kin, np.arange(N), xc, np.full(N, model.added_mass))
        cnt = (N - kin.first[1:]).astype(float) * model.added_pitch_inertia
        G = np.broadcast_to(cnt, (N, N))
        Mq[1:, 1:] += np.triu(G) + np.triu(G, 1).T
    return Mq


def bias(model, q, dq) -> np.ndarray:
    """Rigid velocity and gravity terms C (n,) of ``Mq ddq + C = Q`` (no added mass),
    ``C[m] = <sum_{h >= b_m} (Ht_0h - Hg) J_0h, L_m>``."""
    q = check_q(model, q)
    dq = check_q(model, dq, 'dq')
    kin = kinematics(q, dq, model.pontoon_length)
    return _rigid_bias(kin, pseudo_inertias(model, kin))


def _rigid_bias(kin: Kinematics, J0: np.ndarray) -> np.ndarray:
    X = _suffix((kin.Ht_0k - H_GRAVITY) @ J0)[kin.first]
    return np.einsum('mij,mij->m', X, kin.L)


@dataclass(frozen=True)
class VehicleLoad:
    """The vehicle as seen by one step: deck abscissa x (m), speed (m/s), along-deck
    acceleration (m/s^2), mass (kg) and footprint (m; None: the model's
    ``vehicle.footprint``)."""

    x_m: float
    speed_m_s: float
    accel_m_s2: float
    mass_kg: float
    footprint_m: float | None = None


@dataclass
class Assembly:
    """Mq (n, n) and the right-hand side ``Q - C`` (n,) at one state, with the kinematics."""

    Mq: np.ndarray
    rhs: np.ndarray
    kin: Kinematics


def _end_loads(model, kin: Kinematics):
    """Vertical spring-damper forces at the two end nodes (N), or zero if free."""
    z_eq = model.hinge_height - model.draft
    (kl, cl), (kr, cr) = model.end_constants()
    N = kin.theta.shape[0]
    out_p, out_x, out_f = [], [], []
    if kl or cl:
        vz = kin.W_0k[0, 2, 3] + kin.W_0k[0, 2, 0] * kin.node_x[0] + kin.W_0k[0, 2, 2] * kin.node_z[0]
        out_p.append(0), out_x.append(kin.node_x[0])
        out_f.append(-kl * (kin.node_z[0] - z_eq) - cl * vz)
    if kr or cr:
        W = kin.W_0k[N - 1]
        vz = W[2, 3] + W[2, 0] * kin.node_x[N] + W[2, 2] * kin.node_z[N]
        out_p.append(N - 1), out_x.append(kin.node_x[N])
        out_f.append(-kr * (kin.node_z[N] - z_eq) - cr * vz)
    return np.array(out_p, dtype=np.intp), np.array(out_x, dtype=float), np.array(out_f, dtype=float)


def _deck_points(model, kin: Kinematics, pontoon, s):
    """World (x, z) and homogeneous frame-0 points (P, 4) of deck points s on pontoons."""
    th = kin.theta[pontoon]
    c, sn = np.cos(th), np.sin(th)
    e = model.deck_z_in_pontoon
    x = kin.node_x[pontoon] + c * s + sn * e
    z = kin.node_z[pontoon] - sn * s + c * e
    P = np.stack([x, np.zeros_like(x), z, np.ones_like(x)], axis=-1)
    return x, z, P


def assemble(model, kin: Kinematics, vehicle, *,
             with_vehicle_mass: bool | None = None) -> Assembly:
    """Mass matrix and ``Q - C`` with every action of docs/physics.md section 4, at one
    instant; ``vehicle`` is a :class:`VehicleLoad`, a sequence of them (a convoy) or None."""
    N = kin.theta.shape[0]
    J0 = pseudo_inertias(model, kin)
    Mq = _mass(model, kin, added=True)
    rhs = -_rigid_bias(kin, J0)

    # added-mass velocity terms as a force -dm (Ht P_c)_z at each centroid
    Pc0 = kin.M_0k @ np.append(model.centroid_in_pontoon, 1.0)
    az = np.einsum('kj,kj->k', kin.Ht_0k[:, 2, :], Pc0)
    xb, _, fb = buoyancy_points(kin, model)
    xd, fd, tau = damping_loads(kin, model)
    ks = np.arange(N)
    P = xb.shape[1]
    pont = [np.repeat(ks, P), ks]
    xs = [xb.ravel(), Pc0[:, 0]]
    fs = [fb.ravel(), fd - model.added_mass * az]
    pe, xe, fe = _end_loads(model, kin)
    pont.append(pe), xs.append(xe), fs.append(fe)

    moving_mass = (model.vehicle_model == 'moving_mass') if with_vehicle_mass is None \
        else with_vehicle_mass
    vehicles = () if vehicle is None else (vehicle,) if isinstance(vehicle, VehicleLoad) \
        else tuple(vehicle)
    for vehicle in vehicles:            # a convoy: each vehicle's loads add (vehicle.py)
        if vehicle.mass_kg <= 0.0:
            continue
        foot = model.vehicle_footprint if vehicle.footprint_m is None else vehicle.footprint_m
        lp = load_points(vehicle.x_m, foot, N, model.pontoon_length)
        if not lp.empty:
            mu = vehicle.mass_kg * lp.fraction
            xv, _, Pv = _deck_points(model, kin, lp.pontoon, lp.s)
            fv = -mu * GRAVITY
            if moving_mass:
                Mq += point_mass_matrix(kin, lp.pontoon, xv, mu)
                th = kin.theta[lp.pontoon]
                om = kin.omega[lp.pontoon]
                a_conv = (np.einsum('pj,pj->p', kin.Ht_0k[lp.pontoon, 2, :], Pv)
                          - 2.0 * vehicle.speed_m_s * np.cos(th) * om
                          - np.sin(th) * vehicle.accel_m_s2)
                fv = fv - mu * a_conv
            pont.append(lp.pontoon), xs.append(xv), fs.append(fv)
        if moving_mass and foot > 0.0:
            # mass flux over kinks: elements crossing node j change slope
            # (docs/physics.md section 4)
            rho_v = vehicle.mass_kg / foot
            v = vehicle.speed_m_s
            for j in nodes_under_footprint(vehicle.x_m, foot, N,
                                           model.pontoon_length):
                dg = -np.sin(kin.theta[j]) + np.sin(kin.theta[j - 1])
                pont.append(np.array([j - 1])), xs.append(np.array([kin.node_x[j]]))
                fs.append(np.array([-rho_v * v * v * dg]))
            if vehicle.x_m - 0.5 * foot < 0.0 < vehicle.x_m + 0.5 * foot:
                # elements landing on the bridge at node 0 from the shore (vertical speed 0)
                W = kin.W_0k[0]
                u = W[2, 3] + W[2, 0] * kin.node_x[0] + W[2, 2] * kin.node_z[0] \
                    - np.sin(kin.theta[0]) * v
                pont.append(np.array([0])), xs.append(np.array([kin.node_x[0]]))
                fs.append(np.array([-rho_v * v * u]))

    rhs += project_vertical(kin, np.concatenate(pont), np.concatenate(xs),
                            np.concatenate(fs), tau)
    return Assembly(Mq, rhs, kin)
