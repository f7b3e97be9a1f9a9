"""Vehicle input bags (MCAP) to numpy arrays, input events and a vehicle tracker.

No rclpy: a bag is read through the one MCAP reading path
(:mod:`floating_bridge_twin.io.mcap_read`: one linear pass, so a file cut short by a
crash gives back everything up to its last complete chunk; a corrupt chunk is a
BagError) and the CDR payloads of the contract topics are decoded by its decoder
with the bundled definitions of the contract types.

Topic contract (see ``bags/README.md``):

- ``vehicle/speed``     std_msgs/msg/Float64, m/s
- ``vehicle/position``  geometry_msgs/msg/PointStamped, frame ``bridge``,
  ``header.stamp`` = measurement time, ``point.x`` = m along the deck
- ``vehicle/mass``      std_msgs/msg/Float64, kg (optional)

Bags store fully-qualified names (``/vehicle/speed``, as ``ros2 bag record``
does); with ``namespace='/truck1'`` the reader looks for ``/truck1/vehicle/speed``.

:class:`VehicleTracker` is the one rule the node and the offline simulator
share for turning those inputs into a vehicle state at any query time.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Iterable, Iterator, Mapping, NamedTuple, Sequence

import numpy as np

from floating_bridge_twin.core.errors import BagError, InputError
from floating_bridge_twin.io.contract import FRAME_ID as POSITION_FRAME_ID
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED, TOPIC_TYPES
from floating_bridge_twin.io.mcap_read import Decoders, McapScan
from floating_bridge_twin.io.vehicle_profiles import check_finite

__all__ = [
    'InputEvent', 'PositionSeries', 'ScalarSeries', 'VehicleEstimate',
    'VehicleInputs', 'VehicleTracker', 'TrackResult', 'read_vehicle_bag',
]

# Order used to break ties between events with the same log time.
_TOPIC_RANK = {TOPIC_MASS: 0, TOPIC_POSITION: 1, TOPIC_SPEED: 2}

_EMPTY_I8 = np.zeros(0, dtype=np.int64)
_INT64_MAX = 2**63 - 1
_EMPTY_F8 = np.zeros(0, dtype=np.float64)


def _ro(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class ScalarSeries:
    """A Float64 topic: ``t_ns`` (int64, log time = receive time, the messages
    carry no stamp) and ``value`` (float64), sorted by ``t_ns``."""

    t_ns: np.ndarray = field(default_factory=lambda: _ro(_EMPTY_I8.copy()))
    value: np.ndarray = field(default_factory=lambda: _ro(_EMPTY_F8.copy()))

    @property
    def log_t_ns(self) -> np.ndarray:
        """Same as ``t_ns`` (the log time is the only time a Float64 has)."""
        return self.t_ns

    def __len__(self) -> int:
        return int(self.t_ns.size)


@dataclass(frozen=True)
class PositionSeries:
    """``vehicle/position``: ``t_ns`` = header.stamp (int64 ns, measurement
    time), ``log_t_ns`` = receive time (int64 ns), ``x`` = m along the deck;
    sorted by ``t_ns``."""

    t_ns: np.ndarray = field(default_factory=lambda: _ro(_EMPTY_I8.copy()))
    log_t_ns: np.ndarray = field(default_factory=lambda: _ro(_EMPTY_I8.copy()))
    x: np.ndarray = field(default_factory=lambda: _ro(_EMPTY_F8.copy()))

    def __len__(self) -> int:
        return int(self.t_ns.size)


class InputEvent(NamedTuple):
    """One input as a twin receives it.

    ``t_ns`` is when it becomes available (the bag's log time); ``stamp_ns`` is
    when it was measured (``header.stamp`` for positions, equal to ``t_ns`` for
    the stamp-less Float64 topics); ``value`` is m/s, m or kg by ``topic``.
    """

    topic: str
    t_ns: int
    value: float
    stamp_ns: int


@dataclass(frozen=True)
class VehicleInputs:
    """Everything :func:`read_vehicle_bag` found (arrays read-only).

    Attributes:
        path: the file read.
        speed, position, mass: per-topic series (``mass`` may be empty).
        topics: contract name -> topic name found in the bag.
        n_out_of_order: per contract topic, messages whose sort time (log time;
            header stamp for positions) was earlier than one before them in the
            file. They were sorted, not dropped.
        n_dropped_nonfinite: per contract topic, messages dropped for a NaN/inf value.
        n_dropped_invalid: per contract topic, other dropped values (mass <= 0 kg).
        truncated: True if the file had no valid end (crash while recording)
            and was recovered up to its last complete chunk.
        metadata: MCAP metadata records, name -> {key: value}.
    """

    path: str
    speed: ScalarSeries
    position: PositionSeries
    mass: ScalarSeries
    topics: Mapping[str, str]
    n_out_of_order: Mapping[str, int]
    n_dropped_nonfinite: Mapping[str, int]
    n_dropped_invalid: Mapping[str, int]
    truncated: bool = False
    metadata: Mapping[str, Mapping[str, str]] = field(default_factory=dict)

    @property
    def start_ns(self) -> int:
        """Earliest log time of any contract message, ns."""
        return int(min(a.min() for a in self._log_arrays()))

    @property
    def end_ns(self) -> int:
        """Latest log time of any contract message, ns."""
        return int(max(a.max() for a in self._log_arrays()))

    def _log_arrays(self) -> list[np.ndarray]:
        return [a for a in (self.speed.t_ns, self.position.log_t_ns, self.mass.t_ns) if a.size]

    def iter_events(self) -> Iterator[InputEvent]:
        """Input events in log-time order (ties: mass, position, speed, then stamp)."""
        return iter(self.schedule())

    def schedule(self) -> list[InputEvent]:
        """All input events sorted by (log time, topic rank mass < position < speed, stamp)."""
        parts = []
        for topic, t, stamp, value in (
                (TOPIC_MASS, self.mass.t_ns, self.mass.t_ns, self.mass.value),
                (TOPIC_POSITION, self.position.log_t_ns, self.position.t_ns, self.position.x),
                (TOPIC_SPEED, self.speed.t_ns, self.speed.t_ns, self.speed.value)):
            parts.append((np.full(t.size, _TOPIC_RANK[topic]), t, stamp, value, topic))
        rank = np.concatenate([p[0] for p in parts])
        t = np.concatenate([p[1] for p in parts])
        stamp = np.concatenate([p[2] for p in parts])
        value = np.concatenate([p[3] for p in parts])
        names = [p[4] for p in parts for _ in range(p[1].size)]
        order = np.lexsort((stamp, rank, t))
        return [InputEvent(names[i], int(t[i]), float(value[i]), int(stamp[i])) for i in order]


# --------------------------------------------------------------------------- reading

def _full_names(name: str, namespace: str) -> set[str]:
    ns = namespace.strip('/')
    full = f'/{ns}/{name}' if ns else f'/{name}'
    return {full, full.lstrip('/')}


def _contract_schema(msg_type: str):
    """The bundled ros2msg definition of a contract type, as an MCAP schema record (the
    decoder caches by schema id, so each type gets its own)."""
    from mcap.records import Schema

    from floating_bridge_twin.io.msgdefs import MSGDEFS
    return Schema(id=1 + sorted(MSGDEFS).index(msg_type), name=msg_type, encoding='ros2msg',
                  data=MSGDEFS[msg_type].encode('utf-8'))


def _normalize_type(name: str) -> str:
    parts = name.split('/')
    if len(parts) == 2:
        return f'{parts[0]}/msg/{parts[1]}'
    return name


def _scan(path: Path) -> tuple[dict[int, object], dict[int, object], dict[int, list],
                               dict[str, dict[str, str]], bool]:
    """One pass of the shared reader: schemas, channels, Message records per channel id,
    metadata, truncated.  A skipped chunk or unreadable data is a BagError (the reader's
    policy for callers that hand data on); a cut tail is kept as ``truncated``."""
    messages: dict[int, list] = {}
    with McapScan(path) as scan:
        for _, channel, message in scan.messages():
            if message.log_time > _INT64_MAX:
                raise BagError(
                    f'{path} is corrupt: message log_time {message.log_time} ns on '
                    f'{channel.topic!r} does not fit in int64')
            messages.setdefault(channel.id, []).append(message)
        scan.status.raise_if_damaged()
    truncated = not scan.status.complete
    if truncated and not messages:
        raise BagError(
            f'{path} is truncated (no MCAP footer) and holds no complete chunk or message '
            f'to recover ({scan.status.diagnostic})')
    return scan.schemas, scan.channels, messages, scan.metadata_dict, truncated


def _resolve_path(path: str | os.PathLike) -> Path:
    p = Path(path)
    if p.is_dir():  # a rosbag2 directory bag: accept exactly one .mcap inside
        found = sorted(p.glob('*.mcap'))
        if len(found) != 1:
            raise BagError(
                f'bag directory {p} must hold exactly one .mcap file, found {len(found)}')
        return found[0]
    return p


def read_vehicle_bag(path: str | os.PathLike, *, namespace: str = '/',
                     require: Sequence[str] = (TOPIC_POSITION, TOPIC_SPEED),
                     ) -> VehicleInputs:
    """Read the vehicle topics of an MCAP bag into sorted numpy arrays.

    Args:
        path: an ``.mcap`` file (or a rosbag2 directory holding one).
        namespace: ROS namespace the contract topics live in ('/' = root).
        require: contract topics that must be present with at least one valid
            message (default position and speed; mass is optional).

    Returns:
        VehicleInputs. Out-of-order messages are sorted and counted; NaN/inf
        values (and masses <= 0 kg) are dropped and counted.

    Raises:
        BagError: missing file; not MCAP; truncated with nothing readable;
            corrupt; a required topic missing or without valid messages; a
            contract topic with the wrong message type or encoding; a position
            in a frame other than 'bridge'; undecodable payload.
    """
    for name in require:
        if name not in TOPIC_TYPES:
            raise InputError(f'require names unknown topic {name!r}; known: {sorted(TOPIC_TYPES)}')
    p = _resolve_path(path)
    schemas, channels, raw, metadata, truncated = _scan(p)

    # Contract topic -> channel ids, with type checks.
    wanted = {name: _full_names(name, namespace) for name in TOPIC_TYPES}
    chan_of: dict[str, list[int]] = {name: [] for name in TOPIC_TYPES}
    found_topic: dict[str, str] = {}
    for cid, ch in sorted(channels.items()):
        for name, candidates in wanted.items():
            if ch.topic not in candidates:
                continue
            schema = schemas.get(ch.schema_id)
            got = _normalize_type(schema.name) if schema is not None else '(no schema)'
            if got != TOPIC_TYPES[name]:
                raise BagError(
                    f'{p}: topic {ch.topic!r} has message type {got!r}, expected '
                    f'{TOPIC_TYPES[name]!r}')
            if ch.message_encoding != 'cdr':
                raise BagError(
                    f'{p}: topic {ch.topic!r} has message encoding {ch.message_encoding!r}, '
                    f'expected \'cdr\'')
            chan_of[name].append(cid)
            found_topic[name] = ch.topic
    missing = [n for n in require if not chan_of[n]]
    if missing:
        present = sorted({ch.topic for ch in channels.values()})
        raise BagError(
            f'{p}: missing required topic(s) {", ".join(missing)} (namespace {namespace!r}); '
            f'topics in the bag: {present or "none"}')

    decoders = Decoders(p)
    out_of_order, nonfinite, invalid = {}, {}, {}
    series = {}
    for name in TOPIC_TYPES:
        recs = [(channels[cid], r) for cid in chan_of[name] for r in raw.get(cid, [])]
        # Several channels may carry one topic: disorder is counted per channel.
        log = np.array([r.log_time for _, r in recs], dtype=np.int64)
        values = np.empty(len(recs))
        stamps = np.empty(len(recs), dtype=np.int64)
        schema = _contract_schema(TOPIC_TYPES[name])
        for i, (channel, r) in enumerate(recs):
            msg = decoders.decode(schema, channel, r)
            if name == TOPIC_POSITION:
                if msg.header.frame_id != POSITION_FRAME_ID:
                    raise BagError(
                        f'{p}: message {i} on {found_topic[name]!r} has header.frame_id '
                        f'{msg.header.frame_id!r}, expected {POSITION_FRAME_ID!r}')
                stamps[i] = int(msg.header.stamp.sec) * 1_000_000_000 + int(
                    msg.header.stamp.nanosec)
                values[i] = msg.point.x
            else:
                stamps[i] = r.log_time
                values[i] = msg.data
        key = stamps
        disorder = 0
        start = 0
        for cid in chan_of[name]:
            n = len(raw.get(cid, []))
            k = key[start:start + n]
            if n > 1:
                disorder += int(np.count_nonzero(k[1:] < np.maximum.accumulate(k)[:-1]))
            start += n
        out_of_order[name] = disorder
        finite = np.isfinite(values)
        nonfinite[name] = int(np.count_nonzero(~finite))
        keep = finite
        if name == TOPIC_MASS:
            bad = finite & (values <= 0.0)
            invalid[name] = int(np.count_nonzero(bad))
            keep = finite & ~bad
        else:
            invalid[name] = 0
        order = np.argsort(key[keep], kind='stable')
        series[name] = (stamps[keep][order], log[keep][order], values[keep][order])
        if name in require and not np.any(keep):
            raise BagError(
                f'{p}: topic {found_topic[name]!r} has {len(recs)} message(s) but none '
                f'with a finite value')

    st, _, sv = series[TOPIC_SPEED]
    pt, pl, px = series[TOPIC_POSITION]
    mt, _, mv = series[TOPIC_MASS]
    return VehicleInputs(
        path=str(p),
        speed=ScalarSeries(_ro(st), _ro(sv)),
        position=PositionSeries(_ro(pt), _ro(pl), _ro(px)),
        mass=ScalarSeries(_ro(mt), _ro(mv)),
        topics=MappingProxyType(found_topic),
        n_out_of_order=MappingProxyType(out_of_order),
        n_dropped_nonfinite=MappingProxyType(nonfinite),
        n_dropped_invalid=MappingProxyType(invalid),
        truncated=truncated,
        metadata=MappingProxyType(metadata),
    )


# --------------------------------------------------------------------------- tracker

class VehicleEstimate(NamedTuple):
    """Tracker output at one query time.

    ``x_m`` is NaN until the first position fix; ``fix_age_s`` is the time
    since the last fix's stamp (NaN if none).
    """

    t_ns: int
    x_m: float
    speed_m_s: float
    mass_kg: float
    has_position: bool
    fix_age_s: float


class TrackResult(NamedTuple):
    """Arrays from :meth:`VehicleTracker.run`, one entry per query time."""

    t_ns: np.ndarray
    x_m: np.ndarray
    speed_m_s: np.ndarray
    mass_kg: np.ndarray
    has_position: np.ndarray


def _check_ns(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f'{name} must be an integer time in ns, got {value!r}')
    return int(value)


class VehicleTracker:
    """Vehicle position / speed / mass at any time from speed, position and mass inputs.

    The rule (deterministic, no filtering):

    - State: an anchor (time ``t_a``, position ``x_a``), the last speed ``v``
      and the last mass ``m``. Estimate at time t: ``x = x_a + v * (t - t_a)``
      (dead reckoning with the last speed, linear in t both ways), speed ``v``,
      mass ``m``.
    - Speed update at time ``t`` (its log time): the anchor is first advanced
      to ``t`` with the old speed (position stays continuous), then ``v`` is
      replaced. If ``t`` is before the anchor (the anchor is a fix stamped later
      than this speed), only ``v`` is replaced.
    - Position fix with stamp ``s``: snap, ``(t_a, x_a) = (s, x)``. A fix
      stamped earlier than the last accepted fix is ignored (``n_stale_fixes``).
    - Mass update: ``m`` is replaced; until the first one, ``default_mass_kg``.
    - Before any speed: ``initial_speed_m_s`` (0). Before any fix: x is NaN
      and ``has_position`` False (speed updates before it only set ``v``).

    Non-finite inputs raise InputError (the bag reader already drops them).
    """

    def __init__(self, *, default_mass_kg: float, initial_speed_m_s: float = 0.0) -> None:
        m = check_finite('default_mass_kg', default_mass_kg, 'kg')
        if m <= 0.0:
            raise InputError(f'default_mass_kg must be > 0 kg, got {default_mass_kg!r}')
        self.default_mass_kg = m
        self._v = check_finite('initial_speed_m_s', initial_speed_m_s, 'm/s')
        self._m = m
        self._x_a: float | None = None
        self._t_a: int | None = None
        self._last_fix_ns: int | None = None
        self.n_stale_fixes = 0
        self.n_events = 0

    # -- updates
    def update_speed(self, t_ns: int, speed_m_s: float) -> None:
        """New speed (m/s) received at ``t_ns``."""
        t = _check_ns('t_ns', t_ns)
        v = check_finite('speed_m_s', speed_m_s, 'm/s')
        if self._x_a is not None and self._t_a is not None and t > self._t_a:
            self._x_a += self._v * (t - self._t_a) * 1e-9
            self._t_a = t
        self._v = v
        self.n_events += 1

    def update_position(self, stamp_ns: int, x_m: float) -> None:
        """Position fix ``x_m`` (m along the deck) measured at ``stamp_ns``."""
        s = _check_ns('stamp_ns', stamp_ns)
        x = check_finite('x_m', x_m, 'm')
        self.n_events += 1
        if self._last_fix_ns is not None and s < self._last_fix_ns:
            self.n_stale_fixes += 1
            return
        self._x_a, self._t_a, self._last_fix_ns = x, s, s

    def update_mass(self, t_ns: int, mass_kg: float) -> None:
        """New vehicle mass (kg, > 0) received at ``t_ns``."""
        _check_ns('t_ns', t_ns)
        m = check_finite('mass_kg', mass_kg, 'kg')
        if m <= 0.0:
            raise InputError(f'mass_kg must be > 0 kg, got {mass_kg!r}')
        self._m = m
        self.n_events += 1

    def update(self, event: InputEvent) -> None:
        """Apply one :class:`InputEvent` (dispatch on its topic)."""
        if event.topic == TOPIC_SPEED:
            self.update_speed(event.t_ns, event.value)
        elif event.topic == TOPIC_POSITION:
            self.update_position(event.stamp_ns, event.value)
        elif event.topic == TOPIC_MASS:
            self.update_mass(event.t_ns, event.value)
        else:
            raise InputError(f'event topic {event.topic!r} is not one of '
                             f'{[TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS]}')

    # -- queries
    def estimate(self, t_ns: int) -> VehicleEstimate:
        """State at ``t_ns`` from the inputs applied so far (does not change state)."""
        t = _check_ns('t_ns', t_ns)
        if self._x_a is None or self._t_a is None:
            x, has = math.nan, False
        else:
            x, has = self._x_a + self._v * (t - self._t_a) * 1e-9, True
        age = math.nan if self._last_fix_ns is None else (t - self._last_fix_ns) * 1e-9
        return VehicleEstimate(t, x, self._v, self._m, has, age)

    def run(self, events: Iterable[InputEvent], query_t_ns) -> TrackResult:
        """Replay ``events`` (sorted by ``t_ns``) against non-decreasing query times.

        Before answering query q, every event with ``t_ns <= q`` is applied.
        """
        q = np.asarray(query_t_ns, dtype=np.int64)
        if q.ndim != 1:
            raise InputError(f'query_t_ns must be 1-D (ns), got shape {q.shape}')
        if q.size > 1 and np.any(np.diff(q) < 0):
            raise InputError('query_t_ns must be non-decreasing (ns)')
        it = iter(events)
        pending = next(it, None)
        last_t = None
        x = np.empty(q.size)
        v = np.empty(q.size)
        m = np.empty(q.size)
        has = np.zeros(q.size, dtype=bool)
        for i, qt in enumerate(q.tolist()):
            while pending is not None and pending.t_ns <= qt:
                if last_t is not None and pending.t_ns < last_t:
                    raise InputError(
                        f'events must be sorted by t_ns: {pending.t_ns} ns after {last_t} ns')
                last_t = pending.t_ns
                self.update(pending)
                pending = next(it, None)
            e = self.estimate(qt)
            x[i], v[i], m[i], has[i] = e.x_m, e.speed_m_s, e.mass_kg, e.has_position
        return TrackResult(q, x, v, m, has)
