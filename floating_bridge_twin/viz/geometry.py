"""Pose geometry of a recorded bridge: hull boxes, hinge and deck points from the recorded
pontoon poses, and poses rebuilt from node heights (pure numpy, no rerun).

Frame ``bridge``: x along the axis from the left end, z up (the twin's convention, see
:mod:`floating_bridge_twin.ros.convert`); a pontoon's pitch theta is its rotation about +y.
"""

from __future__ import annotations

import numpy as np

from floating_bridge_twin.core.model import BridgeModel

__all__ = ['HILL_MIN_M', 'LEVEL_COLORS', 'STOP_TOLERANCE_RAD', 'VEHICLE_SIZE_M', 'box_centers',
           'centroids_from_chain', 'deck_points', 'hill_top', 'hinge_points',
           'poses_from_node_heights', 'rot_y', 'stops_from_theta', 'theta_from_quaternions',
           'vehicle_box']

#: A hinge counts as at its stop when |relative angle| >= hinge_play - this (rad).
STOP_TOLERANCE_RAD = 1.0e-6
#: Vehicle box (m): length (at least the footprint), width, height.
VEHICLE_SIZE_M = (4.0, 2.5, 2.0)
#: Smallest accumulation marked by the hill arrow (m).
HILL_MIN_M = 0.01
#: RGB (0..255) of the warning levels OK, WARN, ERROR.
LEVEL_COLORS = {0: (90, 180, 90), 1: (240, 180, 20), 2: (230, 40, 25)}


def centroids_from_chain(model: BridgeModel, kin) -> np.ndarray:
    """Pontoon centroids (N, 3) m of the twin's chain geometry ``kin``
    (:func:`~floating_bridge_twin.core.kinematics.chain_geometry`: node positions, pitch),
    the points the node publishes on ``bridge/pontoon_poses``."""
    from floating_bridge_twin.core.kinematics import point_world
    c = model.centroid_in_pontoon
    x, z = point_world(kin, np.arange(model.pontoons), c[0], c[2])
    return np.stack([x, np.zeros_like(x), z], axis=1)


def theta_from_quaternions(quat_xyzw: np.ndarray) -> np.ndarray:
    """Pitch about +y (rad) of quaternions ``(..., 4)`` x, y, z, w of pure y rotations."""
    q = np.asarray(quat_xyzw, dtype=float)
    return 2.0 * np.arctan2(q[..., 1], q[..., 3])


def rot_y(theta: np.ndarray, a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """``Ry(theta) (a, 0, b)`` for arrays of angles, shape (..., 3)."""
    c, s = np.cos(theta), np.sin(theta)
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float), c)[:2]
    return np.stack([c * a + s * b, np.zeros_like(c * a), -s * a + c * b], axis=-1)


def box_centers(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    """Hull-box centres (..., N, 3) m from centroid positions (..., N, 3) and pitch (..., N)."""
    dz = 0.5 * model.pontoon_depth - model.centroid_height
    return np.asarray(centroids_m, float) + rot_y(theta_rad, 0.0, dz)


def _left_ends(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    g = model.centroid_in_pontoon
    return np.asarray(centroids_m, float) - rot_y(theta_rad, g[0], g[2])


def hinge_points(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray
                 ) -> np.ndarray:
    """Node positions (N+1, 3) m on the hinge line: node j is pontoon j+1's left hinge,
    node N the last pontoon's right end (from one frame's centroids (N, 3), pitch (N,))."""
    left = _left_ends(model, centroids_m, theta_rad)
    right = left[-1] + rot_y(theta_rad[-1], model.pontoon_length, 0.0)
    return np.vstack([left, right[None, :]])


def deck_points(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray,
                x_along_deck_m: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
    """Deck points (K, 3) m under deck abscissae x (K,) m from the left end (clamped to the
    bridge) and the pitch (K,) rad of the pontoon there, from one frame's poses."""
    x = np.atleast_1d(np.asarray(x_along_deck_m, float))
    l, n = model.pontoon_length, model.pontoons
    k = np.clip(np.floor(x / l), 0, n - 1).astype(int)
    s = np.clip(x - k * l, 0.0, l)
    left = _left_ends(model, centroids_m, theta_rad)
    th = np.asarray(theta_rad, float)[k]
    return left[k] + rot_y(th, s, model.deck_z_in_pontoon), th


def poses_from_node_heights(model: BridgeModel, z_nodes_m: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose frames of the rigid chain through node heights (K, N+1) m (hinge line): the
    centroids (K, N, 3) m, quaternions (K, N, 4) and pitches (K, N) rad, with
    ``sin theta_k = -(z_k - z_k-1) / l`` and node 0 at x = 0 (docs/physics.md section 2)."""
    z = np.atleast_2d(np.asarray(z_nodes_m, float))
    l = model.pontoon_length
    th = -np.arcsin(np.clip(np.diff(z, axis=-1) / l, -1.0, 1.0))
    x_left = np.concatenate([np.zeros(th.shape[:-1] + (1,)),
                             np.cumsum(l * np.cos(th), axis=-1)[..., :-1]], axis=-1)
    left = np.stack([x_left, np.zeros_like(x_left), z[..., :-1]], axis=-1)
    g = model.centroid_in_pontoon
    pos = left + rot_y(th, g[0], g[2])
    h = 0.5 * th
    quat = np.stack([np.zeros_like(h), np.sin(h), np.zeros_like(h), np.cos(h)], axis=-1)
    return pos, quat, th


def stops_from_theta(model: BridgeModel, theta_rad: np.ndarray) -> np.ndarray:
    """(..., N-1) bool: hinge j (1..N-1) at its stop, from pontoon pitches (..., N)."""
    rel = np.diff(np.asarray(theta_rad, float), axis=-1)
    if model.hinge_play is None:
        return np.zeros(rel.shape, dtype=bool)
    return np.abs(rel) >= model.hinge_play - STOP_TOLERANCE_RAD


def vehicle_box(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray,
                x_m: float) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """The vehicle's box at deck abscissa ``x_m`` (m) on one pose frame: centre (3,) m
    (on the deck, tilted with the pontoon under it; off the bridge level at x), pitch
    (rad) and size (length, width, height) m."""
    p, th = deck_points(model, centroids_m, theta_rad, x_m)
    on = 0.0 <= x_m <= model.bridge_length
    tilt = float(th[0]) if on else 0.0
    centre = p[0] + rot_y(np.array(tilt), 0.0, 0.5 * VEHICLE_SIZE_M[2])
    if not on:
        centre[0] = x_m
    size = (max(model.vehicle_footprint, VEHICLE_SIZE_M[0]), VEHICLE_SIZE_M[1],
            VEHICLE_SIZE_M[2])
    return centre, tilt, size


def hill_top(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray,
             x_acc_m: float) -> np.ndarray:
    """The deck point (3,) m above the accumulation at ``x_acc_m`` (m): the height of the
    nearest node plus the deck's height in the pontoon frame."""
    j = min(max(int(round(x_acc_m / model.pontoon_length)), 0), model.pontoons)
    top = hinge_points(model, centroids_m, theta_rad)[j]
    return np.array([x_acc_m, 0.0, top[2] + model.deck_z_in_pontoon])
