"""Sensor bags: pontoon IMU and GNSS messages (and the vehicle topics) into one MCAP file.

CDR payloads come from the rosbags type store (ROS 2 Kilted definitions, the library the
bundled bags are written with); the file is written by the project's
:class:`~floating_bridge_twin.io.recorder.McapRecorder` (ros2msg schemas of
:mod:`~floating_bridge_twin.io.msgdefs`, zstd chunks), which refuses to replace an
existing file unless asked. Topic names are fully qualified (``/bridge/pontoon_imu``),
as ``ros2 bag record`` and the bundled bags store them.

Messages (io/contract.py):

- ``bridge/pontoon_imu``, sensor_msgs/msg/Imu: ``header.frame_id`` ``pontoon_<k>``,
  ``linear_acceleration`` (m/s^2, pontoon frame, specific force), ``angular_velocity``
  (rad/s); no orientation: ``orientation`` is the identity and
  ``orientation_covariance[0] = -1`` (REP 145: "orientation not given");
  ``linear_acceleration_covariance`` and ``angular_velocity_covariance`` are diagonal
  with the noise variances (m^2/s^4, rad^2/s^2);
- ``bridge/pontoon_gnss``, geometry_msgs/msg/PointStamped, frame ``bridge``: ``point.x``
  the antenna's abscissa (m), ``point.z`` its height (m), ``point.y`` 0.
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from floating_bridge_twin.core.errors import InputError, RecordingError
from floating_bridge_twin.io.contract import (FRAME_ID, TOPIC_GNSS, TOPIC_IMU, TOPIC_MASS,
                                              TOPIC_POSITION, TOPIC_SPEED, TOPICS, imu_frame_id)

__all__ = ['SENSOR_BAG_T0_NS', 'META_SENSOR_BAG', 'imu_cdr', 'gnss_cdr', 'float64_cdr',
           'position_cdr', 'write_sensor_bag']

#: Bag time base of generated bags: 2025-01-01T00:00:00Z (ns); run t = 0 s is this instant
#: (the bundled vehicle bags' base, scripts/make_bags.py).
SENSOR_BAG_T0_NS = 1_735_689_600 * 1_000_000_000
#: Name of the MCAP metadata record holding the generator's parameters (JSON values).
META_SENSOR_BAG = 'floating_bridge_twin.sensor_bag'


@lru_cache(maxsize=1)
def _store():
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_KILTED)
    return ts, {n: ts.types[n] for n in (
        'sensor_msgs/msg/Imu', 'std_msgs/msg/Header', 'builtin_interfaces/msg/Time',
        'geometry_msgs/msg/Vector3', 'geometry_msgs/msg/Quaternion', 'geometry_msgs/msg/Point',
        'geometry_msgs/msg/PointStamped', 'std_msgs/msg/Float64')}


def _header(T, stamp_ns: int, frame_id: str):
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec),
                                    frame_id=frame_id)


def imu_cdr(stamp_ns: int, pontoon: int, accel_m_s2, gyro_rad_s, accel_var: float,
            gyro_var: float) -> bytes:
    """CDR of one sensor_msgs/msg/Imu: accel (3,) m/s^2 and gyro (3,) rad/s in the frame
    ``pontoon_<k>``, diagonal covariances accel_var (m^2/s^4) and gyro_var (rad^2/s^2),
    orientation not given (covariance[0] = -1)."""
    ts, T = _store()
    V = T['geometry_msgs/msg/Vector3']
    a = [float(v) for v in accel_m_s2]
    g = [float(v) for v in gyro_rad_s]
    ocov = np.zeros(9)
    ocov[0] = -1.0
    msg = T['sensor_msgs/msg/Imu'](
        header=_header(T, stamp_ns, imu_frame_id(pontoon)),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=ocov,
        angular_velocity=V(x=g[0], y=g[1], z=g[2]),
        angular_velocity_covariance=np.diag([gyro_var] * 3).ravel().astype(float),
        linear_acceleration=V(x=a[0], y=a[1], z=a[2]),
        linear_acceleration_covariance=np.diag([accel_var] * 3).ravel().astype(float))
    return bytes(ts.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))


def _point_stamped(stamp_ns: int, x: float, y: float, z: float) -> bytes:
    ts, T = _store()
    msg = T['geometry_msgs/msg/PointStamped'](
        header=_header(T, stamp_ns, FRAME_ID),
        point=T['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=float(z)))
    return bytes(ts.serialize_cdr(msg, 'geometry_msgs/msg/PointStamped'))


def gnss_cdr(stamp_ns: int, x_m: float, z_m: float) -> bytes:
    """CDR of one GNSS reading: PointStamped in frame ``bridge``, (x_m, 0, z_m) m."""
    return _point_stamped(stamp_ns, x_m, 0.0, z_m)


def position_cdr(stamp_ns: int, x_m: float) -> bytes:
    """CDR of one ``vehicle/position``: PointStamped in frame ``bridge``, (x_m, 0, 0) m."""
    return _point_stamped(stamp_ns, x_m, 0.0, 0.0)


def float64_cdr(value: float) -> bytes:
    """CDR of one std_msgs/msg/Float64 (``vehicle/speed`` m/s, ``vehicle/mass`` kg)."""
    ts, T = _store()
    return bytes(ts.serialize_cdr(T['std_msgs/msg/Float64'](data=float(value)),
                                  'std_msgs/msg/Float64'))


def write_sensor_bag(path: str | os.PathLike, messages: Iterable[tuple[str, bytes, int]], *,
                     metadata: Mapping[str, object] | None = None,
                     overwrite: bool = False) -> dict[str, int]:
    """Write ``(contract topic, cdr, log_time_ns)`` items, sorted here by log time, to the
    MCAP file ``path``; ``metadata`` (JSON-able values) goes in the record
    :data:`META_SENSOR_BAG`. An existing file is a RecordingError unless ``overwrite``.
    Returns the message count per contract topic."""
    from floating_bridge_twin.io.recorder import McapRecorder
    known = (TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS, TOPIC_IMU, TOPIC_GNSS)
    items = sorted(messages, key=lambda m: m[2])
    topics = {t for t, _, _ in items}
    if topics - set(known):
        raise InputError(f'write_sensor_bag: topic(s) {sorted(topics - set(known))} not in '
                         f'{list(known)}')
    p = Path(path)
    if p.exists() and not overwrite:
        raise RecordingError(f'sensor bag {str(p)!r} exists; add --force to replace it')
    meta = {META_SENSOR_BAG: {k: json.dumps(v, sort_keys=True) for k, v in
                              (metadata or {}).items()}}
    counts = {t: 0 for t in known}
    with McapRecorder(p, overwrite=overwrite, metadata=meta, flush_interval_ns=None,
                      chunk_size=1 << 20) as rec:
        for topic in sorted(topics, key=known.index):
            rec.register('/' + topic, TOPICS[topic].type)
        for topic, raw, log_ns in items:
            rec.write('/' + topic, raw, log_time_ns=int(log_ns))
            counts[topic] += 1
    return {t: c for t, c in counts.items() if c}
