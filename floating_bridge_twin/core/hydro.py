"""Hydrostatics and hydrodynamic damping of the pontoons (docs/physics.md section 4).

Buoyancy acts along each pontoon's keel line: immersion ``d(s) = clamp(-z_keel(s), 0, D)``
(nonlinear: emergence and submergence) or ``-z_keel(s)`` (linear, wall-sided hull),
force per unit length ``rho g B d(s)`` upward at the keel point. ``z_keel`` is linear in
s, so d is piecewise linear with at most two breakpoints; two-point Gauss on each of
the three pieces integrates force, moment and energy exactly. Everything is
vectorised over pontoons.
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.homogeneous import GRAVITY
from floating_bridge_twin.core.kinematics import Kinematics

__all__ = ['buoyancy_points', 'buoyancy_potential', 'immersion_profile', 'damping_loads']

_G = np.array([0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0)])  # Gauss nodes on [0, 1]


def immersion_profile(kin: Kinematics, hinge_height_m: float):
    """Coefficients of ``-z_keel(s) = e0 + e1 s`` (m, 1) per pontoon, each (N,)."""
    c, s = np.cos(kin.theta), np.sin(kin.theta)
    # keel point (s, 0, -h) of frame k: z = z_k - s sin(th) - h cos(th)
    e0 = -kin.node_z[:-1] + hinge_height_m * c
    e1 = s
    return e0, e1


def _pieces(e0, e1, length, depth, nonlinear: bool):
    """Sub-interval ends (N, 4): [0, b1, b2, l] with the clamp's breakpoints sorted inside."""
    N = e0.shape[0]
    if not nonlinear:
        return np.stack([np.zeros(N), np.full(N, length)], axis=1)
    with np.errstate(divide='ignore', invalid='ignore'):
        b1 = np.where(e1 != 0.0, -e0 / e1, -1.0)
        b2 = np.where(e1 != 0.0, (depth - e0) / e1, -1.0)
    b = np.clip(np.sort(np.stack([b1, b2], axis=1), axis=1), 0.0, length)
    return np.concatenate([np.zeros((N, 1)), b, np.full((N, 1), length)], axis=1)


def _gauss(ends):
    """Gauss points s (N, P) and weights w (N, P) (m) over the sub-intervals in ``ends``."""
    a = ends[:, :-1]
    h = ends[:, 1:] - a
    s = (a[:, :, None] + h[:, :, None] * _G).reshape(a.shape[0], -1)
    w = np.repeat(0.5 * h, 2, axis=1)
    return s, w


def buoyancy_points(kin: Kinematics, model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Buoyancy as vertical point forces at keel quadrature points.

    Returns (x_m, z_m, fz_n), each (N, P): world position of each keel point and its
    upward force (N). The sum over P is the exact integral of ``rho g B d(s)``; the
    first moment in x is exact too.
    """
    nonlinear = model.buoyancy == 'nonlinear'
    e0, e1 = immersion_profile(kin, model.hinge_height)
    s, w = _gauss(_pieces(e0, e1, model.pontoon_length, model.pontoon_depth, nonlinear))
    d = e0[:, None] + e1[:, None] * s
    if nonlinear:
        d = np.clip(d, 0.0, model.pontoon_depth)
    fz = (model.water_density * GRAVITY * model.pontoon_width) * d * w
    c, sn = np.cos(kin.theta)[:, None], np.sin(kin.theta)[:, None]
    h = model.hinge_height
    x = kin.node_x[:-1, None] + c * s - sn * h
    z = kin.node_z[:-1, None] - sn * s - c * h
    return x, z, fz


def buoyancy_potential(kin: Kinematics, model) -> float:
    """Potential energy of the hydrostatic force field (J), exact; zero when dry.

    Per unit keel length ``U(z) = rho g B phi(z)`` with ``phi' = -clamp(-z, 0, D)``,
    ``phi(0) = 0`` (linear option: ``phi = z^2/2``).
    """
    nonlinear = model.buoyancy == 'nonlinear'
    D = model.pontoon_depth
    e0, e1 = immersion_profile(kin, model.hinge_height)
    s, w = _gauss(_pieces(e0, e1, model.pontoon_length, D, nonlinear))
    z = -(e0[:, None] + e1[:, None] * s)
    if nonlinear:
        phi = np.where(z >= 0.0, 0.0, np.where(z >= -D, 0.5 * z * z, -D * z - 0.5 * D * D))
    else:
        phi = 0.5 * z * z
    return float(model.water_density * GRAVITY * model.pontoon_width * np.sum(phi * w))


def damping_loads(kin: Kinematics, model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear damping: heave on the centroid's vertical speed, pitch on the pitch rate.

    Returns (x_c (N,) m, fz (N,) N, tau (N,) N m): a vertical force at each centroid
    and a pitch moment about +y on each pontoon.
    """
    Pc = np.append(model.centroid_in_pontoon, 1.0)
    Pc0 = kin.M_0k @ Pc                      # (N, 4) centroid in frame 0
    vz = np.einsum('kj,kj->k', kin.W_0k[:, 2, :], Pc0)
    fz = -model.heave_damping * vz
    tau = -model.pitch_damping * kin.omega
    return Pc0[:, 0], fz, tau
