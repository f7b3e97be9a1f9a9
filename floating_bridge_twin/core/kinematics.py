"""Chain kinematics of the pontoon bridge in homogeneous matrices (docs/physics.md sections 2-3).

Coordinates ``q = (z1, th1, a2, ..., aN)`` (n = N + 1): heave of pontoon 1's left
hinge (m), pitch of pontoon 1 (rad), relative hinge angles (rad). Coordinate i
moves pontoons ``first[i]..N-1`` (0-based): ``first = (0, 0, 1, 2, ..., N-1)``.

All arrays are vectorised over pontoons; placements are named by their frames:
``M_0k`` (N, 4, 4) is the placement of pontoon k in the bridge frame 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from floating_bridge_twin.core.homogeneous import HEAVE_JOINT, hinge_y_joint

__all__ = ['ChainGeometry', 'Kinematics', 'chain_geometry', 'first_moved', 'kinematics',
           'node_heights', 'point_world']


def first_moved(n_pontoons: int) -> np.ndarray:
    """``first[i]``: the first pontoon (0-based) that coordinate i moves, (n,) int."""
    first = np.arange(-1, n_pontoons, dtype=np.intp)
    first[0] = 0
    first[1] = 0
    return first


@dataclass
class Kinematics:
    """Positions and velocities of the chain at one instant (frame 0, SI units).

    theta (N,) rad: absolute pitch of each pontoon (positive: right end down).
    omega (N,) rad/s: its pitch rate.
    node_x, node_z (N+1,) m: the hinge line's nodes; node k is pontoon k's left end,
    node N the right end of the last pontoon.
    M_0k (N, 4, 4): placement of pontoon k. L (n, 4, 4): joint matrices in frame 0.
    W_0k (N, 4, 4): absolute velocity matrices. Ht_0k (N, 4, 4): acceleration matrices
    at ddq = 0 (velocity-only part). first (n,): see :func:`first_moved`.
    """

    theta: np.ndarray
    omega: np.ndarray
    node_x: np.ndarray
    node_z: np.ndarray
    M_0k: np.ndarray
    L: np.ndarray
    W_0k: np.ndarray
    Ht_0k: np.ndarray
    first: np.ndarray


def kinematics(q: np.ndarray, dq: np.ndarray, pontoon_length_m: float) -> Kinematics:
    """Placements, joint, velocity and velocity-only acceleration matrices of every pontoon.

    q, dq: (n,) coordinates and rates. Implements ``M_0,1 = Tz(z1) Ry(th1)``,
    ``M_0,k = M_0,k-1 Tx(l) Ry(a_k)`` in closed planar form (a test checks it against the
    literal product), ``W_0k = sum_j L_j dq_j`` and the composition rule
    ``H_ik = H_ij + H_jk + 2 W_ij W_jk`` accumulated along the chain:
    ``Ht_0k = sum_{j} (L_j^2 dq_j^2 + 2 W_(j-1) L_j dq_j)`` over the coordinates moving k.
    """
    q = np.asarray(q, dtype=float)
    dq = np.asarray(dq, dtype=float)
    n = q.shape[0]
    N = n - 1
    l = pontoon_length_m
    theta = np.cumsum(q[1:])
    omega = np.cumsum(dq[1:])
    c, s = np.cos(theta), np.sin(theta)
    node_x = np.empty(N + 1)
    node_z = np.empty(N + 1)
    node_x[0] = 0.0
    node_z[0] = q[0]
    np.cumsum(l * c, out=node_x[1:])
    np.cumsum(-l * s, out=node_z[1:])
    node_z[1:] += q[0]

    M = np.zeros((N, 4, 4))
    M[:, 0, 0] = c
    M[:, 0, 2] = s
    M[:, 1, 1] = 1.0
    M[:, 2, 0] = -s
    M[:, 2, 2] = c
    M[:, 0, 3] = node_x[:-1]
    M[:, 2, 3] = node_z[:-1]
    M[:, 3, 3] = 1.0

    first = first_moved(N)
    L = np.empty((n, 4, 4))
    L[0] = HEAVE_JOINT
    L[1:] = hinge_y_joint(node_x[first[1:]], node_z[first[1:]])

    # cumulative velocity matrix after each coordinate: Wc_i = sum_{j<=i} L_j dq_j
    Ldq = L * dq[:, None, None]
    Wc = np.cumsum(Ldq, axis=0)
    Wprev = np.zeros_like(Wc)
    Wprev[1:] = Wc[:-1]
    E = Ldq @ Ldq + 2.0 * (Wprev @ Ldq)
    Hc = np.cumsum(E, axis=0)
    # pontoon k is moved by coordinates 0..k+1
    W_0k = Wc[1:]
    Ht_0k = Hc[1:]
    return Kinematics(theta, omega, node_x, node_z, M, L, W_0k, Ht_0k, first)


@dataclass(frozen=True)
class ChainGeometry:
    """The positions-only part of :class:`Kinematics`: theta (N,) rad, node_x and node_z
    (N+1,) m, the same values to the bit. Enough for :func:`point_world`, the detector
    and the node's messages, at a fraction of the cost (no 4x4 matrices; the times are
    in benchmarks/README.md)."""

    theta: np.ndarray
    node_x: np.ndarray
    node_z: np.ndarray


def chain_geometry(q: np.ndarray, pontoon_length_m: float) -> ChainGeometry:
    """Pitches and node positions for coordinates q (n,), computed as in kinematics()."""
    q = np.asarray(q, dtype=float)
    N = q.shape[0] - 1
    l = pontoon_length_m
    theta = np.cumsum(q[1:])
    node_x = np.empty(N + 1)
    node_z = np.empty(N + 1)
    node_x[0] = 0.0
    node_z[0] = q[0]
    np.cumsum(l * np.cos(theta), out=node_x[1:])
    np.cumsum(-l * np.sin(theta), out=node_z[1:])
    node_z[1:] += q[0]
    return ChainGeometry(theta, node_x, node_z)


def point_world(kin: Kinematics | ChainGeometry, pontoon: np.ndarray, s_m: np.ndarray, z_local_m) -> tuple:
    """World (x, z) (m) of material points (s, 0, z_local) of pontoons ``pontoon`` (frame k)."""
    th = kin.theta[pontoon]
    c, s = np.cos(th), np.sin(th)
    x = kin.node_x[pontoon] + c * s_m + s * z_local_m
    z = kin.node_z[pontoon] - s * s_m + c * z_local_m
    return x, z


def node_heights(q: np.ndarray, pontoon_length_m: float) -> np.ndarray:
    """Heights (N+1,) m of the nodes (hinge line) for coordinates q (n,)."""
    q = np.asarray(q, dtype=float)
    theta = np.cumsum(q[1:])
    z = np.empty(q.shape[0])
    z[0] = q[0]
    z[1:] = q[0] + np.cumsum(-pontoon_length_m * np.sin(theta))
    return z
