"""The ``twin`` node: a thin rclpy adapter over the simulation core.

Inputs (relative names, reliable, keep-last ``input_depth``): ``vehicle/speed``
(std_msgs/Float64, m/s), ``vehicle/position`` (geometry_msgs/PointStamped, frame
``bridge``, x m along the deck), ``vehicle/mass`` (std_msgs/Float64, kg), fed into
:class:`~floating_bridge_twin.io.bag_input.VehicleTracker`; or, with ``input_bag``
set, the same inputs read straight from a bag and fed by node-clock time.

**Keeping up with the clock.** A fixed-rate timer (``rate_hz``) advances the core
(:func:`integrator.step`) by sub-steps of ``model.dt`` until the core's time catches up
with the node clock (``use_sim_time`` works: the clock is ``self.get_clock()``). The
core steps of one tick end ``WALL_BUDGET_FRACTION`` of the period after the tick
started (wall clock; a step whose mean cost would cross that point is not started) and
are at most ``MAX_CATCHUP_PERIODS`` periods' worth. Steps that do not fit are **carried
to the next ticks** (catch-up), so a stall of the process or the machine delays the
simulation but never shifts it against the clock. Only when the lag exceeds
``MAX_LAG_S`` (s) is the backlog dropped (``dropped_steps``; the vehicle inputs are then
applied to a simulation that skipped that time). Under ``use_sim_time`` there is no
wall budget: the ``/clock`` publisher sets the pace.

Counters (attributes and ``diagnostics``): ``overruns`` = ticks whose wall time exceeded
the period (not under sim time) plus ticks that dropped steps; ``dropped_steps``;
``late_ticks`` = ticks that ended more than one period behind the clock; ``lag_ms`` /
``max_lag_ms`` = the last / largest lag of the simulated time behind the node clock at
the end of a tick (ms); tick wall time p50 / p99 over the last ``TICK_WINDOW`` ticks
(a fixed numpy ring, no per-tick allocation) and the largest; the last
``OVERRUN_LOG`` overrun ticks' monotonic start and wall time
(:meth:`TwinNode.overrun_ticks_ns`, for benchmarks that line them up with machine
stalls).

Outputs: ``bridge/pontoon_poses`` (PoseArray, every tick),
``bridge/node_displacements`` (Float64MultiArray, m, every tick),
``bridge/markers`` (MarkerArray, ``markers_hz``), ``bridge/wave_warning``
(DiagnosticArray, transient-local, 10 Hz and on every level change),
``bridge/advised_speed`` (Float64, m/s: the highest speed, down to a floor, predicted
to keep the accumulation ahead below ``warn_accumulation_m``; computed by
:class:`predict.SpeedAdvisor`: with ``advice_process`` (default) whole, in a child
process (:class:`advice_worker.AdviceWorker`, a request at most every
``ADVICE_PROCESS_INTERVAL_S``), else in time slices taken from the tick's slack: at most
``ADVICE_BUDGET_FRACTION`` of the period and only until ``ADVICE_DEADLINE_FRACTION`` of
the period after the tick started, nothing in a tick that carries a backlog; under sim
time always in the tick, a fixed ``ADVICE_SIM_STEPS`` steps per tick, so lock-step
replays are reproducible) and ``diagnostics`` (node health, 1 Hz).

All physics is in the core; this module converts and wires.
"""

from __future__ import annotations

import gc
import math
import sys
import time
from pathlib import Path

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, PoseArray
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.executors import ExternalShutdownException
from rclpy._rclpy_pybind11 import RCLError
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from std_msgs.msg import Float64, Float64MultiArray
from visualization_msgs.msg import MarkerArray

from floating_bridge_twin import __version__
from floating_bridge_twin.ros import convert as rc
from floating_bridge_twin.runtime.advice_worker import AdviceWorker
from floating_bridge_twin.io.bag_input import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED, VehicleTracker, read_vehicle_bag
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.errors import BridgeTwinError, InputError, NumericalError, RecordingError
from floating_bridge_twin.runtime.input_guard import MAX_MASS_KG as _GUARD_MAX_MASS_KG
from floating_bridge_twin.runtime.input_guard import MAX_SPEED_M_S as _GUARD_MAX_SPEED_M_S
from floating_bridge_twin.runtime.input_guard import InputGuard
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.kinematics import chain_geometry
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.runtime.advisor import SpeedAdvisor
from floating_bridge_twin.io.record_writer import RecordWriter
from floating_bridge_twin.core.state import equilibrium_state

__all__ = ['TwinNode', 'main', 'INPUT_QOS', 'WARNING_QOS']

INPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: Default input_depth: the vehicle input subscriptions keep up to this many messages
#: per topic, 1 s at 1 kHz (with depth 50, 1 kHz inputs lost 9 % on a loaded machine:
#: benchmarks/bench_load.py).
INPUT_DEPTH = 1000
OUTPUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
WARNING_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

TOPIC_POSES = 'bridge/pontoon_poses'
TOPIC_DISP = 'bridge/node_displacements'
TOPIC_MARKERS = 'bridge/markers'
TOPIC_WARNING = 'bridge/wave_warning'
TOPIC_ADVISED = 'bridge/advised_speed'
TOPIC_DIAG = 'diagnostics'

#: A tick does at most this many periods' worth of core steps; the rest is carried.
MAX_CATCHUP_PERIODS = 5
#: The core steps of a tick end this fraction of the period (wall clock) after the tick
#: started (not under use_sim_time); the rest of the period is for publishing. At
#: N = 1000 a period's 10 steps take ~1.6 ms, so a tick can catch up 2.5 periods' worth.
WALL_BUDGET_FRACTION = 0.4
#: Largest lag (s) of the simulated time behind the node clock that is caught up over the
#: next ticks; a larger backlog is dropped (dropped_steps) and counts an overrun.
MAX_LAG_S = 0.5
#: Tick wall times kept for the p50 / p99 on diagnostics (ticks, a fixed ring), and
#: overrun ticks kept for overrun_ticks_ns() (a fixed ring).
TICK_WINDOW = 1000
OVERRUN_LOG = 4096
#: sys.setswitchinterval at start-up (s; None = Python's default 5 ms): how long the
#: recorder's writer thread may hold the GIL before the timer thread gets it back. Not
#: adopted: A/B/A/B runs of bench_node.py (N = 1000, 30 s each, recording on, 2026-12-12)
#: gave overruns not coinciding with a machine stall 0 / 1 / 7 / 5 (default / 1 ms /
#: default / 1 ms) and tick p50 3.62 / 3.68 / 4.25 / 4.13 ms: no effect beyond the
#: noise, once the tick's recordings go to the writer in one batch at the tick's end.
SWITCH_INTERVAL_S = None
#: Wave warning: a level falls only after this long below its release level (s), and
#: the speed advice: wall-time slice per tick (fraction of the period, and no later than
#: ADVICE_DEADLINE_FRACTION of the period after the tick started), steps per tick under
#: sim time (fixed, so lock-step replays are reproducible), prediction horizon (s),
#: step (s), floor (m/s).
DETECTOR_HOLD_S = 2.0
ADVICE_BUDGET_FRACTION = 0.2
ADVICE_DEADLINE_FRACTION = 0.6
ADVICE_SIM_STEPS = 20
#: with advice_process: a new advice request at most every ADVICE_PROCESS_INTERVAL_S
#: (s) and at most ADVICE_PROCESS_DUTY of the time busy: an advice costs 0.04 s (2
#: predictions) to ~0.3 s (a bisection) at N = 15 and 0.3 to ~1.5 s at N = 1000; on
#: two shared cores a child working back to back cost the tick more overruns
#: (bench_node.py, N = 1000, 60 s: 111 against 69 inline, 202 advices a minute)
ADVICE_PROCESS_INTERVAL_S = 0.2
ADVICE_PROCESS_DUTY = 0.5
ADVICE_HORIZON_S, ADVICE_DT_S, ADVICE_FLOOR_M_S = 3.0, 0.004, 1.0
#: Largest |speed| accepted on vehicle/speed (m/s) and mass (kg): see input_guard.
MAX_SPEED_M_S = _GUARD_MAX_SPEED_M_S
MAX_MASS_KG = _GUARD_MAX_MASS_KG
#: diagnostic_msgs level of a wave warning whose inputs are stale.
STALE = 3
_LEVEL_TEXT = {0: 'OK', 1: 'WARN', 2: 'ERROR', STALE: 'STALE'}
#: How long (s of node time) node health stays ERROR after a numerical error, and
#: WARN after a rejected input.
NUMERICAL_ERROR_HOLD_S = 5.0
REJECTION_HOLD_S = 5.0


def _desc(text: str, unit: str, *, read_only: bool = False) -> ParameterDescriptor:
    return ParameterDescriptor(description=f'{text} [{unit}]' if unit else text,
                               additional_constraints=f'unit: {unit}' if unit else '',
                               read_only=read_only)


class TwinNode(Node):
    """The floating-bridge digital twin node (name ``twin``)."""

    def __init__(self, *, context=None, **kwargs):
        super().__init__('twin', context=context, **kwargs)
        default_cfg = str(config_dir() / 'reference_50t.yaml')
        self.declare_parameter('config', default_cfg, _desc(
            'scenario YAML (bridge model); read-only after start', 'path', read_only=True))
        cfg = self.get_parameter('config').value
        self.model = BridgeModel.from_yaml(cfg)
        m = self.model
        self.declare_parameter('rate_hz', 100.0, _desc(
            'timer rate of the twin (poses, displacements); in (0, 1000]', 'Hz'))
        self.declare_parameter('markers_hz', 10.0, _desc(
            'rate of bridge/markers and of the periodic wave warning; in (0, 100]', 'Hz'))
        self.declare_parameter('record_path', '', _desc(
            "MCAP file to record every topic to ('' = none); read-only after start",
            'path', read_only=True))
        self.declare_parameter('record_overwrite', False, _desc(
            'replace an existing record_path file; read-only after start', '',
            read_only=True))
        self.declare_parameter('record_dir', '', _desc(
            "directory the node may write recordings under ('' = the directory of "
            'record_path); a record_path resolving outside it (.., absolute, symlink) is '
            'refused with an ERROR diagnostic; read-only after start', 'path', read_only=True))
        self.declare_parameter('record_max_bytes', 0, _desc(
            'rotate the recording to <stem>_001.mcap ... before a file exceeds this size '
            '(0 = no limit); read-only after start', 'bytes', read_only=True))
        self.declare_parameter('record_max_duration_s', 0.0, _desc(
            'rotate the recording when a file spans this much log time (0 = no limit); '
            'read-only after start', 's', read_only=True))
        self.declare_parameter('input_depth', INPUT_DEPTH, _desc(
            'queue depth (keep-last, reliable) of the vehicle input subscriptions: at '
            'R Hz a stall longer than depth/R s drops the oldest inputs; in [1, 100000]; '
            'read-only after start', 'messages', read_only=True))
        self.declare_parameter('advice_process', True, _desc(
            'compute the speed advice in a child process (the other core; a fresh advice '
            'every ~0.2 s at N = 15 to ~0.8 s at N = 1000, instead of a time slice of each '
            'tick); '
            'under use_sim_time the advice always stays time-sliced in the tick, so '
            'lock-step replays are reproducible; read-only after start', '', read_only=True))
        self.declare_parameter('input_bag', '', _desc(
            "'' = vehicle inputs from topics; a path = read them from this MCAP bag and "
            'feed them by node-clock time; read-only after start', 'path', read_only=True))
        self.declare_parameter('vehicle_mass', float(m.vehicle_mass), _desc(
            'vehicle mass until a vehicle/mass message arrives; > 0', 'kg'))
        self.declare_parameter('warn_accumulation_m', 0.05, _desc(
            'accumulation ahead of the vehicle that raises WARN; >= 0, < error', 'm'))
        self.declare_parameter('error_accumulation_m', 0.15, _desc(
            'accumulation ahead of the vehicle that raises ERROR; > warn', 'm'))
        self.declare_parameter('lookahead_m', 30.0, _desc(
            'window ahead of the vehicle searched for accumulation; > 0', 'm'))
        self.declare_parameter('stale_after_s', 2.0, _desc(
            'an input older than this is reported stale on diagnostics; > 0', 's'))
        # Validate the start values with the same rule as later changes.
        bad = self._validate({p: self.get_parameter(p).value for p in self._MUTABLE})
        if bad:
            raise InputError(f'twin: invalid parameter: {bad}')
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._p = {p: self.get_parameter(p).value for p in self._MUTABLE}
        self.detector = rc.WaveDetector(self._p['warn_accumulation_m'],
                                        self._p['error_accumulation_m'],
                                        self._p['lookahead_m'], hold_s=DETECTOR_HOLD_S)
        self.advisor = SpeedAdvisor(threshold_m=self._p['warn_accumulation_m'],
                                    floor_m_s=ADVICE_FLOOR_M_S, horizon_s=ADVICE_HORIZON_S,
                                    lookahead_m=self._p['lookahead_m'], dt_s=ADVICE_DT_S)
        self._reset_core()
        self._warm_up()
        self.guard = InputGuard(m.bridge_length, self._p['stale_after_s'])
        self.clock_jumps_back = 0
        self._first_tick_ns = None
        self._last_numerical = None             # (node time ns, error text) of the last one
        self.rejected = {TOPIC_SPEED: 0, TOPIC_POSITION: 0, TOPIC_MASS: 0}
        self.received = {TOPIC_SPEED: 0, TOPIC_POSITION: 0, TOPIC_MASS: 0}
        self._last_input_ns = {TOPIC_SPEED: None, TOPIC_POSITION: None, TOPIC_MASS: None}
        self.ticks = 0
        self.overruns = 0
        self.dropped_steps = 0
        self.late_ticks = 0
        self.lag_ms = 0.0               # simulated time behind the clock at the last tick's end
        self.max_lag_ms = 0.0
        self.numerical_errors = 0
        self._step_us_sum = 0.0
        self._step_us_n = 0
        self._tick_us_max = 0.0
        self._tick_us = np.zeros(TICK_WINDOW)           # ring of tick wall times (us)
        self._tick_i = 0
        self._overrun_log = np.zeros((OVERRUN_LOG, 2), dtype=np.int64)   # start ns, wall ns
        self._overrun_i = 0
        self.tick_times_ns: list[int] = []     # node-clock time of each tick (for tests)
        self._last_markers_ns = None
        self._last_warning_ns = None
        self._last_diag_ns = None
        self._last_level = None
        self._last_now_ns = None
        self._tick_batch = None         # a tick's recordings, queued at the tick's end

        # ---- publishers
        self.pub_poses = self.create_publisher(PoseArray, TOPIC_POSES, OUTPUT_QOS)
        self.pub_disp = self.create_publisher(Float64MultiArray, TOPIC_DISP, OUTPUT_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, TOPIC_MARKERS, OUTPUT_QOS)
        self.pub_warning = self.create_publisher(DiagnosticArray, TOPIC_WARNING, WARNING_QOS)
        self.pub_advised = self.create_publisher(Float64, TOPIC_ADVISED, OUTPUT_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, TOPIC_DIAG, OUTPUT_QOS)

        # ---- inputs
        self.input_bag = self.get_parameter('input_bag').value
        self._bag_events = []
        self._bag_i = 0
        self._bag_offset_ns = None
        in_names = {}
        if self.input_bag:
            inputs = read_vehicle_bag(self.input_bag)
            self._bag_events = inputs.schedule()
            self._bag_start_ns = inputs.start_ns
            for t in (TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS):
                in_names[t] = self.resolve_topic_name(t)
            self.get_logger().info(
                f'reading vehicle inputs from {self.input_bag} ({len(self._bag_events)} events)')
        else:
            depth = self.get_parameter('input_depth').value
            if isinstance(depth, bool) or not isinstance(depth, int) or not (
                    1 <= depth <= 100_000):
                raise InputError(f'input_depth must be an int in [1, 100000] messages, '
                                 f'got {depth!r}')
            qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                             reliability=INPUT_QOS.reliability,
                             durability=INPUT_QOS.durability)
            s1 = self.create_subscription(Float64, TOPIC_SPEED, self._on_speed, qos)
            s2 = self.create_subscription(PointStamped, TOPIC_POSITION, self._on_position,
                                          qos)
            s3 = self.create_subscription(Float64, TOPIC_MASS, self._on_mass, qos)
            for t, s in ((TOPIC_SPEED, s1), (TOPIC_POSITION, s2), (TOPIC_MASS, s3)):
                in_names[t] = s.topic_name
        self._in_names = in_names

        # ---- recording
        self.recorder = None
        #: Why recording is off although record_path is set (refused path, open failed).
        self.recording_error: str | None = None
        record_path = self.get_parameter('record_path').value
        if record_path:
            self._open_recorder(record_path)

        self._sim_time = bool(self.get_parameter('use_sim_time').value)
        # real-time hygiene before the first tick: the wave speed (an eigen-analysis,
        # ~45 ms at N = 15) is computed now, and everything alive after start-up is moved
        # out of the garbage collector's generations (gc.freeze), so a full collection
        # no longer walks the whole heap inside a tick (tens of ms in a large process)
        self.detector.wave_speed_m_s(m)
        if self.get_parameter('advice_process').value and not self._sim_time:
            try:
                self.advisor.worker = AdviceWorker(m)
            except (OSError, RuntimeError) as err:        # no processes here: stay inline
                self.get_logger().warning(f'advice process not started ({err}); the speed '
                                          'advice stays time-sliced in the tick')
            self.advisor.min_interval_s = ADVICE_PROCESS_INTERVAL_S
            self.advisor.max_duty = ADVICE_PROCESS_DUTY
        gc.collect()
        gc.freeze()
        if SWITCH_INTERVAL_S is not None:
            sys.setswitchinterval(SWITCH_INTERVAL_S)
        self._timer = None
        self._make_timer()
        self.get_logger().info(
            f'twin {__version__}: {m.pontoons} pontoons, dt {m.dt * 1e3:g} ms, '
            f"{self._p['rate_hz']:g} Hz, config {cfg}"
            + (f', recording to {self.recorder.path}' if self.recorder else ''))

    # ------------------------------------------------------------------ parameters
    _MUTABLE = ('rate_hz', 'markers_hz', 'vehicle_mass', 'warn_accumulation_m',
                'error_accumulation_m', 'lookahead_m', 'stale_after_s')

    @staticmethod
    def _validate(p: dict) -> str:
        """'' if the combined values are valid, else the reason."""
        for k, v in p.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                return f'{k} must be a finite number, got {v!r}'
        if not 0.0 < p['rate_hz'] <= 1000.0:
            return f"rate_hz must be in (0, 1000] Hz, got {p['rate_hz']:g} Hz"
        if not 0.0 < p['markers_hz'] <= 100.0:
            return f"markers_hz must be in (0, 100] Hz, got {p['markers_hz']:g} Hz"
        if not 0.0 < p['vehicle_mass'] <= MAX_MASS_KG:
            return f"vehicle_mass must be in (0, {MAX_MASS_KG:g}] kg, got {p['vehicle_mass']:g} kg"
        w, e = p['warn_accumulation_m'], p['error_accumulation_m']
        if w < 0.0 or e < 0.0:
            return f'accumulation thresholds must be >= 0 m, got warn {w:g} m, error {e:g} m'
        if not w < e:
            return f'warn_accumulation_m ({w:g} m) must be < error_accumulation_m ({e:g} m)'
        if not p['lookahead_m'] > 0.0:
            return f"lookahead_m must be > 0 m, got {p['lookahead_m']:g} m"
        if not p['stale_after_s'] > 0.0:
            return f"stale_after_s must be > 0 s, got {p['stale_after_s']:g} s"
        return ''

    def _on_set_parameters(self, params) -> SetParametersResult:
        new = dict(self._p)
        for prm in params:
            if prm.name in new:
                v = prm.value
                if isinstance(v, int) and not isinstance(v, bool):
                    v = float(v)
                new[prm.name] = v
        reason = self._validate(new)
        if reason:
            self.get_logger().warning(f'parameter change rejected: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        rate_changed = new['rate_hz'] != self._p['rate_hz']
        self._p = new
        self.detector.warn_m = new['warn_accumulation_m']
        self.detector.error_m = new['error_accumulation_m']
        self.detector.lookahead_m = new['lookahead_m']
        self.advisor.threshold_m = new['warn_accumulation_m']
        self.advisor.lookahead_m = new['lookahead_m']
        self.advisor.reset()
        self.tracker.default_mass_kg = new['vehicle_mass']
        self.guard.stale_after_s = new['stale_after_s']
        if rate_changed:
            self._rate_change_pending = True
        return SetParametersResult(successful=True)

    def parameter_snapshot(self) -> dict:
        names = ['config', 'record_path', 'record_overwrite', 'record_dir', 'record_max_bytes',
                 'record_max_duration_s', 'input_depth', 'advice_process', 'input_bag',
                 *self._MUTABLE, 'use_sim_time']
        return {n: self.get_parameter(n).value for n in names}

    # ------------------------------------------------------------------ core
    def _reset_core(self):
        m = self.model
        self.state = equilibrium_state(m, vehicle_x=-1.0e6, vehicle_speed=0.0, vehicle_mass=0.0)
        self.tracker = VehicleTracker(default_mass_kg=self._p['vehicle_mass'])
        self._t0_ns = None
        self._bag_i = 0
        self._bag_offset_ns = None
        self._has_vehicle = False
        self._rate_change_pending = False
        self._last_fix_ns = None
        self.detector.reset()
        self.advisor.reset()

    def _warm_up(self):
        """One core step with a vehicle on a scratch copy of the state, before any
        publisher or timer exists: a compiled engine compiles (or loads its cache) here,
        not in the first ticks (which would overrun), and the node's publishers appear
        only once it is ready."""
        scratch = self.state.copy()
        scratch.vehicle_x, scratch.vehicle_speed = 0.5 * self.model.bridge_length, 1.0
        scratch.vehicle_mass = self._p['vehicle_mass']
        try:
            step(self.model, scratch)
        except BridgeTwinError as err:
            self.get_logger().warning(f'core warm-up step failed: {err}')

    def _make_timer(self):
        if self._timer is not None:
            self.destroy_timer(self._timer)
        self._period_s = 1.0 / self._p['rate_hz']
        self._timer = self.create_timer(self._period_s, self._on_tick)
        self._rate_change_pending = False

    def _feed_bag(self, until_ns: int):
        ev = self._bag_events
        while self._bag_i < len(ev) and ev[self._bag_i].t_ns + self._bag_offset_ns <= until_ns:
            e = ev[self._bag_i]
            self._bag_i += 1
            t = e.t_ns + self._bag_offset_ns
            stamp = e.stamp_ns + self._bag_offset_ns
            self._apply_input(e.topic, t, e.value, stamp)
            if self.recorder is not None:
                if e.topic == TOPIC_POSITION:
                    msg = PointStamped()
                    msg.header.stamp = rc.stamp_from_ns(stamp)
                    msg.header.frame_id = rc.FRAME_ID
                    msg.point.x = float(e.value)
                else:
                    msg = Float64(data=float(e.value))
                self._record(self._in_names[e.topic], msg, t)

    def _on_tick(self):
        # the tick's recordings go to the writer thread in one batch when the tick is
        # done, so its Python work (GIL) runs in the idle rest of the period
        self._tick_batch = []
        try:
            self._tick()
        finally:
            batch, self._tick_batch = self._tick_batch, None
            writer = getattr(self, '_writer', None)
            if batch and writer is not None:
                writer.put_batch(batch)

    def _tick(self):
        wall0 = time.perf_counter()
        mono0_ns = time.monotonic_ns()
        now_ns = self.get_clock().now().nanoseconds
        if now_ns <= 0:
            return                      # sim time without /clock yet
        if self._rate_change_pending:
            self._make_timer()
        if self._last_now_ns is not None and now_ns < self._last_now_ns:
            # Rule: a clock that jumps back (a bag restarted) restarts the twin from its
            # unloaded equilibrium with no vehicle; counted on diagnostics.
            self.clock_jumps_back += 1
            self.get_logger().warning('node clock jumped back; resetting the twin to '
                                      'its unloaded equilibrium')
            self._reset_core()
            self._first_tick_ns = now_ns
        self._last_now_ns = now_ns
        if self._first_tick_ns is None:
            self._first_tick_ns = now_ns
        if self._t0_ns is None:
            self._t0_ns = now_ns
            if self.input_bag:
                self._bag_offset_ns = now_ns - self._bag_start_ns
        m = self.model
        dt = m.dt
        dt_ns = int(round(dt * 1e9))
        st = self.state
        # due steps: everything up to the clock, the backlog of earlier ticks included
        n = max(int((now_ns - self._t0_ns - st.steps * dt_ns) // dt_ns), 0)
        dropped = 0
        if n * dt > MAX_LAG_S:
            # too far behind to catch up: keep one period's steps, drop the rest (the
            # simulation skips that time; counted, and an overrun)
            dropped = n - max(int(round(self._period_s / dt)), 1)
            self.dropped_steps += dropped
            self._t0_ns += dropped * dt_ns
            n -= dropped
        max_n = int(math.ceil(MAX_CATCHUP_PERIODS * self._period_s / dt))
        if self._sim_time:
            t_stop = math.inf               # the /clock publisher sets the pace
        else:
            t_stop = wall0 + WALL_BUDGET_FRACTION * self._period_s
        mean_step_s = self.mean_step_us * 1e-6 if self._step_us_n else 0.0
        t_step0 = time.perf_counter()
        done = 0
        try:
            while done < n and done < max_n:
                # never start a step that its mean cost says would end past t_stop
                if done and time.perf_counter() + mean_step_s > t_stop:
                    break
                t_ns = self._t0_ns + st.steps * dt_ns
                if self.input_bag:
                    self._feed_bag(t_ns)
                e = self.tracker.estimate(t_ns)
                if e.has_position:
                    st.vehicle_x = e.x_m
                    st.vehicle_speed = e.speed_m_s
                    st.vehicle_mass = e.mass_kg
                self._has_vehicle = e.has_position
                step(m, st)
                done += 1
        except NumericalError as err:
            self._on_numerical_error(err, now_ns)
            self._publish(now_ns, wall0)    # the restarted state, so consumers see it
            self.ticks += 1
            self.tick_times_ns.append(now_ns)
            return
        except BridgeTwinError as err:
            self.numerical_errors += 1
            self._last_numerical = (now_ns, str(err))
            self.get_logger().error(f'core step failed ({err}); resetting the twin')
            self._reset_core()
            return
        if done > 0:
            self._step_us_sum += (time.perf_counter() - t_step0) * 1e6
            self._step_us_n += done
        # a tick that carries a backlog gives the advisor nothing: catching up first
        self._publish(now_ns, wall0 if done == n else None)
        self.ticks += 1
        self.tick_times_ns.append(now_ns)
        if len(self.tick_times_ns) > 100000:
            del self.tick_times_ns[:50000]
        # lag of the simulated time behind the node clock, now that the tick is done
        lag_ns = self.get_clock().now().nanoseconds - (self._t0_ns + st.steps * dt_ns)
        self.lag_ms = max(lag_ns, 0) * 1e-6
        if self.lag_ms > self.max_lag_ms:
            self.max_lag_ms = self.lag_ms
        if self.lag_ms > self._period_s * 1e3:
            self.late_ticks += 1
        tick_s = time.perf_counter() - wall0
        tick_us = tick_s * 1e6
        self._tick_us[self._tick_i % TICK_WINDOW] = tick_us
        self._tick_i += 1
        if tick_us > self._tick_us_max:
            self._tick_us_max = tick_us
        if dropped or (not self._sim_time and tick_s > self._period_s):
            self.overruns += 1
            row = self._overrun_log[self._overrun_i % OVERRUN_LOG]
            row[0], row[1] = mono0_ns, int(tick_s * 1e9)
            self._overrun_i += 1

    def tick_time_percentiles_us(self) -> dict:
        """Tick wall time (us) {50: p50, 99: p99} over the last TICK_WINDOW ticks (nan
        before the first)."""
        k = min(self._tick_i, TICK_WINDOW)
        if k == 0:
            return {50: math.nan, 99: math.nan}
        p50, p99 = np.percentile(self._tick_us[:k], (50.0, 99.0))
        return {50: float(p50), 99: float(p99)}

    def overrun_ticks_ns(self) -> np.ndarray:
        """(K, 2) int64: time.monotonic_ns() at the start and wall time (ns) of the last
        (up to OVERRUN_LOG) overrun ticks, oldest first."""
        k = min(self._overrun_i, OVERRUN_LOG)
        if self._overrun_i <= OVERRUN_LOG:
            return self._overrun_log[:k].copy()
        i = self._overrun_i % OVERRUN_LOG
        return np.concatenate([self._overrun_log[i:], self._overrun_log[:i]])

    def _on_numerical_error(self, err: NumericalError, now_ns: int):
        """Numerical health guard: report and record the state that failed, then restart
        from the unloaded equilibrium at the same time (the failing state is the last one
        the core accepted, so restarting from it would fail again)."""
        bad = self.state
        self.numerical_errors += 1
        self._last_numerical = (now_ns, str(err))
        self.get_logger().error(f'numerical error ({err}); restarting from the unloaded '
                                'equilibrium')
        d = DiagnosticArray(header=rc._header(now_ns), status=[DiagnosticStatus(
            level=DiagnosticStatus.ERROR, name='twin: numerical health', hardware_id='twin',
            message=f'numerical error: {err}; restarted from the unloaded equilibrium',
            values=[KeyValue(key='t_s', value=repr(float(bad.t))),
                    KeyValue(key='steps', value=str(bad.steps)),
                    KeyValue(key='vehicle_x_m', value=repr(float(bad.vehicle_x))),
                    KeyValue(key='vehicle_speed_m_s', value=repr(float(bad.vehicle_speed))),
                    KeyValue(key='vehicle_mass_kg', value=repr(float(bad.vehicle_mass))),
                    KeyValue(key='q', value=','.join(repr(float(v)) for v in bad.q)),
                    KeyValue(key='dq', value=','.join(repr(float(v)) for v in bad.dq))])])
        self.pub_diag.publish(d)
        self._record(self.pub_diag.topic_name, d, now_ns)
        fresh = equilibrium_state(self.model, vehicle_x=-1.0e6, vehicle_speed=0.0,
                                  vehicle_mass=0.0)
        fresh.t, fresh.steps = bad.t, bad.steps
        self.state = fresh

    def _stale_inputs(self, now_ns: int) -> list[str]:
        """Inputs (speed, position) with no accepted message for more than stale_after_s,
        counted from the first tick when none has come yet."""
        out = []
        for t in (TOPIC_SPEED, TOPIC_POSITION):
            since = self._last_input_ns[t]
            if since is None:
                since = self._first_tick_ns
            if since is not None and (now_ns - since) * 1e-9 > self._p['stale_after_s']:
                out.append(t)
        return out

    def _mark_stale(self, w: DiagnosticArray, stale: list[str], now_ns: int):
        """Turn a wave warning into STALE: the twin cannot know what the vehicle meets."""
        st = w.status[0]
        assessed = st.level[0] if isinstance(st.level, (bytes, bytearray)) else int(st.level)
        st.level = DiagnosticStatus.STALE
        ages = []
        for t in stale:
            last = self._last_input_ns[t]
            ages.append(f'{t} ' + ('never received' if last is None else
                                   f'{(now_ns - last) * 1e-9:.1f} s old'))
        st.message = (f"STALE inputs ({', '.join(ages)}; limit {self._p['stale_after_s']:g} s)"
                      f'; simulating with the last known vehicle state; last assessment: '
                      f'{st.message}')
        for kv in st.values:
            if kv.key == 'level':
                kv.value = 'STALE'
        st.values.append(KeyValue(key='stale_inputs', value=','.join(stale)))
        st.values.append(KeyValue(key='assessed_level', value=_LEVEL_TEXT.get(assessed, '?')))

    # ------------------------------------------------------------------ outputs
    def _publish(self, now_ns: int, tick_start_s: float | None):
        """Publish (and record) the outputs of one tick; ``tick_start_s`` is the tick's
        start (time.perf_counter, s): the advisor gets only the slack before
        ADVICE_DEADLINE_FRACTION of the period after it; None (a tick that carries a
        backlog) gives it nothing (not under use_sim_time: fixed steps there)."""
        m, st = self.model, self.state
        if not st.is_finite():          # never publish NaN (the core refuses such steps)
            return
        # positions only (theta, node x/z), bit-equal to kinematics() without its 4x4
        # matrices (0.26 ms per tick at N = 1000)
        kin = chain_geometry(st.q, m.pontoon_length)
        # the two per-tick messages go out as CDR built from numpy (cdr.py): message
        # objects for 1000 pontoons cost more than a tick
        poses = rc.pontoon_poses_cdr(m, st.q, now_ns, kin)
        self.pub_poses.publish(poses)
        self._record(self.pub_poses.topic_name, poses, now_ns)
        disp = rc.displacements_cdr(m, st.q)
        self.pub_disp.publish(disp)
        self._record(self.pub_disp.topic_name, disp, now_ns)

        vx = st.vehicle_x if self._has_vehicle else math.nan
        speed = self.tracker.estimate(now_ns).speed_m_s
        a = self.detector.update(m, st.q, st.stop_side, vx, self._has_vehicle, kin, t_s=st.t,
                                 speed_m_s=speed)
        self.last_assessment = a
        if self._sim_time:
            adv_wall, adv_steps = math.inf, ADVICE_SIM_STEPS
        else:
            adv_wall, adv_steps = ADVICE_BUDGET_FRACTION * self._period_s, 1 << 30
            if tick_start_s is None:
                adv_wall = 0.0                          # catching up: no advice step
            else:
                slack = ADVICE_DEADLINE_FRACTION * self._period_s - (
                    time.perf_counter() - tick_start_s)
                adv_wall = min(adv_wall, slack)        # <= 0: no advice step this tick
        adv = self.advisor.advised_speed(m, st, speed, self._has_vehicle, adv_wall, adv_steps)
        periodic = self._due('_last_warning_ns', now_ns, 1.0 / self._p['markers_hz'])
        stale = self._stale_inputs(now_ns)
        level = STALE if stale else a.level
        if periodic or level != self._last_level:
            w = rc.wave_warning_msg(a, now_ns, advised_speed_m_s=adv,
                                    extra=self.advisor.keys(st.t))
            if stale:
                self._mark_stale(w, stale, now_ns)
            self.pub_warning.publish(w)
            self._record(self.pub_warning.topic_name, w, now_ns)
            if level != self._last_level and self._last_level is not None:
                self.get_logger().info(f'wave warning {_LEVEL_TEXT[level]}: '
                                       f'{w.status[0].message}')
            self._last_level = level
            am = Float64(data=float(adv))
            self.pub_advised.publish(am)
            self._record(self.pub_advised.topic_name, am, now_ns)
        if self._due('_last_markers_ns', now_ns, 1.0 / self._p['markers_hz']):
            # CDR with the CUBE_LIST's points from numpy (ros_convert.markers_cdr)
            mk = rc.markers_cdr(m, st.q, vx, self._has_vehicle, now_ns, a.level, kin)
            self.pub_markers.publish(mk)
            self._record(self.pub_markers.topic_name, mk, now_ns)
        if self._due('_last_diag_ns', now_ns, 1.0):
            d = self.health(now_ns)
            self.pub_diag.publish(d)
            self._record(self.pub_diag.topic_name, d, now_ns)

    def _due(self, attr: str, now_ns: int, period_s: float) -> bool:
        last = getattr(self, attr)
        if last is None or now_ns - last >= period_s * 1e9 * 0.999 or now_ns < last:
            setattr(self, attr, now_ns)
            return True
        return False

    @property
    def mean_step_us(self) -> float:
        return self._step_us_sum / self._step_us_n if self._step_us_n else math.nan

    def health(self, now_ns: int) -> DiagnosticArray:
        stale = []
        kv = []
        for t in (TOPIC_SPEED, TOPIC_POSITION, TOPIC_MASS):
            last = self._last_input_ns[t]
            age = math.nan if last is None else (now_ns - last) * 1e-9
            kv.append(KeyValue(key=f'{t}_age_s', value=f'{age:.3f}'))
            kv.append(KeyValue(key=f'{t}_rejected', value=str(self.rejected[t])))
            if t != TOPIC_MASS and (last is None or age > self._p['stale_after_s']):
                stale.append(t)
        pct = self.tick_time_percentiles_us()
        kv += [KeyValue(key='step_time_us', value=f'{self.mean_step_us:.1f}'),
               KeyValue(key='tick_time_max_us', value=f'{self._tick_us_max:.1f}'),
               KeyValue(key='tick_time_p50_us', value=f'{pct[50]:.1f}'),
               KeyValue(key='tick_time_p99_us', value=f'{pct[99]:.1f}'),
               KeyValue(key='ticks', value=str(self.ticks)),
               KeyValue(key='overruns', value=str(self.overruns)),
               KeyValue(key='dropped_steps', value=str(self.dropped_steps)),
               KeyValue(key='late_ticks', value=str(self.late_ticks)),
               KeyValue(key='lag_ms', value=f'{self.lag_ms:.3f}'),
               KeyValue(key='max_lag_ms', value=f'{self.max_lag_ms:.3f}'),
               KeyValue(key='steps', value=str(self.state.steps)),
               KeyValue(key='sim_time_s', value=f'{self.state.t:.3f}'),
               KeyValue(key='dropped_s', value=f'{self.dropped_steps * self.model.dt:.3f}'),
               KeyValue(key='numerical_errors', value=str(self.numerical_errors)),
               KeyValue(key='clock_jumps_back', value=str(self.clock_jumps_back))]
        for (topic, reason), n in sorted(self.guard.counts.items()):
            kv.append(KeyValue(key=f'{topic}_rejected_{reason}', value=str(n)))
        rej = self.guard.last
        if rej is not None:
            kv.append(KeyValue(key='last_rejection',
                               value=f'{rej.topic}: {rej.reason}: {rej.detail}'))
        if self._last_numerical is not None:
            kv.append(KeyValue(key='last_numerical_error', value=self._last_numerical[1]))
        if self.recorder is not None:
            kv.append(KeyValue(key='recording', value=str(self.recorder.path)))
            kv.append(KeyValue(key='recording_files', value=str(len(self.recorder.paths))))
            w = getattr(self, '_writer', None)
            if w is not None:
                kv.append(KeyValue(key='recording_queue', value=str(w.pending)))
                kv.append(KeyValue(key='recording_dropped', value=str(w.dropped)))
        aw = self.advice_worker
        kv.append(KeyValue(key='advice_process', value=(
            'off' if aw is None else 'running' if aw.alive else 'stopped')))
        kv.append(KeyValue(key='advice_completed', value=str(self.advisor.completed)))
        kv.append(KeyValue(key='advice_errors', value=str(self.advisor.errors)))
        if self.advisor.last_error:
            kv.append(KeyValue(key='last_advice_error', value=self.advisor.last_error))
        rec_failed = self.recording_error or (
            self.recorder.failed if self.recorder is not None else None)
        if self.recorder is not None or self.recording_error:
            kv.append(KeyValue(key='recording_failed', value=str(rec_failed or '')))
        level = DiagnosticStatus.OK
        msgs = []
        if stale:
            level = DiagnosticStatus.WARN
            msgs.append('stale input: ' + ', '.join(stale))
        if rej is not None and 0 <= (now_ns - rej.t_ns) * 1e-9 <= REJECTION_HOLD_S:
            level = max(level, DiagnosticStatus.WARN)
            msgs.append(f'rejected {rej.topic} ({rej.reason}): {rej.detail}')
        if self.clock_jumps_back:
            msgs.append(f'clock jumped back {self.clock_jumps_back} times (twin restarted)')
        if self.overruns:
            msgs.append(f'{self.overruns} overruns')
        if aw is not None and not aw.alive:
            level = max(level, DiagnosticStatus.WARN)
            msgs.append('advice process stopped: no new speed advice')
        if self._last_numerical is not None and \
                0 <= (now_ns - self._last_numerical[0]) * 1e-9 <= NUMERICAL_ERROR_HOLD_S:
            level = DiagnosticStatus.ERROR
            msgs.append(f'numerical error ({self._last_numerical[1]}); restarted')
        if rec_failed:
            level = DiagnosticStatus.ERROR
            msgs.append(f'recording failed: {rec_failed}; twin keeps running unrecorded')
        st = DiagnosticStatus(level=level, name='twin: node health', hardware_id='twin',
                              message='; '.join(msgs) or 'running', values=kv)
        return DiagnosticArray(header=rc._header(now_ns), status=[st])

    # ------------------------------------------------------------------ inputs
    def _apply_input(self, topic: str, t_ns: int, value: float, stamp_ns: int,
                     frame_id: str = rc.FRAME_ID) -> bool:
        """Check one input with :class:`InputGuard` (rules in input_guard.py) and feed
        the tracker; a rejected input is dropped, counted and reported."""
        self.received[topic] += 1
        g = self.guard
        if topic == TOPIC_MASS:
            reason = g.check_mass(topic, value, t_ns)
        elif topic == TOPIC_SPEED:
            reason = g.check_speed(topic, value, t_ns)
        else:
            pred = math.nan
            if self._last_fix_ns is not None and stamp_ns >= 0:
                try:
                    pred = self.tracker.estimate(stamp_ns).x_m
                except InputError:
                    pred = math.nan
            reason = g.check_position(topic, value, frame_id, stamp_ns, t_ns,
                                      last_fix_ns=self._last_fix_ns, predicted_x_m=pred)
        if reason:
            self.rejected[topic] += 1
            self.get_logger().warning(
                f'rejected {topic} ({reason}): {g.last.detail} '
                f'({self.rejected[topic]} so far)', throttle_duration_sec=5.0)
            return False
        try:
            if topic == TOPIC_SPEED:
                self.tracker.update_speed(t_ns, value)
            elif topic == TOPIC_POSITION:
                self.tracker.update_position(stamp_ns, value)
            else:
                self.tracker.update_mass(t_ns, value)
        except InputError as err:
            self.rejected[topic] += 1
            self.get_logger().warning(f'rejected {topic}: {err}', throttle_duration_sec=5.0)
            return False
        self._last_input_ns[topic] = t_ns
        if topic == TOPIC_POSITION:
            self._last_fix_ns = stamp_ns
        return True

    def _on_speed(self, msg: Float64):
        now = self.get_clock().now().nanoseconds
        self._record(self._in_names[TOPIC_SPEED], msg, now)
        self._apply_input(TOPIC_SPEED, now, float(msg.data), now)

    def _on_mass(self, msg: Float64):
        now = self.get_clock().now().nanoseconds
        self._record(self._in_names[TOPIC_MASS], msg, now)
        self._apply_input(TOPIC_MASS, now, float(msg.data), now)

    def _on_position(self, msg: PointStamped):
        now = self.get_clock().now().nanoseconds
        self._record(self._in_names[TOPIC_POSITION], msg, now)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        if stamp == 0:
            stamp = now
        self._apply_input(TOPIC_POSITION, now, float(msg.point.x), stamp,
                          msg.header.frame_id)

    # ------------------------------------------------------------------ recording
    def _open_recorder(self, record_path: str):
        """Open the recorder under ``record_dir``.  An existing file (without
        record_overwrite) or bad rotation limits stop the start (a configuration error);
        a path outside record_dir or a file that cannot be created leaves the twin running
        unrecorded, with ``recording_error`` reported as ERROR on diagnostics."""
        from floating_bridge_twin.io.recorder import McapRecorder
        max_bytes = self.get_parameter('record_max_bytes').value
        max_dur_s = self.get_parameter('record_max_duration_s').value
        if isinstance(max_bytes, bool) or not isinstance(max_bytes, int) or max_bytes < 0:
            raise InputError(f'record_max_bytes must be an int >= 0 bytes (0 = no limit), '
                             f'got {max_bytes!r}')
        if isinstance(max_dur_s, bool) or not isinstance(max_dur_s, (int, float)) or not (
                math.isfinite(max_dur_s) and max_dur_s >= 0.0):
            raise InputError(f'record_max_duration_s must be a finite number >= 0 s '
                             f'(0 = no limit), got {max_dur_s!r}')
        record_dir = self.get_parameter('record_dir').value
        raw = Path(record_path).expanduser()
        if record_dir:
            root = Path(record_dir).expanduser().resolve()
            p = (raw if raw.is_absolute() else root / raw).resolve()
        else:
            p = raw.resolve()
            root = p.parent
        if root != p and p.is_relative_to(root) and p.exists() and \
                not self.get_parameter('record_overwrite').value:
            raise RecordingError(f'record_path {str(p)!r} already exists; choose a new name '
                                 'or set record_overwrite:=true to replace it')
        params = {k: str(v) for k, v in self.parameter_snapshot().items()}
        model_meta = {}
        for section, body in self.model.to_dict().items():
            for k, v in body.items():
                model_meta[f'{section}.{k}'] = str(v)
        try:
            recorder = McapRecorder(
                raw if record_dir else p, root_dir=root,
                overwrite=bool(self.get_parameter('record_overwrite').value),
                max_bytes=max_bytes or None,
                max_duration_ns=int(round(max_dur_s * 1e9)) or None,
                metadata={'floating_bridge_twin.parameters': params,
                          'floating_bridge_twin.model': model_meta,
                          'floating_bridge_twin.version': {'version': __version__}})
        except RecordingError as err:       # outside record_dir, a directory ...
            self.recording_error = f'record_path refused: {err}'
            self.get_logger().error(f'{self.recording_error}; the twin runs unrecorded')
            return
        self.recorder = recorder
        topics = {self._in_names[TOPIC_SPEED]: 'std_msgs/msg/Float64',
                  self._in_names[TOPIC_POSITION]: 'geometry_msgs/msg/PointStamped',
                  self._in_names[TOPIC_MASS]: 'std_msgs/msg/Float64',
                  self.pub_poses.topic_name: 'geometry_msgs/msg/PoseArray',
                  self.pub_disp.topic_name: 'std_msgs/msg/Float64MultiArray',
                  self.pub_markers.topic_name: 'visualization_msgs/msg/MarkerArray',
                  self.pub_warning.topic_name: 'diagnostic_msgs/msg/DiagnosticArray',
                  self.pub_advised.topic_name: 'std_msgs/msg/Float64',
                  self.pub_diag.topic_name: 'diagnostic_msgs/msg/DiagnosticArray'}
        for t, typ in topics.items():
            self.recorder.register(t, typ)
        try:
            self.recorder.open()
        except RecordingError as err:       # unwritable directory, disk full
            self.get_logger().error(f'recording failed: {err}; the twin runs unrecorded')
            return
        self._writer = RecordWriter(self.recorder, on_error=self._on_record_error)

    def _record(self, topic: str, msg, t_ns: int):
        rec = self.recorder
        if rec is None or rec.failed is not None or rec.closed:
            return
        raw = msg if isinstance(msg, bytes) else serialize_message(msg)
        writer = getattr(self, '_writer', None)
        if writer is not None:          # written by the recorder thread (record_writer.py)
            batch = getattr(self, '_tick_batch', None)
            if batch is not None:       # inside a tick: handed over at its end
                batch.append((topic, raw, max(int(t_ns), 0)))
            else:
                writer.put(topic, raw, max(int(t_ns), 0))
            return
        try:
            rec.write(topic, raw, log_time_ns=max(int(t_ns), 0))
        except BridgeTwinError as err:
            self._on_record_error(err)

    def _on_record_error(self, err):
        self.get_logger().error(f'recording failed: {err}; the twin keeps running '
                                'unrecorded', once=True)
        self._last_diag_ns = None       # report the ERROR on the next tick

    def finish_recording(self):
        # getattr: a constructor that failed part-way (bad input_bag, config) has no
        # recorder yet, and the context still destroys the node on shutdown.
        writer = getattr(self, '_writer', None)
        if writer is not None and not writer.close():
            self._say('recording: the writer thread did not drain in time', error=True)
        if getattr(self, 'recorder', None) is not None and not self.recorder.closed:
            try:
                self.recorder.finish()
                self._say(f'recording finished: {self.recorder.path} '
                          f'({self.recorder.message_count} messages)')
            except BridgeTwinError as err:
                self._say(f'finishing the recording failed: {err}', error=True)

    def _say(self, text: str, error: bool = False):
        """Log, or print to stderr once the context is shut down (no /rosout then)."""
        if self.context.ok():
            (self.get_logger().error if error else self.get_logger().info)(text)
        else:
            print(f'[twin] {text}', file=sys.stderr)

    @property
    def advice_worker(self):
        """The speed advice's child process (:class:`AdviceWorker`), or None (inline)."""
        return self.advisor.worker

    def destroy_node(self):
        self.finish_recording()
        if getattr(self, 'advice_worker', None) is not None:
            self.advice_worker.close()
        return super().destroy_node()


def main(argv=None) -> int:
    """Entry point: ``twin [--ros-args ...]`` (argv[0] is the program name)."""
    argv = list(sys.argv if argv is None else argv)

    # rclpy.init installs SIGINT and SIGTERM handlers (SignalHandlerOptions.ALL): either
    # shuts the context down, spin raises ExternalShutdownException and the recorder is
    # finished in destroy_node.
    node = None
    try:
        with rclpy.init(args=argv):
            try:
                node = TwinNode()
            except BridgeTwinError as err:
                print(f'twin: error: {err}', file=sys.stderr)
                return 2
            try:
                rclpy.spin(node)
            except RCLError:
                # A signal shut the context down while a callback was publishing: a
                # clean stop, not a failure (a live context means a real error).
                if node.context.ok():
                    raise
            finally:
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None:
            node.finish_recording()
    except RCLError as err:
        if node is not None:
            raise
        # rcl refused to start (e.g. ROS_SECURITY_STRATEGY=Enforce without the enclave's
        # keys, a bad --ros-args): one line, no traceback.
        print(f'twin: error: ROS 2 could not start: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
