"""The rerun scene of a replay: the default blueprint, the static bridge, and the entities
logged per message (pontoon boxes, hinges, vehicle, hill arrow, time series, text log),
dense ones buffered for ``send_columns``.

Entities (see :mod:`floating_bridge_twin.viz.replay` for what each shows): ``bridge/...``
(pontoons, hinges, water, vehicle, hill), ``timeseries/...`` and ``log/...``. Times are
set on two time lines, ``time`` (absolute, ns) and ``t`` (since the replay's t = 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from floating_bridge_twin.core.errors import BagError, InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.viz.geometry import (HILL_MIN_M, LEVEL_COLORS, VEHICLE_SIZE_M,
                                               box_centers, hill_top, hinge_points,
                                               stops_from_theta, theta_from_quaternions,
                                               vehicle_box)
from floating_bridge_twin.viz.summary import ReplaySummary

__all__ = ['DEFAULT_NODES', 'HILL_MIN_M', 'MARKERS_TOPIC', 'Scene', 'VEHICLE_SIZE_M',
           'blueprint']

#: Nodes whose displacement series are visible by default (the source's nodes 3 and 6).
DEFAULT_NODES = (3, 6)
_LEVEL_COLORS = LEVEL_COLORS
_LEVEL_NAMES = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
_LEVEL_TEXT = {0: rr.TextLogLevel.INFO, 1: rr.TextLogLevel.WARN, 2: rr.TextLogLevel.ERROR,
               3: rr.TextLogLevel.WARN}
# Topic suffixes (recorded names are absolute and may carry a namespace).
_POSES, _DISP, _WARN, _ADV, _DIAG = ('bridge/pontoon_poses', 'bridge/node_displacements',
                                     'bridge/wave_warning', 'bridge/advised_speed',
                                     'diagnostics')
_SPEED, _POS, _MASS = 'vehicle/speed', 'vehicle/position', 'vehicle/mass'
MARKERS_TOPIC = 'bridge/markers'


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


class _Columns:
    """Rows of one entity buffered for ``send_columns`` (times in ns, values per row)."""

    def __init__(self, rec: rr.RecordingStream, entity: str, t0_ns: int,
                 make: Callable[[list[Any]], Any], lengths: int | None = None) -> None:
        self.rec, self.entity, self.t0_ns, self.make = rec, entity, t0_ns, make
        self.lengths = lengths          # instances per row (None: 1, scalars)
        self.times: list[int] = []
        self.rows: list[Any] = []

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


class Scene:
    """One replay's scene in ``rec``: the model, the latest poses, and the column buffers;
    :meth:`handle` logs one recorded message, :meth:`frame` one pose frame."""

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

    def series(self, entity: str, t_ns: int, value: float) -> None:
        """One scalar of the time series ``entity`` at t_ns (buffered)."""
        col = self.cols.get(entity)
        if col is None:
            col = self.cols[entity] = _Columns(self.rec, entity, self.t0, _scalars)
        col.add(t_ns, value)
        if len(col.times) >= self.batch * 10:
            col.flush()

    def at(self, t_ns: int) -> None:
        """Set both time lines to t_ns for the next direct ``log`` calls."""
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
                self.displacements(t_ns, d)
        elif topic.endswith(_SPEED):
            self.series('timeseries/vehicle/speed', t_ns, float(msg.data))
        elif topic.endswith(_MASS):
            self.series('timeseries/vehicle/mass', t_ns, float(msg.data) * 1e-3)
        elif topic.endswith(_POS):
            self.vehicle(t_ns, float(msg.point.x))
        elif topic.endswith(_ADV):
            self.series('timeseries/advised_speed', t_ns, float(msg.data))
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

    def displacements(self, t_ns: int, disp_m: np.ndarray) -> None:
        """Node displacements (N + 1,) m at t_ns, for the ``timeseries`` buffer."""
        self.cols['disp'].add(t_ns, disp_m)

    def vehicle(self, t_ns: int, x_m: float) -> None:
        """The vehicle at deck abscissa x_m (m): its series and its box on the deck."""
        self.series('timeseries/vehicle/position', t_ns, x_m)
        if self.centroids is None or not math.isfinite(x_m):
            return
        centre, tilt, _ = vehicle_box(self.model, self.centroids, self.theta, x_m)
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
        self.series('timeseries/warning/level', t_ns, float(level))
        self.series('timeseries/accumulation/height', t_ns, acc)
        self.series('timeseries/accumulation/deck_grade', t_ns, _float(v, 'deck_grade_percent'))
        self.series('timeseries/warning/hinges_at_stops', t_ns, _float(v, 'hinges_at_stops'))
        self.at(t_ns)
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
            top = hill_top(self.model, self.centroids, self.theta, x_acc)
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
        self.at(t_ns)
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
