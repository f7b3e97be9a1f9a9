"""Pure conversions from the core's state to ROS 2 messages (no node, no spinning).

Frames and conventions (frame ``bridge``, SI units):

- x along the bridge axis from the left end (node 0), y across, z up; the still
  water line is z = 0 (the unloaded nodes sit at ``hinge_height - draft``).
- ``pontoon_poses``: one Pose per pontoon k = 0..N-1. **position = the pontoon's
  centroid** (centre of mass, ``model.centroid_in_pontoon`` placed by ``M_0k``);
  orientation = rotation about +y by ``theta_k`` (positive: right end down), as
  the quaternion ``(x, y, z, w) = (0, sin(theta/2), 0, cos(theta/2))``.
- ``node_displacements``: Float64MultiArray, m, nodes 0..N, height above the
  unloaded equilibrium (up positive); layout dim label ``'node'``.
- Markers: one CUBE per pontoon (the hull box, centred at the box centre), a
  water-line LINE_STRIP at z = 0, a CUBE for the vehicle (on the deck).

:class:`WaveDetector` is the wave-accumulation warning rule (pure numpy, no
rclpy); it lives here for this slice and belongs in the core's detector module.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, Pose, PoseArray
from std_msgs.msg import ColorRGBA, Float64MultiArray, Header, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from .kinematics import kinematics, point_world
from .state import node_displacements

__all__ = ['FRAME_ID', 'LEVEL_NAMES', 'WaveAssessment', 'WaveDetector', 'stamp_from_ns',
           'pontoon_poses', 'displacements_msg', 'markers_msg', 'wave_warning_msg',
           'assess_pontoons']

FRAME_ID = 'bridge'
OK, WARN, ERROR = 0, 1, 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}
_LEVEL_BYTES = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN,
                ERROR: DiagnosticStatus.ERROR}


def stamp_from_ns(t_ns: int) -> TimeMsg:
    t_ns = max(int(t_ns), 0)
    return TimeMsg(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def _header(t_ns: int) -> Header:
    return Header(stamp=stamp_from_ns(t_ns), frame_id=FRAME_ID)


def _quat_y(theta: float):
    h = 0.5 * float(theta)
    return 0.0, math.sin(h), 0.0, math.cos(h)


def pontoon_poses(model, q: np.ndarray, t_ns: int, kin=None) -> PoseArray:
    """PoseArray of the N pontoon centroids, frame ``bridge``, rotated about y by theta_k."""
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    c = model.centroid_in_pontoon
    idx = np.arange(model.pontoons)
    x, z = point_world(kin, idx, c[0], c[2])
    msg = PoseArray(header=_header(t_ns))
    poses = []
    for k in range(model.pontoons):
        p = Pose()
        p.position.x, p.position.y, p.position.z = float(x[k]), 0.0, float(z[k])
        qx, qy, qz, qw = _quat_y(kin.theta[k])
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = qx, qy, qz, qw
        poses.append(p)
    msg.poses = poses
    return msg


def displacements_msg(model, q: np.ndarray) -> Float64MultiArray:
    """Node displacements (m, nodes 0..N, up positive) with a one-dimension layout 'node'."""
    d = node_displacements(model, q)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='node', size=int(d.size), stride=int(d.size))]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in d]
    return msg


def assess_pontoons(model, kin) -> tuple[np.ndarray, np.ndarray]:
    """Per pontoon (N,) bool: ``emerged`` (a keel end above the water line z = 0) and
    ``awash`` (a deck end below it)."""
    idx = np.arange(model.pontoons)
    l = model.pontoon_length
    ends = []
    for s in (0.0, l):
        _, zk = point_world(kin, idx, s, model.keel_z_in_pontoon)
        _, zd = point_world(kin, idx, s, model.deck_z_in_pontoon)
        ends.append((zk, zd))
    emerged = (ends[0][0] > 0.0) | (ends[1][0] > 0.0)
    awash = (ends[0][1] < 0.0) | (ends[1][1] < 0.0)
    return emerged, awash


def markers_msg(model, q: np.ndarray, vehicle_x_m: float, has_vehicle: bool, t_ns: int,
                level: int = OK, kin=None) -> MarkerArray:
    """Pontoon CUBEs (ns 'pontoons', id k), the water line (ns 'water') and the vehicle
    (ns 'vehicle'; DELETE when no position is known). Pontoon colour follows ``level``."""
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    header = _header(t_ns)
    l, B, D = model.pontoon_length, model.pontoon_width, model.pontoon_depth
    zc = 0.5 * D - model.hinge_height       # box centre in frame k
    idx = np.arange(model.pontoons)
    x, z = point_world(kin, idx, 0.5 * l, zc)
    color = {OK: ColorRGBA(r=0.6, g=0.6, b=0.65, a=1.0),
             WARN: ColorRGBA(r=0.95, g=0.7, b=0.1, a=1.0),
             ERROR: ColorRGBA(r=0.9, g=0.15, b=0.1, a=1.0)}[level]
    out = []
    for k in range(model.pontoons):
        m = Marker(header=header, ns='pontoons', id=k, type=Marker.CUBE, action=Marker.ADD)
        m.pose.position.x, m.pose.position.z = float(x[k]), float(z[k])
        qx, qy, qz, qw = _quat_y(kin.theta[k])
        m.pose.orientation.y, m.pose.orientation.w = qy, qw
        m.scale.x, m.scale.y, m.scale.z = l, B, D
        m.color = color
        out.append(m)
    w = Marker(header=header, ns='water', id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    w.pose.orientation.w = 1.0
    w.scale.x = 0.05
    w.color = ColorRGBA(r=0.1, g=0.4, b=0.9, a=0.8)
    L = model.bridge_length
    w.points = [Point(x=-0.1 * L, y=0.0, z=0.0), Point(x=1.1 * L, y=0.0, z=0.0)]
    out.append(w)
    v = Marker(header=header, ns='vehicle', id=0, type=Marker.CUBE)
    if has_vehicle and math.isfinite(vehicle_x_m):
        v.action = Marker.ADD
        zdeck = _deck_height(model, kin, vehicle_x_m)
        v.pose.position.x, v.pose.position.z = float(vehicle_x_m), zdeck + 1.0
        v.pose.orientation.w = 1.0
        v.scale.x, v.scale.y, v.scale.z = max(model.vehicle_footprint, 4.0), 2.5, 2.0
        v.color = ColorRGBA(r=0.2, g=0.7, b=0.2, a=1.0)
    else:
        v.action = Marker.DELETE
    out.append(v)
    return MarkerArray(markers=out)


def _deck_height(model, kin, x_m: float) -> float:
    """Deck height (m) under abscissa x (clamped to the bridge; shore = unloaded deck)."""
    N, l = model.pontoons, model.pontoon_length
    k = int(np.clip(np.floor(x_m / l), 0, N - 1))
    s = float(np.clip(x_m - kin.node_x[k], 0.0, l))
    _, z = point_world(kin, np.array([k]), s, model.deck_z_in_pontoon)
    return float(z[0])


@dataclass
class WaveAssessment:
    """One evaluation of the detector (SI units)."""

    level: int
    accumulation_m: float
    accumulation_x_m: float
    accumulation_node: int
    deck_grade_percent: float
    hinges_at_stops: int
    pontoons_emerged: int
    pontoons_awash: int
    vehicle_x_m: float
    lookahead_m: float
    message: str


class WaveDetector:
    """Warning level from the accumulation ahead of the vehicle, with hysteresis.

    accumulation = max(0, max node displacement above equilibrium) over the nodes
    with ``vehicle_x + footprint/2 < x_j <= vehicle_x + lookahead`` (every node
    when no position is known). Level rises to WARN at ``>= warn_m``, to ERROR at
    ``>= error_m``; it falls back only below ``(1 - hysteresis)`` times the
    threshold of the level it is in. deck grade = max |100 tan(theta)| over the
    pontoons touching that window.
    """

    def __init__(self, warn_m: float, error_m: float, lookahead_m: float,
                 hysteresis: float = 0.2):
        self.warn_m, self.error_m, self.lookahead_m = warn_m, error_m, lookahead_m
        self.hysteresis = hysteresis
        self.level = OK

    def _level(self, acc: float) -> int:
        h = 1.0 - self.hysteresis
        lvl = self.level
        if acc >= self.error_m:
            return ERROR
        if lvl == ERROR and acc >= h * self.error_m:
            return ERROR
        if acc >= self.warn_m:
            return WARN
        if lvl >= WARN and acc >= h * self.warn_m:
            return WARN
        return OK

    def update(self, model, q: np.ndarray, stop_side: np.ndarray, vehicle_x_m: float,
               has_vehicle: bool, kin=None) -> WaveAssessment:
        kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
        disp = node_displacements(model, q)
        nx = kin.node_x
        if has_vehicle and math.isfinite(vehicle_x_m):
            lo = vehicle_x_m + 0.5 * model.vehicle_footprint
            window = (nx > lo) & (nx <= vehicle_x_m + self.lookahead_m)
        else:
            window = np.ones(nx.size, dtype=bool)
        if np.any(window):
            d = np.where(window, disp, -np.inf)
            j = int(np.argmax(d))
            acc = max(float(d[j]), 0.0)
            nodes = np.nonzero(window)[0]
            pont = np.unique(np.clip(np.concatenate([nodes - 1, nodes]), 0, model.pontoons - 1))
            grade = float(np.max(np.abs(100.0 * np.tan(kin.theta[pont]))))
        else:
            j, acc, grade = -1, 0.0, 0.0
        self.level = self._level(acc)
        emerged, awash = assess_pontoons(model, kin)
        stops = int(np.count_nonzero(stop_side))
        x_acc = float(nx[j]) if j >= 0 else math.nan
        if self.level == OK:
            text = f'no wave accumulation ahead ({acc * 100:.1f} cm)'
        else:
            text = (f'wave accumulation {acc * 100:.1f} cm at x = {x_acc:.1f} m, '
                    f'{x_acc - vehicle_x_m:.1f} m ahead of the vehicle'
                    if has_vehicle else f'wave accumulation {acc * 100:.1f} cm at x = '
                                        f'{x_acc:.1f} m')
        return WaveAssessment(self.level, acc, x_acc, j, grade, stops,
                              int(np.count_nonzero(emerged)), int(np.count_nonzero(awash)),
                              float(vehicle_x_m), self.lookahead_m, text)


def _kv(key: str, value) -> KeyValue:
    if isinstance(value, float):
        value = 'nan' if not math.isfinite(value) else f'{value:.6g}'
    return KeyValue(key=key, value=str(value))


def wave_warning_msg(a: WaveAssessment, t_ns: int, name: str = 'twin: wave accumulation',
                     advised_speed_m_s: float | None = None) -> DiagnosticArray:
    """DiagnosticArray with one status; key names carry their units (``_m``, ``_percent``)."""
    st = DiagnosticStatus(level=_LEVEL_BYTES[a.level], name=name, message=a.message,
                          hardware_id='floating_bridge')
    vals = [_kv('level', LEVEL_NAMES[a.level]),
            _kv('accumulation_m', a.accumulation_m),
            _kv('accumulation_x_m', a.accumulation_x_m),
            _kv('accumulation_node', a.accumulation_node),
            _kv('accumulation_ahead_m', a.accumulation_x_m - a.vehicle_x_m),
            _kv('deck_grade_percent', a.deck_grade_percent),
            _kv('hinges_at_stops', a.hinges_at_stops),
            _kv('pontoons_emerged', a.pontoons_emerged),
            _kv('pontoons_awash', a.pontoons_awash),
            _kv('vehicle_x_m', a.vehicle_x_m),
            _kv('lookahead_m', a.lookahead_m)]
    if advised_speed_m_s is not None:
        vals.append(_kv('advised_speed_m_s', float(advised_speed_m_s)))
    st.values = vals
    return DiagnosticArray(header=_header(t_ns), status=[st])


def advised_speed(a: WaveAssessment, speed_m_s: float, warn_m: float) -> float:
    """PROVISIONAL rule: the current speed when OK; otherwise the current speed times
    ``warn_m / accumulation`` (ERROR: times half that). To be replaced by a prediction."""
    v = max(float(speed_m_s), 0.0) if math.isfinite(speed_m_s) else 0.0
    if a.level == OK or a.accumulation_m <= 0.0:
        return v
    f = min(1.0, warn_m / a.accumulation_m)
    if a.level == ERROR:
        f *= 0.5
    return v * f
