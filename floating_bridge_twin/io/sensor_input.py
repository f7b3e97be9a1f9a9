"""Reading the pontoon-sensor topics of a bag into the estimator's readings table.

``bridge/pontoon_imu`` (sensor_msgs/Imu, ``header.frame_id = pontoon_<k>``) and
``bridge/pontoon_gnss`` (geometry_msgs/PointStamped in frame ``bridge``: the deck point's
``x`` names the pontoon, ``floor(x / l)``, ``z`` the height) of the io/contract.py
sensor contract. Messages are grouped into samples by their ``header.stamp``: sample i of
a sensor kind is the stamp nearest ``t0 + i / rate`` (the stamps' jitter is well under a
period), so a table row holds one reading per sensor, NaN where a message is missing
(dropout, a dead sensor). t0 is the bag's ``t0_ns`` metadata (make-sensor-bag) or else
its first message. The vehicle topics are read by :func:`floating_bridge_twin.io.bag_input.read_vehicle_bag`.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from floating_bridge_twin.core.errors import BagError, BridgeTwinError
from floating_bridge_twin.io.contract import IMU_FRAME_PREFIX, TOPIC_GNSS, TOPIC_IMU
from floating_bridge_twin.io.mcap_read import read_messages, read_metadata

__all__ = ['SensorBag', 'read_sensor_bag', 'SensorEvent', 'read_sensor_events']


@dataclass(frozen=True)
class SensorBag:
    """The readings of a bag: ``t_s`` (K,) sample times (s from t0), ``y`` (K, n_obs) in
    the rows of ``layout`` (NaN: no reading), ``t0_ns`` (ns), ``counts`` per topic,
    ``unknown_frames``: IMU frame ids not on the layout (ignored)."""

    t_s: np.ndarray
    y: np.ndarray
    t0_ns: int
    counts: dict
    unknown_frames: tuple


def _pontoon_of(frame: str) -> int | None:
    if not frame.startswith(IMU_FRAME_PREFIX):
        return None
    try:
        return int(frame[len(IMU_FRAME_PREFIX):])
    except ValueError:
        return None


def read_sensor_bag(path: str | os.PathLike, layout, pontoon_length_m: float, *,
                    namespace: str = '/') -> SensorBag:
    """Read the sensor topics of the MCAP bag ``path`` for ``layout`` (module doc). A
    missing, truncated-to-nothing or corrupt bag, or one without any sensor message, is a
    :class:`BagError` naming the file."""
    ns = namespace.strip('/')
    names = {t: ('/' + (f'{ns}/' if ns else '') + t) for t in (TOPIC_IMU, TOPIC_GNSS)}
    want = set(names.values()) | {n.lstrip('/') for n in names.values()}
    imu, gnss, unknown = [], [], set()
    try:
        meta = read_metadata(path)
        for topic, _log, msg in read_messages(path, want):
            st = msg.header.stamp
            stamp = int(st.sec) * 1_000_000_000 + int(st.nanosec)
            if topic.lstrip('/') == names[TOPIC_IMU].lstrip('/'):
                k = _pontoon_of(str(msg.header.frame_id))
                if k is None or k not in layout.imu_pontoons:
                    unknown.add(str(msg.header.frame_id))
                    continue
                a, w = msg.linear_acceleration, msg.angular_velocity
                imu.append((stamp, k, float(a.x), float(a.z), float(w.y)))
            else:
                k = int(math.floor(float(msg.point.x) / pontoon_length_m))
                if k in layout.gnss_pontoons:
                    gnss.append((stamp, k, float(msg.point.z)))
    except BridgeTwinError as err:
        raise BagError(f'{os.fspath(path)}: {err}') from err
    except (OSError, ValueError, KeyError, AttributeError) as err:
        raise BagError(f'cannot read the sensor topics of {os.fspath(path)!r}: {err}') from err
    if not imu and not gnss:
        raise BagError(f'{os.fspath(path)!r} has no {TOPIC_IMU} or {TOPIC_GNSS} message for '
                       f'the sensors of the layout (IMU pontoons {list(layout.imu_pontoons)}, '
                       f'GNSS {list(layout.gnss_pontoons)})')
    rec = meta.get('floating_bridge_twin.sensor_bag', {})
    try:
        t0 = int(rec['t0_ns'])
    except (KeyError, ValueError):
        t0 = min(r[0] for r in imu + gnss)
    slots = []
    col = {}
    for j, k in enumerate(layout.imu_pontoons):
        col[('imu', k)] = layout.imu_slice.start + 3 * j
    for j, k in enumerate(layout.gnss_pontoons):
        col[('gnss', k)] = layout.gnss_slice.start + j
    for kind, rows, rate, width in (('imu', imu, layout.rate_hz, 3),
                                    ('gnss', gnss, layout.gnss_rate_hz, 1)):
        if not rows:
            continue
        a = np.array(rows, dtype=float)
        idx = np.rint((a[:, 0] - t0) * 1e-9 * rate).astype(np.int64)
        t = idx / rate
        slots.append((t, a, kind, width))
    t_all = np.unique(np.concatenate([s[0] for s in slots]))
    t_all = t_all[t_all >= 0]
    y = np.full((t_all.size, layout.n_obs), np.nan)
    for t, a, kind, width in slots:
        ok = t >= 0
        r = np.searchsorted(t_all, t[ok])
        c = np.array([col[(kind, int(k))] for k in a[ok, 1]])
        for w in range(width):
            y[r, c + w] = a[ok, 2 + w]
    return SensorBag(t_all, y, int(t0), {TOPIC_IMU: len(imu), TOPIC_GNSS: len(gnss)},
                     tuple(sorted(unknown)))


class SensorEvent(NamedTuple):
    """One sensor message of a bag as the node receives it: ``t_ns`` its log time (ns),
    ``topic`` (:data:`TOPIC_IMU` | :data:`TOPIC_GNSS`), ``stamp_ns`` its header stamp (ns),
    ``frame_id``, ``values``: IMU (a_x, a_y, a_z m/s^2, w_x, w_y, w_z rad/s), GNSS
    (x, y, z m)."""

    t_ns: int
    topic: str
    stamp_ns: int
    frame_id: str
    values: tuple


def read_sensor_events(path: str | os.PathLike, *, namespace: str = '/') -> list[SensorEvent]:
    """Every ``bridge/pontoon_imu`` and ``bridge/pontoon_gnss`` message of the MCAP bag
    ``path`` in log-time order, as recorded (frames and values are not checked here: the node's
    :class:`~floating_bridge_twin.runtime.sensor_fusion.SensorFusion` checks them as it
    checks live messages); [] if it has none. A missing or corrupt bag is a BagError."""
    ns = namespace.strip('/')
    names = {('/' + (f'{ns}/' if ns else '') + t): t for t in (TOPIC_IMU, TOPIC_GNSS)}
    want = set(names) | {n.lstrip('/') for n in names}
    out = []
    try:
        for topic, log_ns, msg in read_messages(path, want):
            st = msg.header.stamp
            stamp = int(st.sec) * 1_000_000_000 + int(st.nanosec)
            name = names.get(topic) or names.get('/' + topic)
            if name == TOPIC_IMU:
                a, w = msg.linear_acceleration, msg.angular_velocity
                vals = (float(a.x), float(a.y), float(a.z), float(w.x), float(w.y), float(w.z))
            else:
                p = msg.point
                vals = (float(p.x), float(p.y), float(p.z))
            out.append(SensorEvent(int(log_ns), name, stamp, str(msg.header.frame_id), vals))
    except BridgeTwinError as err:
        raise BagError(f'{os.fspath(path)}: {err}') from err
    except (OSError, ValueError, KeyError, AttributeError) as err:
        raise BagError(f'cannot read the sensor topics of {os.fspath(path)!r}: {err}') from err
    out.sort(key=lambda e: e.t_ns)
    return out
