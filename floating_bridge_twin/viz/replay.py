"""Offline replay of a twin recording (MCAP) into rerun, on the recording's own time line.

:func:`replay` reads a recording written by the ``twin`` node (see
:mod:`floating_bridge_twin.io.recording`) message by message and logs it to a
:class:`rerun.RecordingStream` (never the global one):

``bridge/pontoons``
    one box per pontoon per ``bridge/pontoon_poses`` frame: centre = the recorded
    centroid moved to the hull-box centre (``R(theta) (0, 0, D/2 - centroid_height)``,
    zero for the default model), rotation = the recorded quaternion; sizes static.
``bridge/hinges``
    the N-1 hinge points per frame; a hinge at its stop (``|theta_k - theta_k-1|``
    within ``STOP_TOLERANCE_RAD`` of the hinge play) is red and larger.
``bridge/water``, ``bridge/vehicle``, ``bridge/hill``
    the still-water surface z = 0 (static); the vehicle as a box on the deck at each
    ``vehicle/position`` (height and tilt from the latest poses); an arrow pointing
    at the accumulation hill (``accumulation_x_m`` of ``bridge/wave_warning``, when
    ``accumulation_m >= HILL_MIN_M``), labelled with its height, coloured by the
    warning level.
``timeseries/...``
    node displacements (m, one entity, one series per node; the ``nodes`` chosen are
    visible, the others one click away in the legend), vehicle speed (m/s), position
    (m), mass (t), accumulation height (m), deck grade (%), hinges at stops, warning
    level (0 OK, 1 WARN, 2 ERROR) and advised speed (m/s).
``log/warnings``, ``log/health``
    a text line at every change of the wave-warning level and of the health status.

Two time lines: ``time`` (the MCAP log time, an absolute timestamp) and ``t``
(seconds since the first message with a non-zero log time).  Dense data are sent
with ``send_columns`` in batches of ``batch_frames`` frames, so memory stays
bounded whatever the file's length.  Reading problems are
:class:`~floating_bridge_twin.core.errors.BagError`; a truncated file (killed writer)
replays up to its last complete chunk, a corrupt one up to the damage (the
summary says so).

No rclpy import: decoding is mcap_ros2's (through ``recording.read_messages``).
"""

from __future__ import annotations

import ast
import math
import os
import sys
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from floating_bridge_twin.core.errors import BagError, BridgeTwinError, InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.io.mcap_read import read_messages, read_metadata

__all__ = ['APP_ID', 'DEFAULT_NODES', 'STOP_TOLERANCE_RAD', 'ReplaySummary', 'blueprint',
           'box_centers', 'deck_points', 'hinge_points', 'model_from_metadata', 'replay',
           'replay_to_stream', 'theta_from_quaternions']

APP_ID = 'floating_bridge_twin'
#: Nodes whose displacement series are visible by default (the source's nodes 3 and 6).
DEFAULT_NODES = (3, 6)
#: A hinge counts as at its stop when |relative angle| >= hinge_play - this (rad).
STOP_TOLERANCE_RAD = 1.0e-6
#: Smallest accumulation marked by the hill arrow (m).
HILL_MIN_M = 0.01
#: Vehicle box (m): length (at least the footprint), width, height.
VEHICLE_SIZE_M = (4.0, 2.5, 2.0)
_LEVEL_COLORS = {0: (90, 180, 90), 1: (240, 180, 20), 2: (230, 40, 25)}
_LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
_LEVEL_TEXT = {0: rr.TextLogLevel.INFO, 1: rr.TextLogLevel.WARN, 2: rr.TextLogLevel.ERROR,
               3: rr.TextLogLevel.WARN}
# Topic suffixes (recorded names are absolute and may carry a namespace).
_POSES, _DISP, _WARN, _ADV, _DIAG = ('bridge/pontoon_poses', 'bridge/node_displacements',
                                     'bridge/wave_warning', 'bridge/advised_speed',
                                     'diagnostics')
_SPEED, _POS, _MASS = 'vehicle/speed', 'vehicle/position', 'vehicle/mass'
_MARKERS = 'bridge/markers'


# ============================================================================ geometry
def theta_from_quaternions(quat_xyzw: np.ndarray) -> np.ndarray:
    """Pitch about +y (rad) of quaternions ``(..., 4)`` x, y, z, w of pure y rotations."""
    q = np.asarray(quat_xyzw, dtype=float)
    return 2.0 * np.arctan2(q[..., 1], q[..., 3])


def _rot_y(theta: np.ndarray, a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """``Ry(theta) (a, 0, b)`` for arrays of angles, shape (..., 3)."""
    c, s = np.cos(theta), np.sin(theta)
    a, b = np.broadcast_arrays(np.asarray(a, float), np.asarray(b, float), c)[:2]
    return np.stack([c * a + s * b, np.zeros_like(c * a), -s * a + c * b], axis=-1)


def box_centers(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    """Hull-box centres (..., N, 3) m from centroid positions (..., N, 3) and pitch (..., N)."""
    dz = 0.5 * model.pontoon_depth - model.centroid_height
    return np.asarray(centroids_m, float) + _rot_y(theta_rad, 0.0, dz)


def _left_ends(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray) -> np.ndarray:
    g = model.centroid_in_pontoon
    return np.asarray(centroids_m, float) - _rot_y(theta_rad, g[0], g[2])


def hinge_points(model: BridgeModel, centroids_m: np.ndarray, theta_rad: np.ndarray
                 ) -> np.ndarray:
    """Node positions (N+1, 3) m on the hinge line: node j is pontoon j+1's left hinge,
    node N the last pontoon's right end (from one frame's centroids (N, 3), pitch (N,))."""
    left = _left_ends(model, centroids_m, theta_rad)
    right = left[-1] + _rot_y(theta_rad[-1], model.pontoon_length, 0.0)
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
    return left[k] + _rot_y(th, s, model.deck_z_in_pontoon), th


def poses_from_node_heights(model: BridgeModel, z_nodes_m: np.ndarray
                            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pose frames of the rigid chain through node heights (K, N+1) m (hinge line): the
    centroids (K, N, 3) m, quaternions (K, N, 4) and pitches (K, N) rad, with
    ``sin theta_k = -(z_k - z_k-1) / l`` and node 0 at x = 0 (physics.md section 2)."""
    z = np.atleast_2d(np.asarray(z_nodes_m, float))
    l = model.pontoon_length
    th = -np.arcsin(np.clip(np.diff(z, axis=-1) / l, -1.0, 1.0))
    x_left = np.concatenate([np.zeros(th.shape[:-1] + (1,)),
                             np.cumsum(l * np.cos(th), axis=-1)[..., :-1]], axis=-1)
    left = np.stack([x_left, np.zeros_like(x_left), z[..., :-1]], axis=-1)
    g = model.centroid_in_pontoon
    pos = left + _rot_y(th, g[0], g[2])
    h = 0.5 * th
    quat = np.stack([np.zeros_like(h), np.sin(h), np.zeros_like(h), np.cos(h)], axis=-1)
    return pos, quat, th


def stops_from_theta(model: BridgeModel, theta_rad: np.ndarray) -> np.ndarray:
    """(..., N-1) bool: hinge j (1..N-1) at its stop, from pontoon pitches (..., N)."""
    rel = np.diff(np.asarray(theta_rad, float), axis=-1)
    if model.hinge_play is None:
        return np.zeros(rel.shape, dtype=bool)
    return np.abs(rel) >= model.hinge_play - STOP_TOLERANCE_RAD


# ============================================================================ metadata
def _literal(text: str) -> Any:
    try:
        return ast.literal_eval(text)
    except (ValueError, SyntaxError):
        return text


def model_from_metadata(meta: dict[str, dict[str, str]]) -> BridgeModel | None:
    """The BridgeModel stored by the twin (``floating_bridge_twin.core.model`` metadata record,
    keys ``section.key``), or None when the recording has none."""
    rec = meta.get('floating_bridge_twin.model')
    if not rec:
        return None
    nested: dict[str, dict[str, Any]] = {}
    for key, value in rec.items():
        section, _, name = key.partition('.')
        nested.setdefault(section, {})[name] = _literal(value)
    try:
        return BridgeModel.from_dict(nested, source='recording metadata floating_bridge_twin.core.model')
    except (BridgeTwinError, TypeError, ValueError) as err:
        raise BagError(f'the model stored in the recording is invalid: {err}') from err


# ============================================================================ blueprint
def blueprint(nodes: Sequence[int] = DEFAULT_NODES) -> rrb.Blueprint:
    """Default layout: the 3-D bridge and the text log on the left; node displacements,
    vehicle speed and position, accumulation and warning level on the right."""
    names = ', '.join(str(j) for j in nodes)
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(origin='bridge', name='Bridge (m)'),
                rrb.TextLogView(origin='log', name='Warnings and health'),
                row_shares=[3, 1]),
            rrb.Vertical(
                rrb.TimeSeriesView(origin='timeseries/node_displacement',
                                   name=f'Node displacement (m), nodes {names}'),
                rrb.TimeSeriesView(origin='timeseries/vehicle/speed', name='Vehicle speed (m/s)'),
                rrb.TimeSeriesView(origin='timeseries/vehicle/position',
                                   name='Vehicle position (m)'),
                rrb.TimeSeriesView(origin='timeseries/accumulation',
                                   name='Accumulation ahead (m)'),
                rrb.TimeSeriesView(origin='timeseries/warning',
                                   name='Warning level (0 OK, 1 WARN, 2 ERROR)')),
            column_shares=[3, 2]),
        rrb.TimePanel(timeline='t'),
        collapse_panels=False)


# ============================================================================ buffers
class _Columns:
    """Rows of one entity buffered for ``send_columns`` (times in ns, values per row)."""

    def __init__(self, rec: rr.RecordingStream, entity: str, t0_ns: int,
                 make: Callable[[list[Any]], Any], lengths: int | None = None) -> None:
        self.rec, self.entity, self.t0_ns, self.make = rec, entity, t0_ns, make
        self.lengths = lengths          # instances per row (None: 1, scalars)
        self.times: list[int] = []
        self.rows: list[Any] = []
        self.sent = 0

    def add(self, t_ns: int, row: Any) -> None:
        self.times.append(t_ns)
        self.rows.append(row)

    def flush(self) -> None:
        if not self.times:
            return
        t = np.asarray(self.times, dtype=np.int64)
        cols = self.make(self.rows)
        if self.lengths is not None:
            cols = cols.partition(np.full(len(t), self.lengths))
        self.rec.send_columns(
            self.entity,
            indexes=[rr.TimeColumn('time', timestamp=t.astype('datetime64[ns]')),
                     rr.TimeColumn('t', duration=(t - self.t0_ns).astype('timedelta64[ns]'))],
            columns=cols)
        self.sent += len(t)
        self.times, self.rows = [], []


def _scalars(rows: list[Any]):
    return rr.Scalars.columns(scalars=np.asarray(rows, dtype=float))


def _values(status) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _float(d: dict[str, str], key: str) -> float:
    try:
        return float(d.get(key, 'nan'))
    except ValueError:
        return math.nan


# ============================================================================ summary
@dataclass
class ReplaySummary:
    """What :func:`replay_to_stream` logged."""

    path: Path
    messages: int = 0                       #: messages read (after the time window)
    frames: int = 0                         #: pontoon-pose frames logged
    counts: dict[str, int] = field(default_factory=dict)   #: messages logged per topic
    t0_ns: int | None = None                #: log time of t = 0 on the ``t`` time line
    first_s: float | None = None            #: first / last logged time, s on ``t``
    last_s: float | None = None
    complete: bool = True                   #: the file was a finished MCAP
    error: str | None = None                #: why reading stopped early (corrupt data)
    skipped_before_clock: int = 0           #: messages with log time 0 (before /clock)
    warnings: int = 0                       #: warning-level changes logged
    model_from_recording: bool = True       #: False: model defaults (no metadata)
    geometry: str | None = None             #: where the bridge came from, if not the file

    def describe(self) -> str:
        span = ('' if self.first_s is None else
                f', t = {self.first_s:.2f} .. {self.last_s:.2f} s')
        state = '' if self.complete else ' (truncated file: replayed up to its last chunk)'
        if self.frames == 0:
            note = ('; no bridge/pontoon_poses (a vehicle bag?): only the vehicle series; run '
                    'it through the twin (input_bag, record_path) to see the bridge')
        elif self.geometry:
            note = f'; {self.geometry}'
        elif not self.model_from_recording:
            note = '; no model in the recording: default geometry'
        else:
            note = ''
        return f'{self.messages} messages, {self.frames} pose frames{span}{state}{note}'


# ============================================================================ replay
class _Progress:
    """A one-line progress bar on a text stream (updates at most 4 times a second)."""

    def __init__(self, total_s: float | None, stream=None) -> None:
        self.total_s, self.stream = total_s, stream or sys.stderr
        self._last = 0.0
        self._t0 = time.perf_counter()

    def update(self, t_s: float, messages: int, final: bool = False) -> None:
        now = time.perf_counter()
        if not final and now - self._last < 0.25:
            return
        self._last = now
        rate = messages / max(now - self._t0, 1e-9)
        if self.total_s and self.total_s > 0:
            f = min(max(t_s / self.total_s, 0.0), 1.0)
            bar = '#' * int(30 * f) + '-' * (30 - int(30 * f))
            text = f'replay [{bar}] {100 * f:5.1f} % t = {t_s:8.1f} s'
        else:
            text = f'replay t = {t_s:8.1f} s'
        self.stream.write(f'\r{text}, {messages} messages, {rate:,.0f} msg/s')
        if final:
            self.stream.write('\n')
        self.stream.flush()


def _summary_info(path: Path) -> tuple[list[str] | None, int | None, bool]:
    """(topics, last log time ns, finished) from the MCAP summary, if readable."""
    from mcap.reader import make_reader
    try:
        with open(path, 'rb') as f:
            f.seek(-8, os.SEEK_END)
            if f.read(8) != b'\x89MCAP0\r\n':
                return None, None, False
            f.seek(0)
            summary = make_reader(f).get_summary()
    except Exception:       # noqa: BLE001 - any unreadable summary: stream instead
        return None, None, False
    if summary is None:
        return None, None, False
    topics = sorted({c.topic for c in summary.channels.values()})
    end = summary.statistics.message_end_time if summary.statistics else None
    return topics, end, True


def _check_window(start_s: float | None, end_s: float | None) -> None:
    for name, v in (('start', start_s), ('end', end_s)):
        if v is not None and not math.isfinite(v):
            raise InputError(f'--{name} must be a finite number of seconds, got {v!r}')
    if start_s is not None and end_s is not None and not end_s > start_s:
        raise InputError(f'--end ({end_s:g} s) must be after --start ({start_s:g} s)')


def replay_to_stream(path: str | os.PathLike[str], rec: rr.RecordingStream, *,
                     nodes: Sequence[int] = DEFAULT_NODES, start_s: float | None = None,
                     end_s: float | None = None, batch_frames: int = 500,
                     progress: bool = False, progress_stream=None,
                     config: str | os.PathLike[str] | None = None) -> ReplaySummary:
    """Log the recording at ``path`` into ``rec`` (already connected to its sink).

    ``path`` is a twin recording (MCAP) or a ``simulate --csv`` history (see
    :func:`_replay_csv`; its bridge comes from ``config``, default the bundled
    ``reference_50t.yaml``).

    :param nodes: node indices (0..N) whose displacement series are visible by default.
    :param start_s, end_s: time window, s on the ``t`` time line (since the first message).
    :param batch_frames: pose frames per ``send_columns`` batch (bounds memory).
    :raises BagError: missing / non-MCAP / unreadable file, or nothing readable at all.
    :raises InputError: bad window or node indices.
    """
    _check_window(start_s, end_s)
    if isinstance(batch_frames, bool) or not isinstance(batch_frames, int) or batch_frames < 1:
        raise InputError(f'batch_frames must be a positive int, got {batch_frames!r}')
    p = Path(path)
    if _is_csv(p):
        return _replay_csv(p, rec, nodes, start_s, end_s, batch_frames, config,
                           progress, progress_stream)
    meta = read_metadata(p)                  # BagError for a missing / non-MCAP file
    model = model_from_metadata(meta)
    summary = ReplaySummary(path=p, model_from_recording=model is not None)
    topics, end_ns, finished = _summary_info(p)
    summary.complete = finished
    wanted = None if topics is None else [t for t in topics if not t.endswith(_MARKERS)]
    state = _State(rec, model, nodes, batch_frames, summary)
    bar = None
    t0 = None
    try:
        for topic, log_ns, msg in read_messages(p, topics=wanted):
            if log_ns == 0:
                summary.skipped_before_clock += 1
                continue
            if t0 is None:
                t0 = log_ns
                summary.t0_ns = t0
                state.start(t0)
                if progress:
                    total = None if end_ns is None else (end_ns - t0) * 1e-9
                    if end_s is not None:
                        total = end_s if total is None else min(total, end_s)
                    bar = _Progress(total, progress_stream)
            t_s = (log_ns - t0) * 1e-9
            if start_s is not None and t_s < start_s:
                continue
            if end_s is not None and t_s > end_s:
                if finished:
                    break               # log-time order: nothing later is wanted
                continue
            state.handle(topic, log_ns, msg)
            summary.messages += 1
            summary.counts[topic] = summary.counts.get(topic, 0) + 1
            summary.first_s = t_s if summary.first_s is None else min(summary.first_s, t_s)
            summary.last_s = t_s if summary.last_s is None else max(summary.last_s, t_s)
            if bar is not None:
                bar.update(t_s, summary.messages)
    except BagError as err:
        if summary.messages == 0:
            raise
        summary.error = str(err)
    finally:
        state.flush()
        if bar is not None:
            bar.update(summary.last_s or 0.0, summary.messages, final=True)
    if summary.messages == 0 and summary.error is None:
        raise BagError(f'{str(p)!r} holds no replayable message'
                       + ('' if start_s is None and end_s is None else
                          ' in the window --start/--end'))
    return summary


def _is_csv(p: Path) -> bool:
    try:
        with p.open('rb') as f:
            head = f.read(12)
    except OSError:
        return False                 # read_metadata gives the clear error
    return head.startswith(b't,vehicle_x')


#: Frame rate of a CSV history in the replay (simulate writes every 1 ms step), Hz.
CSV_FRAME_HZ = 100.0


def _replay_csv(p: Path, rec: rr.RecordingStream, nodes: Sequence[int],
                start_s: float | None, end_s: float | None, batch_frames: int, config,
                progress: bool, progress_stream) -> ReplaySummary:
    """A ``simulate --csv`` history (t s, vehicle_x m, node_0..node_N m), streamed row by
    row and thinned to ``CSV_FRAME_HZ``: pontoon poses rebuilt from the node heights
    (:func:`poses_from_node_heights`, nodes at the unloaded equilibrium height plus their
    displacement), the vehicle, node series, and the largest uplift within 30 m ahead of
    the vehicle as the hill and accumulation series (no warning level: the CSV has none).
    The ``time`` time line counts from 0 (the CSV has no absolute time)."""
    import csv

    from floating_bridge_twin.core.config import config_dir
    from floating_bridge_twin.core.state import equilibrium_node_height
    model = BridgeModel.from_yaml(config if config is not None
                                  else config_dir() / 'reference_50t.yaml')
    summary = ReplaySummary(path=p, model_from_recording=False, t0_ns=0,
                            geometry=f'bridge of {config or "reference_50t.yaml"}')
    state = _State(rec, model, nodes, batch_frames, summary)
    state.start(0)
    z_eq = equilibrium_node_height(model)
    nx = np.arange(model.pontoons + 1) * model.pontoon_length
    period = 1.0 / CSV_FRAME_HZ
    next_t = -math.inf
    bar = _Progress(None, progress_stream) if progress else None
    try:
        with p.open(newline='') as f:
            reader = csv.reader(f)
            header = next(reader)
            if len(header) != model.pontoons + 3:
                raise InputError(f'{str(p)!r} has {len(header) - 2} nodes but the bridge of '
                                 f'{config or "reference_50t.yaml"} has {model.pontoons + 1}; '
                                 'pass the scenario of the run (--config)')
            for line, row in enumerate(reader, start=2):
                try:
                    t_s = float(row[0]) if row else math.nan
                    if t_s < next_t - 1e-9 or (start_s is not None and t_s < start_s):
                        continue                                  # thinned out
                    vals = np.array(row, dtype=float)
                except (ValueError, IndexError) as err:
                    raise InputError(f'{str(p)!r} line {line}: not numbers: {err}') from err
                if vals.shape != (len(header),):
                    raise InputError(f'{str(p)!r} line {line}: {vals.size} values, expected '
                                     f'{len(header)}')
                x_v, disp = vals[1], vals[2:]
                if end_s is not None and t_s > end_s:
                    break
                next_t = t_s + period
                t_ns = int(round(t_s * 1e9))
                pos, quat, th = poses_from_node_heights(model, z_eq + disp)
                state.frame(t_ns, pos[0], quat[0], th[0])
                state.cols['disp'].add(t_ns, disp)
                state._vehicle(t_ns, float(x_v))
                ahead = (nx > x_v + 0.5 * model.vehicle_footprint) & (nx <= x_v + 30.0)
                state._at(t_ns)
                if 0.0 <= x_v <= model.bridge_length and ahead.any():
                    j = int(np.argmax(np.where(ahead, disp, -np.inf)))
                    acc = max(float(disp[j]), 0.0)
                    state._series('timeseries/accumulation/height', t_ns, acc)
                    state.hill(acc, float(nx[j]), float(nx[j] - x_v), None)
                else:
                    state.hill(math.nan, math.nan, math.nan, None)
                summary.messages += 1
                summary.first_s = t_s if summary.first_s is None else summary.first_s
                summary.last_s = t_s
                if bar is not None:
                    bar.update(t_s, summary.messages)
    except StopIteration as err:
        raise InputError(f'{str(p)!r} is empty') from err
    except OSError as err:
        raise BagError(f'cannot read {str(p)!r}: {err}') from err
    finally:
        state.flush()
        if bar is not None:
            bar.update(summary.last_s or 0.0, summary.messages, final=True)
    if summary.frames == 0:
        raise InputError(f'{str(p)!r} holds no row' + ('' if start_s is None and end_s is None
                                                        else ' in the window --start/--end'))
    return summary


class _State:
    """Per-replay state: the model, the latest poses, and the column buffers."""

    def __init__(self, rec: rr.RecordingStream, model: BridgeModel | None,
                 nodes: Sequence[int], batch_frames: int, summary: ReplaySummary) -> None:
        self.rec, self.model, self.nodes = rec, model, tuple(nodes)
        self.batch, self.summary = batch_frames, summary
        for j in self.nodes:
            if isinstance(j, bool) or not isinstance(j, (int, np.integer)) or j < 0:
                raise InputError(f'nodes must be node indices >= 0, got {j!r}')
        self.cols: dict[str, _Columns] = {}
        self.centroids = self.theta = None
        self.level = None
        self.health = None
        self.n = None

    # ---------------------------------------------------------------- setup
    def start(self, t0_ns: int) -> None:
        self.t0 = t0_ns
        self.rec.set_log_time_enabled(False)        # only the recording's own time lines
        self.rec.set_time('time', timestamp=np.datetime64(t0_ns, 'ns'))
        self.rec.set_time('t', duration=0.0)

    def _static_bridge(self, n: int) -> None:
        """Static parts, once the pontoon count is known (from the model or the poses)."""
        if self.model is None:
            self.model = BridgeModel(pontoons=n)
        elif self.model.pontoons != n:
            raise BagError(f'the recording has {n} pontoon poses per frame but its model '
                           f'has {self.model.pontoons} pontoons')
        m, rec = self.model, self.rec
        self.n = n
        L = m.bridge_length
        half = [0.5 * m.pontoon_length, 0.5 * m.pontoon_width, 0.5 * m.pontoon_depth]
        rec.log('bridge/pontoons', rr.Boxes3D.from_fields(
            half_sizes=[half] * n, colors=[(150, 150, 165)] * n,
            fill_mode=rr.components.FillMode.Solid), static=True)
        rec.log('bridge/water', rr.Boxes3D(
            centers=[(0.5 * L, 0.0, -0.005)], half_sizes=[(0.65 * L, 2.0 * m.pontoon_width, 0.005)],
            colors=[(40, 110, 200, 90)], fill_mode=rr.components.FillMode.Solid,
            labels=['water surface z = 0']), static=True)
        vs = VEHICLE_SIZE_M
        rec.log('bridge/vehicle', rr.Boxes3D.from_fields(
            half_sizes=[(0.5 * max(m.vehicle_footprint, vs[0]), 0.5 * vs[1], 0.5 * vs[2])],
            colors=[(40, 170, 60)], fill_mode=rr.components.FillMode.Solid), static=True)
        names = [f'node {j}' for j in range(n + 1)]
        visible = [j in self.nodes for j in range(n + 1)]
        bad = [j for j in self.nodes if j > n]
        if bad:
            raise InputError(f'nodes {bad} do not exist: the bridge has nodes 0..{n}')
        rec.log('timeseries/node_displacement',
                rr.SeriesLines(names=names, visible_series=visible), static=True)
        for entity, name in (('timeseries/vehicle/speed', 'speed (m/s)'),
                             ('timeseries/vehicle/position', 'x along the deck (m)'),
                             ('timeseries/vehicle/mass', 'mass (t)'),
                             ('timeseries/accumulation/height', 'accumulation ahead (m)'),
                             ('timeseries/accumulation/deck_grade', 'deck grade (%)'),
                             ('timeseries/warning/level', 'level'),
                             ('timeseries/warning/hinges_at_stops', 'hinges at stops'),
                             ('timeseries/advised_speed', 'advised speed (m/s)')):
            rec.log(entity, rr.SeriesLines(names=[name]), static=True)
        t0 = self.t0
        self.cols['poses'] = _Columns(rec, 'bridge/pontoons', t0, self._boxes, n)
        self.cols['hinges'] = _Columns(rec, 'bridge/hinges', t0, self._points, n - 1)
        self.cols['disp'] = _Columns(rec, 'timeseries/node_displacement', t0,
                                     lambda rows: rr.Scalars.columns(
                                         scalars=np.concatenate(rows)), n + 1)

    @staticmethod
    def _boxes(rows):
        c = np.concatenate([r[0] for r in rows])
        q = np.concatenate([r[1] for r in rows])
        return rr.Boxes3D.columns(centers=c, quaternions=q)

    @staticmethod
    def _points(rows):
        pos = np.concatenate([r[0] for r in rows])
        stop = np.concatenate([r[1] for r in rows])
        colors = np.where(stop[:, None], np.array([[230, 30, 30]]), np.array([[60, 60, 60]]))
        return rr.Points3D.columns(positions=pos, colors=colors.astype(np.uint8),
                                   radii=np.where(stop, 0.45, 0.15).astype(np.float32))

    def _series(self, entity: str, t_ns: int, value: float) -> None:
        col = self.cols.get(entity)
        if col is None:
            col = self.cols[entity] = _Columns(self.rec, entity, self.t0, _scalars)
        col.add(t_ns, value)
        if len(col.times) >= self.batch * 10:
            col.flush()

    def _at(self, t_ns: int) -> None:
        self.rec.set_time('time', timestamp=np.datetime64(t_ns, 'ns'))
        self.rec.set_time('t', duration=np.timedelta64(t_ns - self.t0, 'ns'))

    # ---------------------------------------------------------------- messages
    def handle(self, topic: str, t_ns: int, msg: Any) -> None:
        if topic.endswith(_POSES):
            self._poses(t_ns, msg)
        elif topic.endswith(_DISP):
            if self.n is not None:
                d = np.asarray(msg.data, dtype=float)
                if d.size != self.n + 1:
                    raise BagError(f'{topic}: {d.size} node displacements, expected '
                                   f'{self.n + 1} (N + 1 for {self.n} pontoons)')
                self.cols['disp'].add(t_ns, d)
        elif topic.endswith(_SPEED):
            self._series('timeseries/vehicle/speed', t_ns, float(msg.data))
        elif topic.endswith(_MASS):
            self._series('timeseries/vehicle/mass', t_ns, float(msg.data) * 1e-3)
        elif topic.endswith(_POS):
            self._vehicle(t_ns, float(msg.point.x))
        elif topic.endswith(_ADV):
            self._series('timeseries/advised_speed', t_ns, float(msg.data))
        elif topic.endswith(_WARN):
            for st in msg.status:
                self._warning(t_ns, st)
        elif topic.endswith(_DIAG):
            for st in msg.status:
                self._health(t_ns, st)

    def _poses(self, t_ns: int, msg: Any) -> None:
        poses = msg.poses
        n = len(poses)
        if n == 0:
            return
        if self.n is None:
            self._static_bridge(n)
        elif n != self.n:
            raise BagError(f'pontoon pose frame with {n} poses after frames with {self.n}')
        pos = np.array([(p.position.x, p.position.y, p.position.z) for p in poses])
        quat = np.array([(p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
                         for p in poses])
        self.frame(t_ns, pos, quat, theta_from_quaternions(quat))

    def frame(self, t_ns: int, pos: np.ndarray, quat: np.ndarray, theta: np.ndarray) -> None:
        """One pose frame: centroids (N, 3) m, quaternions (N, 4), pitch (N,) rad."""
        if self.n is None:
            self._static_bridge(len(pos))
        self.centroids, self.theta = pos, theta
        m = self.model
        self.cols['poses'].add(t_ns, (box_centers(m, pos, theta), quat))
        hinges = hinge_points(m, pos, theta)[1:-1]
        self.cols['hinges'].add(t_ns, (hinges, stops_from_theta(m, theta)))
        self.summary.frames += 1
        if len(self.cols['poses'].times) >= self.batch:
            for key in ('poses', 'hinges', 'disp'):
                self.cols[key].flush()

    def _vehicle(self, t_ns: int, x_m: float) -> None:
        self._series('timeseries/vehicle/position', t_ns, x_m)
        if self.centroids is None or not math.isfinite(x_m):
            return
        m = self.model
        p, th = deck_points(m, self.centroids, self.theta, x_m)
        on = 0.0 <= x_m <= m.bridge_length
        tilt = float(th[0]) if on else 0.0
        centre = p[0] + _rot_y(np.array(tilt), 0.0, 0.5 * VEHICLE_SIZE_M[2])
        if not on:
            centre[0] = x_m
        col = self.cols.get('vehicle')
        if col is None:
            col = self.cols['vehicle'] = _Columns(
                self.rec, 'bridge/vehicle', self.t0,
                lambda rows: rr.Boxes3D.columns(centers=np.array([r[0] for r in rows]),
                                                quaternions=np.array([r[1] for r in rows])), 1)
        col.add(t_ns, (centre, (0.0, math.sin(0.5 * tilt), 0.0, math.cos(0.5 * tilt))))
        if len(col.times) >= self.batch:
            col.flush()

    def _warning(self, t_ns: int, st: Any) -> None:
        v = _values(st)
        level = int(st.level)
        acc = _float(v, 'accumulation_m')
        x_acc = _float(v, 'accumulation_x_m')
        self._series('timeseries/warning/level', t_ns, float(level))
        self._series('timeseries/accumulation/height', t_ns, acc)
        self._series('timeseries/accumulation/deck_grade', t_ns, _float(v, 'deck_grade_percent'))
        self._series('timeseries/warning/hinges_at_stops', t_ns, _float(v, 'hinges_at_stops'))
        self._at(t_ns)
        if level != self.level:
            self.rec.log('log/warnings', rr.TextLog(
                f'{_LEVEL_NAMES.get(level, level)}: {st.message}',
                level=_LEVEL_TEXT.get(level, rr.TextLogLevel.INFO)))
            if self.level is not None:
                self.summary.warnings += 1
            self.level = level
        self.hill(acc, x_acc, _float(v, 'accumulation_ahead_m'), level)

    def hill(self, acc: float, x_acc: float, ahead: float, level: int | None) -> None:
        """The hill arrow at the current time (x_acc m, acc m; Clear below HILL_MIN_M)."""
        if self.centroids is not None and math.isfinite(acc) and acc >= HILL_MIN_M \
                and math.isfinite(x_acc):
            j = int(round(x_acc / self.model.pontoon_length))
            j = min(max(j, 0), self.n)
            top = hinge_points(self.model, self.centroids, self.theta)[j]
            top = np.array([x_acc, 0.0, top[2] + self.model.deck_z_in_pontoon])
            label = f'hill {100 * acc:.1f} cm' + (
                f', {ahead:.1f} m ahead' if math.isfinite(ahead) else '')
            self.rec.log('bridge/hill', rr.Arrows3D(
                origins=[top + (0.0, 0.0, 4.0)], vectors=[(0.0, 0.0, -3.8)],
                colors=[_LEVEL_COLORS.get(level, (200, 200, 200))], radii=[0.12],
                labels=[label]))
        else:
            self.rec.log('bridge/hill', rr.Clear(recursive=False))

    def _health(self, t_ns: int, st: Any) -> None:
        key = (int(st.level), st.name, st.message)
        if key == self.health:
            return
        self.health = key
        self._at(t_ns)
        v = _values(st)
        extra = ', '.join(f'{k} {v[k]}' for k in ('step_time_us', 'overruns', 'dropped_steps')
                          if k in v)
        self.rec.log('log/health', rr.TextLog(
            f'{st.name}: {_LEVEL_NAMES.get(key[0], key[0])}: {st.message}'
            + (f' ({extra})' if extra else ''),
            level=_LEVEL_TEXT.get(key[0], rr.TextLogLevel.INFO)))

    def flush(self) -> None:
        for col in self.cols.values():
            col.flush()


def replay(path: str | os.PathLike[str], *, rrd: str | os.PathLike[str] | None = None,
           spawn: bool = False, connect: str | None = None,
           nodes: Sequence[int] = DEFAULT_NODES, start_s: float | None = None,
           end_s: float | None = None, batch_frames: int = 500, progress: bool = False,
           progress_stream=None, config: str | os.PathLike[str] | None = None
           ) -> ReplaySummary:
    """Replay a recording to a ``.rrd`` file, a spawned viewer and/or a running viewer.

    With none of ``rrd``, ``spawn``, ``connect`` the data go to the default viewer address
    (``rerun+http://127.0.0.1:9876/proxy``).  The blueprint of :func:`blueprint` is sent as
    the default.  See :func:`replay_to_stream` for the other arguments and errors.
    """
    _check_window(start_s, end_s)
    p = Path(path)
    if not p.exists():
        raise BagError(f'recording {str(p)!r} does not exist')
    bp = blueprint(nodes)
    rec = rr.RecordingStream(APP_ID, recording_id=uuid.uuid4())
    try:
        sinks = []
        if rrd is not None:
            out = Path(rrd)
            try:
                out.parent.mkdir(parents=True, exist_ok=True)
            except OSError as err:
                raise InputError(f'--rrd {str(out)!r}: cannot create its directory: {err}') \
                    from err
            sinks.append(rr.FileSink(str(out)))
        try:
            if spawn:
                rec.spawn(connect=False)
            if connect is not None or spawn or rrd is None:
                sinks.append(rr.GrpcSink(connect) if connect else rr.GrpcSink())
            if len(sinks) == 1 and rrd is not None:
                rec.save(str(rrd), default_blueprint=bp)
            else:
                rec.set_sinks(*sinks, default_blueprint=bp)
        except (RuntimeError, ValueError, OSError) as err:
            what = (f'--connect {connect!r}' if connect else '--spawn' if spawn
                    else f'--rrd {str(rrd)!r}')
            raise InputError(f'{what}: {err}') from err
        summary = replay_to_stream(p, rec, nodes=nodes, start_s=start_s, end_s=end_s,
                                   batch_frames=batch_frames, progress=progress,
                                   progress_stream=progress_stream, config=config)
    except BaseException:
        _close(rec)
        raise
    err = _close(rec)
    if err is not None:
        where = connect or ('the spawned viewer' if spawn else str(rrd))
        raise InputError(f'could not deliver the replay to {where}: {err}') from err
    return summary


def _close(rec: rr.RecordingStream) -> Exception | None:
    """Flush and disconnect; return the sink's error (viewer unreachable) instead of raising."""
    err = None
    try:
        rec.flush()
    except RuntimeError as e:       # gRPC sink that never connected
        err = e
    try:
        rec.disconnect()
    except RuntimeError as e:
        err = err or e
    return err
