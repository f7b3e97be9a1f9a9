"""Pontoon sensors in the running twin: message checks, the ensemble's schedule, the posterior.

:class:`SensorFusion` is the part of :class:`~floating_bridge_twin.runtime.twin.Twin` that
runs when the node has a ``sensors`` section (no rclpy). It

- **checks** each ``bridge/pontoon_imu`` / ``bridge/pontoon_gnss`` message (live or from
  the input bag) and refuses, counts and reports (diagnostics, rate-limited log) one that
  names an unknown frame (``unknown_frame``), a pontoon without that sensor
  (``not_configured``), carries a non-finite value (``non_finite``), is stamped before
  the previous message of the same sensor (``out_of_order``), before the twin started
  (``before_start``), more than ``FUTURE_TOLERANCE_S`` ahead of the clock (``future``),
  or so late that its sample time is already analysed (``stale``: older than the
  latency window ``LATENCY_S``), or that arrives before the clock runs (``no_clock``);
- **runs** the :class:`~floating_bridge_twin.runtime.assimilation.SensorAssimilator`
  (the ensemble Kalman filter, docs/estimation.md) from the first accepted message on:
  inline in the tick under sim time (deterministic: a lock-step replay gives the same
  posterior every time), else in a child process
  (:class:`~floating_bridge_twin.runtime.assimilation_worker.AssimilationWorker`) that
  the tick never waits for; the posterior then lags the clock by the latency window plus
  the child's time per request (``posterior_lag_s``);
- gives the tick the **posterior** (:meth:`posterior`): the mean's chain coordinates for
  the published poses, displacements, detector and crossing class, the spread for
  ``bridge/node_displacement_std``, ``probability_exceed_warn`` and the mass estimate
  for the wave warning; a posterior older than ``MAX_POSTERIOR_LAG_S`` is not used (the
  twin publishes its open-loop state, diagnostics WARN).

Nothing runs before the first sensor message: a twin with the section but no sensor
publisher runs exactly as without sensors. Under ``hydro.model: bem`` the members step
the real-time coefficient surrogate of the bem water (analysis/estimation/forecast_water.py;
``sensor_forecast_water`` on diagnostics names it). A model the filter refuses (an engine
without ensembles, sensors on pontoons the bridge does not have) is found at
start (a warning line) and, with the first sensor message, gives one ERROR status on
``diagnostics`` naming why (:meth:`take_notice`); the twin runs open loop as without
sensors. A failure of the filter while running does the same at once.

Time base: t = 0 s of the assimilation is ``origin_ns`` of the clock (the twin's first
tick; with an input bag, the bag's sensor time zero moved as the bag is); a first
message later than ``LATE_START_S`` after it moves the origin to that message (the
ensemble starts there from the unloaded equilibrium).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from floating_bridge_twin.analysis.detector import ERROR, OK, WARN
from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
from floating_bridge_twin.core.errors import BridgeTwinError
from floating_bridge_twin.io.contract import IMU_FRAME_PREFIX, TOPIC_GNSS, TOPIC_IMU
from floating_bridge_twin.runtime.assimilation import SensorAssimilator
from floating_bridge_twin.runtime.assimilation_worker import (AssimilationWorker, Batch,
                                                              VehicleHistory, apply_batch)
from floating_bridge_twin.runtime.health import REJECTION_HOLD_S, Status

__all__ = ['SensorFusion', 'SensorRejection', 'SENSOR_REASONS', 'LATENCY_S',
           'MAX_POSTERIOR_LAG_S', 'FUTURE_TOLERANCE_S', 'LATE_START_S']

#: How long (s) a sample time waits for late messages before it is analysed.
LATENCY_S = 0.02
#: A posterior older than this (s behind the clock) is not published (open loop, WARN).
MAX_POSTERIOR_LAG_S = 1.0
#: A message stamped more than this (s) ahead of the clock is refused (``future``).
FUTURE_TOLERANCE_S = 0.5
#: A first message later than this (s) after the origin moves the origin to it.
LATE_START_S = 2.0
#: The reasons a sensor message is refused (module doc).
SENSOR_REASONS = ('unknown_frame', 'not_configured', 'non_finite', 'out_of_order',
                  'before_start', 'future', 'stale', 'no_clock')
#: Refused sensor messages are logged at most this often (s; each is counted).
REJECTION_LOG_EVERY_S = 5.0
#: How long (s) the node's start waits for the assimilation process to be ready (its
#: interpreter, imports and compiled kernels: ~5 s on a loaded 2-core machine).
WORKER_READY_TIMEOUT_S = 60.0
#: Most messages waiting for a busy child process; beyond, the oldest are dropped
#: (``dropped_behind`` on diagnostics): 40 s of 5 IMUs at 100 Hz.
MAX_PENDING_MESSAGES = 20_000
#: Where the vehicle is when the twin has none (m): far off the bridge.
NO_VEHICLE_X_M = -1.0e6

_IMU_AXES = ('linear_acceleration.x', 'linear_acceleration.y', 'linear_acceleration.z',
             'angular_velocity.x', 'angular_velocity.y', 'angular_velocity.z')


@dataclass(frozen=True)
class SensorRejection:
    """A refused sensor message: topic, reason (:data:`SENSOR_REASONS`), detail (what was
    wrong, with the value and unit) and the clock time (ns) it came."""

    topic: str
    reason: str
    detail: str
    t_ns: int


class SensorFusion:
    """The twin's pontoon sensors and ensemble (mutable; module doc).

    model: the bridge; layout: the SensorLayout; settings: EstimatorSettings (members,
    seed, mass prior); frame_id: the bridge frame GNSS points must be in; warn_m,
    lookahead_m (m): the warning level and window of ``probability_exceed_warn``; log:
    the twin's LimitedLog; catch_up: thin the analyses when the filter falls behind its
    data (runtime/assimilation.py CatchUp; the node's ``sensor_catch_up``).
    """

    def __init__(self, model, layout, settings: EstimatorSettings, *, frame_id: str,
                 warn_m: float, lookahead_m: float, log, catch_up: bool = True):
        self.model, self.layout, self.settings = model, layout, settings
        self.catch_up = catch_up
        self.frame_id = frame_id
        self.warn_m, self.lookahead_m = warn_m, lookahead_m
        self._log = log
        self.mode = 'inline'
        self.error = ''
        self._notice = None
        self.worker = None
        self.received = {TOPIC_IMU: 0, TOPIC_GNSS: 0}
        self.accepted = {TOPIC_IMU: 0, TOPIC_GNSS: 0}
        self.rejected = {r: 0 for r in SENSOR_REASONS}
        self.last_rejection: SensorRejection | None = None
        self.filter_rejected = 0          # refused by the assimilator itself (late slot)
        self.requests = 0
        self.dropped_behind = 0           # messages dropped while the child was behind
        self.busy_s = math.nan            # the last request's time in the child (s)
        self._sa = None
        self._reported = False
        self._process = False
        self._clear()
        try:
            layout.check_bridge(model.pontoons)
            self._sa = self._make()
        except BridgeTwinError as err:
            self.error = f'the ensemble Kalman filter refuses this model: {err}'
            self._log('warning', f'pontoon sensors configured, but {self.error}: sensor '
                                 'messages will be ignored (open loop)')

    def _make(self) -> SensorAssimilator:
        return SensorAssimilator(self.model, self.layout, self.settings,
                                 vehicle_x_m=NO_VEHICLE_X_M, vehicle_speed_m_s=0.0,
                                 latency_s=LATENCY_S, warn_m=self.warn_m,
                                 lookahead_m=self.lookahead_m, catch_up=self.catch_up)

    def _clear(self) -> None:
        self.origin_ns = None
        self.started = False
        self.snapshot = None
        self.horizon_s = -math.inf
        self._last_stamp: dict = {}
        self._msgs: list = []             # (kind, stamp ns, pontoon or x, values...)
        self._vehicle: list = []          # (clock ns, x m, speed m/s)
        self._history = VehicleHistory()

    def _fail(self, why: str) -> None:
        self.error = why
        self._sa = None
        self.snapshot = None
        self._report()
        if self.worker is not None:
            self.worker.close()
            self.worker = None

    def _report(self) -> None:
        """The refusal or failure: one ERROR status and log line."""
        if self._reported:
            return
        self._reported = True
        why = self.error
        self._log('error', f'sensor fusion off: {why}; the twin runs open loop (as without '
                           'sensors)')
        self._notice = Status('sensor fusion', ERROR, f'sensor fusion off: {why}; the twin '
                              'runs open loop', [('sensor_fusion', 'off'), ('reason', why)])

    @property
    def active(self) -> bool:
        """The filter can run (not refused, not failed)."""
        return self._sa is not None

    # ------------------------------------------------------------------ life cycle
    def start(self, process: bool, eager: bool = False) -> None:
        """Before the first tick: ``process`` runs the ensemble in a child process
        (inline if it cannot be started), started now and waited for when ``eager`` (an
        input bag with sensor messages), else with the first accepted message (a twin
        without sensor publishers never starts it)."""
        self._process = bool(process) and self.active
        if self._process and eager:
            self._spawn(wait=True)

    def _spawn(self, wait: bool) -> None:
        try:
            self.worker = AssimilationWorker(
                self.model, self.layout, self.settings, vehicle_x_m=NO_VEHICLE_X_M,
                vehicle_speed_m_s=0.0, latency_s=LATENCY_S, warn_m=self.warn_m,
                lookahead_m=self.lookahead_m, catch_up=self.catch_up)
            self.mode = 'process'
            if wait and not self.worker.wait_ready(WORKER_READY_TIMEOUT_S):
                self._log('warning', f'assimilation process not ready after '
                                     f'{WORKER_READY_TIMEOUT_S:g} s; the twin starts, the '
                                     'posterior comes later')
        except (OSError, RuntimeError) as err:
            self._process = False
            self._log('warning', f'assimilation process not started ({err}); the ensemble '
                                 'runs in the tick')

    def reset(self) -> None:
        """The twin restarted (reset, clock jumped back): the ensemble starts again with
        the next accepted message (a child process is replaced)."""
        if not self.active:
            return
        self._clear()
        if self.worker is not None:         # a new one with the next accepted message
            self.worker.close()
            self.worker = None
        self._sa = self._make()

    def close(self) -> None:
        if self.worker is not None:
            self.worker.close()

    def take_notice(self) -> Status | None:
        """The ERROR status of a refusal or failure, once (None otherwise)."""
        n, self._notice = self._notice, None
        return n

    # ------------------------------------------------------------------ messages
    def _refuse(self, topic: str, reason: str, detail: str, now_ns: int) -> bool:
        self.rejected[reason] += 1
        self.last_rejection = SensorRejection(topic, reason, detail, int(now_ns))
        self._log('warning', f'rejected {topic} ({reason}): {detail} '
                             f'({self.rejected[reason]} so far)', key='rejected sensor',
                  every_s=REJECTION_LOG_EVERY_S)
        return False

    def on_message(self, topic: str, now_ns: int, stamp_ns: int, frame_id: str,
                   values) -> bool:
        """One sensor message received at clock time ``now_ns`` (ns): ``stamp_ns`` its
        header stamp (ns), ``values`` IMU (a_x, a_y, a_z m/s^2, w_x, w_y, w_z rad/s) or
        GNSS (x, y, z m). Checked (module doc) and queued for the filter; False if
        refused (or the filter is off)."""
        if topic not in self.received:
            return False
        self.received[topic] += 1
        if not self.active:
            self._report()                  # once: why the messages are not used
            return False
        lay = self.layout
        if topic == TOPIC_IMU:
            k = _pontoon_of(frame_id)
            if k is None:
                return self._refuse(topic, 'unknown_frame', f'frame_id {frame_id!r} is not '
                                    f'{IMU_FRAME_PREFIX}<k>', now_ns)
            if k not in lay.imu_pontoons:
                return self._refuse(topic, 'not_configured', f'no IMU configured on pontoon '
                                    f'{k} (imu_pontoons {list(lay.imu_pontoons)})', now_ns)
            units = ('m/s^2',) * 3 + ('rad/s',) * 3
            for name, unit, v in zip(_IMU_AXES, units, values):
                if not math.isfinite(v):
                    return self._refuse(topic, 'non_finite', f'{frame_id} {name} = {v!r} {unit}',
                                        now_ns)
            key, rate = ('imu', k), lay.rate_hz
            item = ('imu', stamp_ns, k, values[0], values[2], values[4])
        else:
            if frame_id not in (self.frame_id, ''):
                return self._refuse(topic, 'unknown_frame', f'frame_id {frame_id!r} is not the '
                                    f'bridge frame {self.frame_id!r}', now_ns)
            for name, v in zip(('point.x', 'point.y', 'point.z'), values):
                if not math.isfinite(v):
                    return self._refuse(topic, 'non_finite', f'{name} = {v!r} m', now_ns)
            k = int(math.floor(values[0] / self.model.pontoon_length))
            if k not in lay.gnss_pontoons:
                return self._refuse(topic, 'not_configured', f'point.x = {values[0]:g} m is on '
                                    f'pontoon {k}, without a GNSS (gnss_pontoons '
                                    f'{list(lay.gnss_pontoons)})', now_ns)
            key, rate = ('gnss', k), lay.gnss_rate_hz
            item = ('gnss', stamp_ns, values[0], values[2])
        if now_ns <= 0 or self.origin_ns is None:
            return self._refuse(topic, 'no_clock', 'the clock does not run yet', now_ns)
        t_s = (stamp_ns - self.origin_ns) * 1e-9
        now_s = (now_ns - self.origin_ns) * 1e-9
        if t_s < -0.5 / rate:
            return self._refuse(topic, 'before_start', f'stamp {t_s:.3f} s is before the '
                                'twin started (t = 0 s)', now_ns)
        if t_s > now_s + FUTURE_TOLERANCE_S:
            return self._refuse(topic, 'future', f'stamp {t_s - now_s:.3f} s ahead of the '
                                f'clock (more than {FUTURE_TOLERANCE_S:g} s)', now_ns)
        last = self._last_stamp.get(key)
        if last is not None and stamp_ns <= last:
            return self._refuse(topic, 'out_of_order', f'{key[0]} on pontoon {k}: stamp '
                                f'{(last - stamp_ns) * 1e-9:.4f} s before its previous one',
                                now_ns)
        if t_s <= self.horizon_s - 0.5 / rate:
            return self._refuse(topic, 'stale', f'stamped {now_s - t_s:.3f} s before the '
                                f'clock: its sample time is analysed already (latency '
                                f'window {LATENCY_S:g} s)', now_ns)
        self._last_stamp[key] = stamp_ns
        self.accepted[topic] += 1
        if not self.started:
            self.started = True
            if self._process and self.worker is None:
                self._spawn(wait=False)     # its first reply comes after its start-up
            if t_s > LATE_START_S:          # sensors came late: the ensemble starts here
                self.origin_ns = int(stamp_ns)
                self._log('info', f'first sensor message {t_s:.3f} s after the twin '
                                  'started: the ensemble starts at it, from the unloaded '
                                  'equilibrium')
        self._msgs.append(item)
        if len(self._msgs) > MAX_PENDING_MESSAGES:    # the child is far behind
            drop = len(self._msgs) - MAX_PENDING_MESSAGES
            del self._msgs[:drop]
            self.dropped_behind += drop
        return True

    # ------------------------------------------------------------------ ticks
    def set_origin(self, origin_ns: int) -> None:
        """t = 0 s of the assimilation (clock ns); set once, at the twin's first tick."""
        if self.origin_ns is None:
            self.origin_ns = int(origin_ns)

    def tick(self, now_ns: int, vehicle_x_m: float, vehicle_speed_m_s: float) -> None:
        """At the end of a tick: the vehicle's place now (m, m/s; NO_VEHICLE_X_M when the
        twin has none) and the filter advanced to ``now_ns`` (inline) or handed the new
        messages (child process; its last posterior picked up)."""
        if not self.active:
            return
        self.set_origin(now_ns)
        self._vehicle.append((int(now_ns), float(vehicle_x_m), float(vehicle_speed_m_s)))
        if not self.started:                # keep what a late start needs, no more
            cut = now_ns - int((LATE_START_S + 1.0) * 1e9)
            while len(self._vehicle) > 1 and self._vehicle[1][0] <= cut:
                self._vehicle.pop(0)
            return
        try:
            if self.worker is None:
                snap, refused = apply_batch(self._sa, self._history, self._batch(now_ns))
                self.filter_rejected += refused
                self.requests += 1
                if snap is not None:
                    self.snapshot = snap
            else:
                self._exchange(now_ns)
        except BridgeTwinError as err:
            self._fail(f'the ensemble Kalman filter failed: {err}')

    def _batch(self, now_ns: int) -> Batch:
        o = self.origin_ns
        msgs = [(m[0], (m[1] - o) * 1e-9) + m[2:] for m in self._msgs]
        veh = [((t - o) * 1e-9, x, v) for t, x, v in self._vehicle]
        t_s = (now_ns - o) * 1e-9
        self._msgs, self._vehicle = [], self._vehicle[-1:]
        self.horizon_s = t_s - LATENCY_S
        return Batch(msgs, veh, t_s, self.warn_m, self.lookahead_m, veh[-1][1])

    def _exchange(self, now_ns: int) -> None:
        w = self.worker
        out = w.poll()
        if out is not None:
            if out[0] != 'ok':
                self._fail(f'the ensemble Kalman filter failed in its process: {out[1]}')
                return
            _, snap, refused, busy_s = out
            self.filter_rejected += refused
            self.busy_s = busy_s
            if snap is not None:
                self.snapshot = snap
        if not w.alive:
            self._fail('the assimilation process stopped')
            return
        if not w.busy:
            w.submit('batch', self._batch(now_ns))
            self.requests += 1

    # ------------------------------------------------------------------ outputs
    def lag_s(self, now_ns: int) -> float:
        """How far (s) the posterior is behind the clock (nan: none yet)."""
        if self.snapshot is None or self.origin_ns is None:
            return math.nan
        return (now_ns - self.origin_ns) * 1e-9 - self.snapshot.t

    def posterior(self, now_ns: int):
        """The posterior (AssimilationSnapshot) to publish now, or None (none yet, the
        filter off, or older than MAX_POSTERIOR_LAG_S)."""
        if not self.active or self.snapshot is None:
            return None
        return self.snapshot if self.lag_s(now_ns) <= MAX_POSTERIOR_LAG_S else None

    def warning_keys(self, post) -> dict:
        """The wave warning's key/values of the posterior ``post`` (nan without one)."""
        if post is None:
            return {'probability_exceed_warn': math.nan, 'mass_estimate_kg': math.nan,
                    'mass_std_kg': math.nan, 'posterior_used': False}
        return {'probability_exceed_warn': float(post.probability_exceed_warn),
                'mass_estimate_kg': float(post.mass_kg), 'mass_std_kg': float(post.mass_std_kg),
                'posterior_used': True}

    def health(self, now_ns: int) -> tuple[int, list, list]:
        """(level, messages, key/values) for node health: the filter's state, NIS, the
        excluded sensors, refused messages and the posterior's lag."""
        snap = self.snapshot
        state = ('off' if not self.active else 'waiting for sensor messages'
                 if not self.started else f'running ({self.mode})')
        lag = self.lag_s(now_ns)
        kv = [('sensor_fusion', state), ('sensor_members', str(self.settings.members)),
              ('imu_received', str(self.received[TOPIC_IMU])),
              ('gnss_received', str(self.received[TOPIC_GNSS])),
              ('sensor_messages_rejected', str(sum(self.rejected.values()))),
              ('sensor_messages_late_in_filter', str(self.filter_rejected)),
              ('sensor_messages_dropped_behind', str(self.dropped_behind)),
              ('posterior_lag_s', f'{lag:.3f}'),
              ('assimilation_busy_s', f'{self.busy_s:.4f}')]
        if self._sa is not None:            # which water the members step (forecast_water.py)
            kv.append(('sensor_forecast_water', self._sa.est.forecast_water))
        kv += [(f'sensor_rejected_{r}', str(n)) for r, n in self.rejected.items() if n]
        level, msgs = OK, []
        if self.error:
            kv.append(('sensor_fusion_reason', self.error))
            if self._reported:              # sensors are there, and not used
                level = WARN
                msgs.append(f'sensor fusion off: {self.error}')
        excluded = {}
        if snap is not None:
            kv += [('nis', f'{snap.nis:.3f}'), ('nis_dof', str(snap.nis_dof)),
                   ('nis_per_dof', f'{snap.nis_ratio:.3f}'), ('analyses', str(snap.analyses)),
                   ('mass_estimate_kg', f'{snap.mass_kg:.1f}'),
                   ('mass_std_kg', f'{snap.mass_std_kg:.1f}'),
                   ('sensor_analysis_every', str(snap.analysis_every)),
                   ('sensor_catch_up', str(snap.thinned))]
            for row, why in snap.excluded.items():
                if why in ('stale', 'dead', 'gated'):
                    excluded.setdefault(row.split('/')[0], why)
        kv.append(('sensors_excluded', ', '.join(f'{k}: {w}' for k, w in
                                                 sorted(excluded.items())) or 'none'))
        bad = {k: w for k, w in excluded.items() if w in ('stale', 'dead')}
        if bad:
            level = max(level, WARN)
            msgs.append('sensors excluded: ' + ', '.join(f'{k} {w}' for k, w in sorted(bad.items())))
        if self.active and snap is not None and lag > MAX_POSTERIOR_LAG_S:
            level = max(level, WARN)
            msgs.append(f'posterior {lag:.2f} s behind the clock (more than '
                        f'{MAX_POSTERIOR_LAG_S:g} s): open-loop outputs')
        rej = self.last_rejection
        if rej is not None:
            kv.append(('last_sensor_rejection', f'{rej.topic}: {rej.reason}: {rej.detail}'))
            if 0 <= (now_ns - rej.t_ns) * 1e-9 <= REJECTION_HOLD_S:
                level = max(level, WARN)
                msgs.append(f'rejected {rej.topic} ({rej.reason}): {rej.detail}')
        return level, msgs, kv


def _pontoon_of(frame: str) -> int | None:
    if not frame.startswith(IMU_FRAME_PREFIX):
        return None
    tail = frame[len(IMU_FRAME_PREFIX):]
    return int(tail) if tail.isdigit() else None
