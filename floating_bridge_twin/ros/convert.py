"""Pure conversions from the twin's plain data to ROS 2 messages (no node, no spinning).

Frames and conventions (frame ``bridge``, the node's ``frame_id`` parameter: every
function takes ``frame_id``, default the contract's ``FRAME_ID``; SI units):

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

The twin's diagnostics (:class:`~floating_bridge_twin.runtime.twin.Status`) become
DiagnosticArrays here.
"""

from __future__ import annotations

import math
import struct

import numpy as np
from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Point, PointStamped, Pose, PoseArray
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Imu
from std_msgs.msg import ColorRGBA, Float64, Float64MultiArray, Header, MultiArrayDimension
from visualization_msgs.msg import Marker, MarkerArray

from floating_bridge_twin.analysis.detector import ERROR, LEVEL_NAMES, OK, WARN, Assessment
from floating_bridge_twin.core.kinematics import kinematics, point_world
from floating_bridge_twin.core.state import node_displacements
from floating_bridge_twin.io.cdr import float64_multiarray_cdr, pose_array_cdr
from floating_bridge_twin.io.contract import FRAME_ID, TOPIC_IMU, TOPIC_POSITION

__all__ = ['stamp_from_ns', 'header', 'pontoon_poses', 'pontoon_poses_cdr',
           'displacements_msg', 'displacements_cdr', 'markers_msg', 'markers_cdr',
           'wave_warning_msg', 'mark_stale', 'status_msg', 'input_msg', 'displacement_std_cdr',
           'sensor_values', 'sensor_msg']

_LEVEL_BYTES = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN,
                ERROR: DiagnosticStatus.ERROR, 3: DiagnosticStatus.STALE}
_LEVEL_TEXT = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', 3: 'STALE'}


def stamp_from_ns(t_ns: int) -> TimeMsg:
    t_ns = max(int(t_ns), 0)
    return TimeMsg(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)


def header(t_ns: int, frame_id: str = FRAME_ID) -> Header:
    """Header stamped ``t_ns`` (ns) in frame ``frame_id``."""
    return Header(stamp=stamp_from_ns(t_ns), frame_id=frame_id)


#: Above this many pontoons the markers draw the pontoons as one CUBE_LIST.
MARKER_CUBES_MAX = 100


def _quat_y(theta: float):
    h = 0.5 * float(theta)
    return 0.0, math.sin(h), 0.0, math.cos(h)


def pontoon_poses(model, q: np.ndarray, t_ns: int, kin=None,
                  frame_id: str = FRAME_ID) -> PoseArray:
    """PoseArray of the N pontoon centroids, frame ``bridge``, rotated about y by theta_k."""
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    c = model.centroid_in_pontoon
    idx = np.arange(model.pontoons)
    x, z = point_world(kin, idx, c[0], c[2])
    msg = PoseArray(header=header(t_ns, frame_id))
    poses = []
    for k in range(model.pontoons):
        p = Pose()
        p.position.x, p.position.y, p.position.z = float(x[k]), 0.0, float(z[k])
        qx, qy, qz, qw = _quat_y(kin.theta[k])
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = qx, qy, qz, qw
        poses.append(p)
    msg.poses = poses
    return msg


def pontoon_poses_cdr(model, q: np.ndarray, t_ns: int, kin=None,
                      frame_id: str = FRAME_ID) -> bytes:
    """The same PoseArray as :func:`pontoon_poses`, as CDR bytes built from numpy (fast at
    N = 1000: microseconds instead of tens of milliseconds of message objects)."""
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    c = model.centroid_in_pontoon
    x, z = point_world(kin, np.arange(model.pontoons), c[0], c[2])
    zeros = np.zeros(model.pontoons)
    h = 0.5 * kin.theta
    pos = np.stack([x, zeros, z], axis=1)
    quat = np.stack([zeros, np.sin(h), zeros, np.cos(h)], axis=1)
    return pose_array_cdr(t_ns, frame_id, pos, quat)


def displacements_cdr(model, q: np.ndarray) -> bytes:
    """The same Float64MultiArray as :func:`displacements_msg`, as CDR bytes."""
    return float64_multiarray_cdr(node_displacements(model, q), 'node')


def convoy_speeds_cdr(speeds_m_s) -> bytes:
    """``convoy/advised_speeds``: m/s per vehicle of ``convoy/vehicles`` (rows' order), a
    Float64MultiArray with one layout dimension 'vehicle', as CDR bytes."""
    return float64_multiarray_cdr(np.asarray(speeds_m_s, dtype=float), 'vehicle')


def displacements_msg(model, q: np.ndarray) -> Float64MultiArray:
    """Node displacements (m, nodes 0..N, up positive) with a one-dimension layout 'node'."""
    d = node_displacements(model, q)
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='node', size=int(d.size), stride=int(d.size))]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in d]
    return msg


def _marker_values(model, kin, vehicle_x_m: float, has_vehicle: bool):
    """The numbers of the markers that change: box centres x, z (N,) m, their rotation
    about y as quaternion (y, w) components (N,), and the vehicle box centre (x, z) m or
    None (no position known: its marker is a DELETE)."""
    l, D = model.pontoon_length, model.pontoon_depth
    x, z = point_world(kin, np.arange(model.pontoons), 0.5 * l, 0.5 * D - model.hinge_height)
    h = 0.5 * np.asarray(kin.theta, dtype=float)
    veh = None
    if has_vehicle and math.isfinite(vehicle_x_m):
        veh = (float(vehicle_x_m), _deck_height(model, kin, vehicle_x_m) + 1.0)
    return x, z, np.sin(h), np.cos(h), veh


def markers_msg(model, q: np.ndarray, vehicle_x_m: float, has_vehicle: bool, t_ns: int,
                level: int = OK, kin=None, _cube_points=None,
                frame_id: str = FRAME_ID, _values=None) -> MarkerArray:
    """Pontoon CUBEs (ns 'pontoons', id k), the water line (ns 'water') and the vehicle
    (ns 'vehicle'; DELETE when no position is known). Pontoon colour follows ``level``.
    (For :func:`markers_cdr`: ``_cube_points``, the CUBE_LIST's points instead of the
    pontoon centres; ``_values``, :func:`_marker_values`' numbers instead of those of q.)"""
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    hdr = header(t_ns, frame_id)
    l, B, D = model.pontoon_length, model.pontoon_width, model.pontoon_depth
    x, z, qy, qw, veh = (_marker_values(model, kin, vehicle_x_m, has_vehicle)
                         if _values is None else _values)
    color = {OK: ColorRGBA(r=0.6, g=0.6, b=0.65, a=1.0),
             WARN: ColorRGBA(r=0.95, g=0.7, b=0.1, a=1.0),
             ERROR: ColorRGBA(r=0.9, g=0.15, b=0.1, a=1.0)}[level]
    out = []
    if model.pontoons > MARKER_CUBES_MAX:
        # one CUBE_LIST (ns 'pontoons', id 0): boxes at the pontoon centres, all level
        # (pitches of a few degrees are not drawn); per-pontoon CUBEs would cost ~85 ms
        # of message objects per publish at N = 1000
        m = Marker(header=hdr, ns='pontoons', id=0, type=Marker.CUBE_LIST,
                   action=Marker.ADD)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = l, B, D
        m.color = color
        m.points = [Point(x=float(a), y=0.0, z=float(b)) for a, b in zip(x, z)] \
            if _cube_points is None else _cube_points
        out.append(m)
    for k in range(model.pontoons if model.pontoons <= MARKER_CUBES_MAX else 0):
        m = Marker(header=hdr, ns='pontoons', id=k, type=Marker.CUBE, action=Marker.ADD)
        m.pose.position.x, m.pose.position.z = float(x[k]), float(z[k])
        m.pose.orientation.y, m.pose.orientation.w = float(qy[k]), float(qw[k])
        m.scale.x, m.scale.y, m.scale.z = l, B, D
        m.color = color
        out.append(m)
    w = Marker(header=hdr, ns='water', id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    w.pose.orientation.w = 1.0
    w.scale.x = 0.05
    w.color = ColorRGBA(r=0.1, g=0.4, b=0.9, a=0.8)
    L = model.bridge_length
    w.points = [Point(x=-0.1 * L, y=0.0, z=0.0), Point(x=1.1 * L, y=0.0, z=0.0)]
    out.append(w)
    v = Marker(header=hdr, ns='vehicle', id=0, type=Marker.CUBE)
    if veh is not None:
        v.action = Marker.ADD
        v.pose.position.x, v.pose.position.z = veh
        v.pose.orientation.w = 1.0
        v.scale.x, v.scale.y, v.scale.z = max(model.vehicle_footprint, 4.0), 2.5, 2.0
        v.color = ColorRGBA(r=0.2, g=0.7, b=0.2, a=1.0)
    else:
        v.action = Marker.DELETE
    out.append(v)
    return MarkerArray(markers=out)


#: Three doubles no bridge coordinate takes: the placeholder point markers_cdr replaces.
_SENTINEL_XYZ = (-1.234567890123e-300, 9.87654321e-299, -5.55e-301)
_SENTINEL_BYTES = np.array(_SENTINEL_XYZ, dtype='<f8').tobytes()
_POINTS_LEN_AT: dict = {}           # sentinel offset -> offset of the points' u32 length


def _points_len_offset(raw: bytes, i: int, two: bytes) -> int:
    """Offset of the u32 count of the sequence whose first element is at ``i``: the
    count is 4 or 8 bytes (alignment) before it; ``two`` is the same message with two
    placeholder points, where only that count differs (1 -> 2)."""
    one_b, two_b = (1).to_bytes(4, 'little'), (2).to_bytes(4, 'little')
    for k in (i - 4, i - 8):
        if raw[k:k + 4] == one_b and two[k:k + 4] == two_b:
            return k
    raise ValueError('markers_cdr: cannot locate the CUBE_LIST points count')


def markers_cdr(model, q: np.ndarray, vehicle_x_m: float, has_vehicle: bool, t_ns: int,
                level: int = OK, kin=None, frame_id: str = FRAME_ID) -> bytes:
    """The same MarkerArray as :func:`markers_msg`, as CDR bytes. Above
    ``MARKER_CUBES_MAX`` pontoons the CUBE_LIST's points are written from numpy into the
    rclpy serialisation of the message with one placeholder point (1.5 ms of Point
    objects and serialisation at N = 1000 become ~0.1 ms); a Point is 24 bytes, so every
    later field keeps its 8-byte alignment. test_cdr checks the bytes decode to
    markers_msg."""
    kin = kinematics(q, np.zeros_like(q), model.pontoon_length) if kin is None else kin
    if model.pontoons <= MARKER_CUBES_MAX:
        return _cubes_cdr(model, kin, vehicle_x_m, has_vehicle, t_ns, level, frame_id)
    sx, sy, sz = _SENTINEL_XYZ
    raw = serialize_message(markers_msg(model, q, vehicle_x_m, has_vehicle, t_ns, level, kin,
                                        _cube_points=[Point(x=sx, y=sy, z=sz)],
                                        frame_id=frame_id))
    i = raw.find(_SENTINEL_BYTES)
    k = _POINTS_LEN_AT.get(i)
    if k is None:
        two = serialize_message(markers_msg(
            model, q, vehicle_x_m, has_vehicle, t_ns, level, kin,
            _cube_points=[Point(x=sx, y=sy, z=sz), Point(x=sx, y=sy, z=sz)],
            frame_id=frame_id))
        k = _POINTS_LEN_AT[i] = _points_len_offset(raw, i, two)
    l, D = model.pontoon_length, model.pontoon_depth
    x, z = point_world(kin, np.arange(model.pontoons), 0.5 * l, 0.5 * D - model.hinge_height)
    pts = np.zeros((model.pontoons, 3), dtype='<f8')
    pts[:, 0], pts[:, 2] = x, z
    return b''.join((raw[:k], int(model.pontoons).to_bytes(4, 'little'), raw[k + 4:i],
                     pts.tobytes(), raw[i + 24:]))


#: A stamp no twin publishes (s, ns), and the first of the placeholder doubles (huge,
#: finite, each bit pattern once) that _cubes_cdr's templates carry in place of values.
_STAMP_SENTINEL = (0x5EED5EED, 0x3A5A5A5A)
_F64_SENTINEL0 = 0x7FE1_2345_6789_0000
_CUBE_TEMPLATES: dict = {}          # (N, level, vehicle, frame) -> (model, raw, offsets)


def _cube_template(model, level: int, vehicle: bool, frame_id: str):
    """rclpy's serialisation of markers_msg with placeholders, and where they are: the
    stamps (byte offsets of each header's sec), and the doubles (x, z, qy, qw per box,
    then the vehicle's x, z) as indices into the body's 8-byte words; None when some
    placeholder is not found exactly once at an aligned place."""
    key = (model.pontoons, level, vehicle, frame_id)
    got = _CUBE_TEMPLATES.get(key)
    if got is not None and got[0] is model:
        return got[1:]
    n = model.pontoons
    ph = struct.unpack(f'<{4 * n + 2}d', struct.pack(
        f'<{4 * n + 2}Q', *range(_F64_SENTINEL0, _F64_SENTINEL0 + 4 * n + 2)))
    ph = np.array(ph)
    vals = (ph[0:n], ph[n:2 * n], ph[2 * n:3 * n], ph[3 * n:4 * n],
            (ph[4 * n], ph[4 * n + 1]) if vehicle else None)
    sec, nsec = _STAMP_SENTINEL
    raw = serialize_message(markers_msg(model, np.zeros(n + 1), math.nan, False,
                                        sec * 1_000_000_000 + nsec, level,
                                        kin=_NO_KIN, frame_id=frame_id, _values=vals))
    stamp = struct.pack('<iI', sec, nsec)
    stamps, i = [], raw.find(stamp)
    while i >= 0:
        stamps.append(i)
        i = raw.find(stamp, i + 1)
    words = []
    for v in ph[:4 * n + (2 if vehicle else 0)]:
        b = struct.pack('<d', v)
        i = raw.find(b)
        if i < 0 or raw.count(b) != 1 or (i - 4) % 8:
            return None
        words.append((i - 4) // 8)
    if len(stamps) != n + 2 or any((s - 4) % 4 for s in stamps):
        return None
    out = (raw, np.array(stamps), np.array(words))
    _CUBE_TEMPLATES[key] = (model, *out)
    return out


class _NoKin:
    """Stands for a chain geometry where markers_msg is given its numbers (_values)."""

    theta = node_x = node_z = None


_NO_KIN = _NoKin()


def _cubes_cdr(model, kin, vehicle_x_m, has_vehicle, t_ns, level, frame_id) -> bytes:
    """markers_cdr at or below MARKER_CUBES_MAX pontoons: the numbers written into a
    cached rclpy serialisation of the message (the N + 2 markers' objects and their
    serialisation cost ~1 ms a publish at N = 15; this ~20 us)."""
    vals = _marker_values(model, kin, vehicle_x_m, has_vehicle)
    tpl = _cube_template(model, level, vals[4] is not None, frame_id)
    if tpl is None:                 # cannot happen with rclpy's CDR; kept correct anyway
        return serialize_message(markers_msg(model, None, vehicle_x_m, has_vehicle, t_ns,
                                             level, kin, frame_id=frame_id, _values=vals))
    raw, stamps, words = tpl
    buf = bytearray(raw)
    f = np.frombuffer(buf, dtype='<f8', offset=4, count=(len(buf) - 4) // 8)
    f[words] = np.concatenate(vals[:4] + ((np.array(vals[4]),) if vals[4] else ()))
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    u = np.frombuffer(buf, dtype='<u4', offset=4, count=(len(buf) - 4) // 4)
    k = (stamps - 4) // 4
    u[k] = np.uint32(sec & 0xFFFFFFFF)
    u[k + 1] = nsec
    return bytes(buf)


def _deck_height(model, kin, x_m: float) -> float:
    """Deck height (m) under abscissa x (clamped to the bridge; shore = unloaded deck)."""
    N, l = model.pontoons, model.pontoon_length
    k = int(np.clip(np.floor(x_m / l), 0, N - 1))
    s = float(np.clip(x_m - kin.node_x[k], 0.0, l))
    _, z = point_world(kin, np.array([k]), s, model.deck_z_in_pontoon)
    return float(z[0])


def _kv(key: str, value) -> KeyValue:
    if isinstance(value, float):
        value = 'nan' if not math.isfinite(value) else f'{value:.6g}'
    return KeyValue(key=key, value=str(value))


def wave_warning_msg(a: Assessment, t_ns: int, name: str = 'twin: wave accumulation',
                     advised_speed_m_s: float | None = None,
                     extra: dict | None = None, frame_id: str = FRAME_ID,
                     hardware_id: str = FRAME_ID) -> DiagnosticArray:
    """DiagnosticArray with one status named ``name`` (``<node name>: <task>``, the
    diagnostic_updater convention); key names carry their units (``_m``, ``_percent``)."""
    st = DiagnosticStatus(level=_LEVEL_BYTES[a.level], name=name, message=a.message,
                          hardware_id=hardware_id)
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
            _kv('lookahead_m', a.lookahead_m),
            _kv('max_grade_ahead_percent', a.max_grade_ahead_percent),
            _kv('wave_speed_ratio', a.wave_speed_ratio)]
    if advised_speed_m_s is not None:
        vals.append(_kv('advised_speed_m_s', float(advised_speed_m_s)))
    for key, value in (extra or {}).items():
        vals.append(_kv(key, value))
    st.values = vals
    return DiagnosticArray(header=header(t_ns, frame_id), status=[st])


def mark_stale(w: DiagnosticArray, stale: list, message: str) -> None:
    """Turn a wave warning into STALE (the ``stale`` topics, the new ``message``), keeping
    the level the detector assessed as ``assessed_level``."""
    st = w.status[0]
    assessed = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
    st.level = DiagnosticStatus.STALE
    st.message = message
    for kv in st.values:
        if kv.key == 'level':
            kv.value = 'STALE'
    st.values.append(KeyValue(key='stale_inputs', value=','.join(stale)))
    st.values.append(KeyValue(key='assessed_level', value=_LEVEL_TEXT.get(assessed, '?')))


def status_msg(status, t_ns: int, hardware_id: str = FRAME_ID, node_name: str = '',
               frame_id: str = FRAME_ID) -> DiagnosticArray:
    """DiagnosticArray of one :class:`~floating_bridge_twin.runtime.health.Status`, named
    ``<node_name>: <status.name>`` (the diagnostic_updater convention; the status name
    alone without ``node_name``)."""
    name = f'{node_name}: {status.name}' if node_name else status.name
    st = DiagnosticStatus(level=_LEVEL_BYTES[status.level], name=name,
                          hardware_id=hardware_id, message=status.message,
                          values=[KeyValue(key=k, value=v) for k, v in status.values])
    return DiagnosticArray(header=header(t_ns, frame_id), status=[st])


def input_msg(topic: str, value: float, stamp_ns: int, frame_id: str = FRAME_ID):
    """The message of one vehicle input (PointStamped in frame ``frame_id`` for
    ``vehicle/position``, else Float64)."""
    if topic == TOPIC_POSITION:
        msg = PointStamped()
        msg.header.stamp = stamp_from_ns(stamp_ns)
        msg.header.frame_id = frame_id
        msg.point.x = float(value)
        return msg
    return Float64(data=float(value))


def displacement_std_cdr(std_m) -> bytes:
    """``bridge/node_displacement_std``: the ensemble's spread (N+1,) m of the node
    displacements, the same Float64MultiArray layout (dim 'node') as
    :func:`displacements_cdr`, as CDR bytes."""
    return float64_multiarray_cdr(np.asarray(std_m, dtype=float), 'node')


def sensor_values(topic: str, msg) -> tuple:
    """The numbers of a pontoon-sensor message, as the twin takes them: IMU (a_x, a_y,
    a_z m/s^2, w_x, w_y, w_z rad/s), GNSS (x, y, z m)."""
    if topic == TOPIC_IMU:
        a, w = msg.linear_acceleration, msg.angular_velocity
        return (float(a.x), float(a.y), float(a.z), float(w.x), float(w.y), float(w.z))
    p = msg.point
    return (float(p.x), float(p.y), float(p.z))


def sensor_msg(topic: str, stamp_ns: int, frame_id: str, values):
    """The message of one pontoon-sensor reading (an input bag's, for the recording):
    sensor_msgs/Imu (no orientation: ``orientation_covariance[0] = -1``) or
    PointStamped, from :func:`sensor_values`' numbers."""
    if topic == TOPIC_IMU:
        msg = Imu()
        msg.header.stamp = stamp_from_ns(stamp_ns)
        msg.header.frame_id = frame_id
        msg.orientation_covariance[0] = -1.0
        a, w = msg.linear_acceleration, msg.angular_velocity
        a.x, a.y, a.z, w.x, w.y, w.z = (float(v) for v in values)
        return msg
    msg = PointStamped()
    msg.header.stamp = stamp_from_ns(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in values)
    return msg
