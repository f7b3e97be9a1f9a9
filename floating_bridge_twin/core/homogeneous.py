"""Homogeneous (4x4) matrix algebra of Legnani et al. (1996), Parts I and II.

Every function works on a single matrix ``(4, 4)`` or a stack ``(..., 4, 4)``;
vectors are ``(3,)`` or ``(..., 3)``. Equation numbers refer to
docs/physics.md section 3 (which follows Legnani's papers):

- position      ``M = [[R, t], [0, 1]]``
- velocity      ``W = dM/dt M^-1 = [[w~, v_O], [0, 0]]``
- acceleration  ``H = dW/dt + W^2 = [[G, a_O], [0, 0]]``, ``G = dw~/dt + w~^2``
- joint         ``L``: revolute ``[[u~, -u x t], [0, 0]]``, prismatic ``[[0, u], [0, 0]]``
- pseudo-inertia ``J = int P P^T dm = [[J3, m g], [m g^T, m]]``
- force         ``Phi = [[c~, f], [-f^T, 0]]``
- momentum      ``Gamma = skew(W J)``; ``skew(X) = X - X^T``
- pseudo-scalar ``A (x) B = A32 B32 + A13 B13 + A21 B21 + A14 B14 + A24 B24 + A34 B34``

No state, no model: pure, exact functions.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    'GRAVITY', 'H_GRAVITY', 'skew3', 'unskew3', 'skew', 'position_matrix',
    'inverse', 'rot_y', 'trans', 'trans_x', 'trans_z', 'velocity_matrix',
    'acceleration_matrix', 'revolute_joint', 'prismatic_joint', 'hinge_y_joint',
    'HEAVE_JOINT', 'pseudo_inertia', 'force_matrix', 'point_force_matrix',
    'momentum_matrix', 'kinematic_to_frame', 'dynamic_to_frame',
    'compose_velocity', 'compose_acceleration', 'pseudo_scalar',
    'kinetic_energy', 'gravity_potential', 'newton_euler_force',
]

#: Gravitational acceleration (m/s^2), bridge frame: z up.
GRAVITY = 9.81

#: Acceleration matrix of gravity ``Hg = [[0, g_vec], [0, 0]]``, g_vec = (0, 0, -9.81) m/s^2.
H_GRAVITY = np.zeros((4, 4))
H_GRAVITY[2, 3] = -GRAVITY


def skew3(w: np.ndarray) -> np.ndarray:
    """Skew matrix ``w~`` (..., 3, 3) of vectors w (..., 3), with ``w~ r = w x r``."""
    w = np.asarray(w, dtype=float)
    out = np.zeros(w.shape[:-1] + (3, 3))
    out[..., 0, 1] = -w[..., 2]
    out[..., 0, 2] = w[..., 1]
    out[..., 1, 0] = w[..., 2]
    out[..., 1, 2] = -w[..., 0]
    out[..., 2, 0] = -w[..., 1]
    out[..., 2, 1] = w[..., 0]
    return out


def unskew3(S: np.ndarray) -> np.ndarray:
    """Vector (..., 3) of a skew matrix (..., 3, 3): inverse of :func:`skew3`."""
    S = np.asarray(S, dtype=float)
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1)


def skew(X: np.ndarray) -> np.ndarray:
    """Legnani's skew operator ``skew(X) = X - X^T`` on the last two axes."""
    X = np.asarray(X, dtype=float)
    return X - np.swapaxes(X, -1, -2)


def position_matrix(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Position matrix ``M = [[R, t], [0, 0, 0, 1]]`` (..., 4, 4) from R (..., 3, 3), t (..., 3) in m."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    M = np.zeros(np.broadcast_shapes(R.shape[:-2], t.shape[:-1]) + (4, 4))
    M[..., :3, :3] = R
    M[..., :3, 3] = t
    M[..., 3, 3] = 1.0
    return M


def inverse(M: np.ndarray) -> np.ndarray:
    """Inverse of a position matrix: ``M^-1 = [[R^T, -R^T t], [0, 1]]`` (exact, no LU)."""
    M = np.asarray(M, dtype=float)
    Rt = np.swapaxes(M[..., :3, :3], -1, -2)
    out = np.zeros_like(M)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum('...ij,...j->...i', Rt, M[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def rot_y(angle_rad) -> np.ndarray:
    """Rotation about +y, ``Ry(a) = [[c,0,s],[0,1,0],[-s,0,c]]`` as a position matrix (..., 4, 4).

    A positive angle tilts a pontoon's far (+x) end down.
    """
    a = np.asarray(angle_rad, dtype=float)
    c, s = np.cos(a), np.sin(a)
    M = np.zeros(a.shape + (4, 4))
    M[..., 0, 0] = c
    M[..., 0, 2] = s
    M[..., 1, 1] = 1.0
    M[..., 2, 0] = -s
    M[..., 2, 2] = c
    M[..., 3, 3] = 1.0
    return M


def trans(t_m) -> np.ndarray:
    """Pure translation by t (..., 3) in m, as a position matrix."""
    t = np.asarray(t_m, dtype=float)
    return position_matrix(np.broadcast_to(np.eye(3), t.shape[:-1] + (3, 3)), t)


def trans_x(d_m) -> np.ndarray:
    """Translation ``Tx(d)`` along x by d m."""
    d = np.asarray(d_m, dtype=float)
    return trans(np.stack([d, np.zeros_like(d), np.zeros_like(d)], axis=-1))


def trans_z(d_m) -> np.ndarray:
    """Translation ``Tz(d)`` along z by d m."""
    d = np.asarray(d_m, dtype=float)
    return trans(np.stack([np.zeros_like(d), np.zeros_like(d), d], axis=-1))


def velocity_matrix(omega_rad_s, v_origin_m_s) -> np.ndarray:
    """Velocity matrix ``W = [[w~, v_O], [0, 0]]`` (..., 4, 4).

    omega (..., 3) rad/s; v_origin (..., 3) m/s is the velocity of the body point
    now at the frame's origin. A body point P (homogeneous) has velocity ``W P``.
    """
    w = np.asarray(omega_rad_s, dtype=float)
    v = np.asarray(v_origin_m_s, dtype=float)
    W = np.zeros(np.broadcast_shapes(w.shape[:-1], v.shape[:-1]) + (4, 4))
    W[..., :3, :3] = skew3(w)
    W[..., :3, 3] = v
    return W


def acceleration_matrix(alpha_rad_s2, omega_rad_s, a_origin_m_s2) -> np.ndarray:
    """Acceleration matrix ``H = [[G, a_O], [0, 0]]`` with ``G = alpha~ + w~ w~`` (..., 4, 4).

    A body point P has acceleration ``H P`` (m/s^2).
    """
    wt = skew3(omega_rad_s)
    G = skew3(alpha_rad_s2) + wt @ wt
    a = np.asarray(a_origin_m_s2, dtype=float)
    H = np.zeros(np.broadcast_shapes(G.shape[:-2], a.shape[:-1]) + (4, 4))
    H[..., :3, :3] = G
    H[..., :3, 3] = a
    return H


def revolute_joint(axis, point_m) -> np.ndarray:
    """Joint matrix of a revolute joint, ``L = [[u~, -u x t], [0, 0]]`` (..., 4, 4).

    axis u (..., 3) is normalised; point t (..., 3) m is any point on the axis.
    Relative motion: ``W_rel = L dq``, ``H_rel = L ddq + L^2 dq^2``.
    """
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    t = np.asarray(point_m, dtype=float)
    L = np.zeros(np.broadcast_shapes(u.shape[:-1], t.shape[:-1]) + (4, 4))
    L[..., :3, :3] = skew3(u)
    L[..., :3, 3] = -np.cross(u, t)
    return L


def prismatic_joint(axis) -> np.ndarray:
    """Joint matrix of a prismatic joint along u: ``L = [[0, u], [0, 0]]`` (..., 4, 4)."""
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    L = np.zeros(u.shape[:-1] + (4, 4))
    L[..., :3, 3] = u
    return L


def hinge_y_joint(x_h_m, z_h_m) -> np.ndarray:
    """Revolute joint about +y through the bridge-frame point (x_h, z_h), in frame 0.

    ``L = [[0,0,1,-z_h],[0,0,0,0],[-1,0,0,x_h],[0,0,0,0]]`` (..., 4, 4); equal to
    ``revolute_joint((0, 1, 0), (x_h, 0, z_h))``.
    """
    x = np.asarray(x_h_m, dtype=float)
    z = np.asarray(z_h_m, dtype=float)
    L = np.zeros(np.broadcast_shapes(x.shape, z.shape) + (4, 4))
    L[..., 0, 2] = 1.0
    L[..., 0, 3] = -z
    L[..., 2, 0] = -1.0
    L[..., 2, 3] = x
    return L


#: Joint matrix of the heave coordinate z1: prismatic along z of frame 0 (L[3,4] = 1, 1-based).
HEAVE_JOINT = prismatic_joint(np.array([0.0, 0.0, 1.0]))


def pseudo_inertia(mass_kg, centroid_m, J3_centroid_kg_m2) -> np.ndarray:
    """Pseudo-inertia ``J = [[J3_c + m g g^T, m g], [m g^T, m]]`` (..., 4, 4).

    ``J3_centroid`` (..., 3, 3) is ``int r r^T dm`` about the centroid (kg m^2):
    for a body with inertia tensor I_c, ``J3_c = tr(I_c)/2 * 1 - I_c``.
    """
    m = np.asarray(mass_kg, dtype=float)
    g = np.asarray(centroid_m, dtype=float)
    J3c = np.asarray(J3_centroid_kg_m2, dtype=float)
    shape = np.broadcast_shapes(m.shape, g.shape[:-1], J3c.shape[:-2])
    J = np.zeros(shape + (4, 4))
    J[..., :3, :3] = J3c + m[..., None, None] * np.einsum('...i,...j->...ij', g, g)
    J[..., :3, 3] = m[..., None] * g
    J[..., 3, :3] = m[..., None] * g
    J[..., 3, 3] = m
    return J


def force_matrix(force_n, torque_n_m) -> np.ndarray:
    """Force matrix ``Phi = [[c~, f], [-f^T, 0]]`` (..., 4, 4); torque c about the frame origin."""
    f = np.asarray(force_n, dtype=float)
    c = np.asarray(torque_n_m, dtype=float)
    Phi = np.zeros(np.broadcast_shapes(f.shape[:-1], c.shape[:-1]) + (4, 4))
    Phi[..., :3, :3] = skew3(c)
    Phi[..., :3, 3] = f
    Phi[..., 3, :3] = -f
    return Phi


def point_force_matrix(force_n, point_m) -> np.ndarray:
    """Force matrix of a force f (..., 3) N applied at point p (..., 3) m: torque ``p x f``."""
    f = np.asarray(force_n, dtype=float)
    p = np.asarray(point_m, dtype=float)
    return force_matrix(f, np.cross(p, f))


def momentum_matrix(W: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Momentum matrix ``Gamma = skew(W J)`` (same frame for W and J)."""
    return skew(np.asarray(W) @ np.asarray(J))


def newton_euler_force(H: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Inertial force matrix of Newton-Euler, ``Phi = skew(H J)``: the action that produces H."""
    return skew(np.asarray(H) @ np.asarray(J))


def kinematic_to_frame(X_s: np.ndarray, M_rs: np.ndarray) -> np.ndarray:
    """Frame change of W, H or L: ``X(r) = M_rs X(s) M_rs^-1``."""
    return M_rs @ X_s @ inverse(M_rs)


def dynamic_to_frame(X_s: np.ndarray, M_rs: np.ndarray) -> np.ndarray:
    """Frame change of J, Phi or Gamma: ``X(r) = M_rs X(s) M_rs^T``."""
    return M_rs @ X_s @ np.swapaxes(M_rs, -1, -2)


def compose_velocity(W_ij: np.ndarray, W_jk: np.ndarray) -> np.ndarray:
    """Velocity composition ``W_ik = W_ij + W_jk`` (all in the same frame)."""
    return W_ij + W_jk


def compose_acceleration(H_ij, H_jk, W_ij, W_jk) -> np.ndarray:
    """Acceleration composition ``H_ik = H_ij + H_jk + 2 W_ij W_jk`` (all in the same frame)."""
    return H_ij + H_jk + 2.0 * (W_ij @ W_jk)


def pseudo_scalar(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Pseudo-scalar product, explicit (not a trace form), 1-based indices:

    ``A (x) B = A32 B32 + A13 B13 + A21 B21 + A14 B14 + A24 B24 + A34 B34``.
    ``L (x) Phi`` is a joint's generalised force; ``W (x) Phi`` is power (W).
    """
    A = np.asarray(A)
    B = np.asarray(B)
    return (A[..., 2, 1] * B[..., 2, 1] + A[..., 0, 2] * B[..., 0, 2]
            + A[..., 1, 0] * B[..., 1, 0] + A[..., 0, 3] * B[..., 0, 3]
            + A[..., 1, 3] * B[..., 1, 3] + A[..., 2, 3] * B[..., 2, 3])


def kinetic_energy(W: np.ndarray, J: np.ndarray) -> np.ndarray:
    """Kinetic energy ``T = tr(W J W^T) / 2`` (J) of a body (W, J in the same frame)."""
    W = np.asarray(W)
    return 0.5 * np.einsum('...ij,...jk,...ik->...', W, J, W)


def gravity_potential(J: np.ndarray, Hg: np.ndarray = H_GRAVITY) -> np.ndarray:
    """Potential energy of gravity ``V = -tr(Hg J)`` (J), J in frame 0."""
    return -np.einsum('...ij,...ji->...', Hg, J)
