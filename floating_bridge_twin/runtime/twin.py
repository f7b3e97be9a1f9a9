"""The running twin without ROS: clock catch-up, inputs, detector and advisor scheduling, health.

:class:`Twin` is what the ``twin`` node runs; the node (:mod:`floating_bridge_twin.ros.node`)
only passes it the node clock's time (integer ns) and the inputs, and converts and
publishes what it returns (plain data: :class:`TickResult`, :class:`Outputs`,
:class:`Status`).

**Keeping up with the clock.** Each :meth:`Twin.tick` advances the core
(:func:`~floating_bridge_twin.core.engines.step`) by sub-steps of ``model.dt`` until the
core's time catches up with the clock. The core steps of one tick end
``WALL_BUDGET_FRACTION`` of the period after the tick started (wall clock; a step whose
mean cost would cross that point is not started) and are at most ``MAX_CATCHUP_PERIODS``
periods' worth. Steps that do not fit are **carried to the next ticks** (catch-up), so a
stall delays the simulation but never shifts it against the clock. Only when the lag
exceeds ``MAX_LAG_S`` (s) is the backlog dropped (``dropped_steps``). Under sim time
there is no wall budget: the ``/clock`` publisher sets the pace. A clock that jumps
back restarts the twin from its unloaded equilibrium with no vehicle.

**Speed advice** (:class:`~floating_bridge_twin.runtime.advisor.SpeedAdvisor`): in a child
process (``advice_process``, on the wall clock and under sim time alike; a request at
most every ``ADVICE_PROCESS_INTERVAL_S`` of wall time, the child busy at most
``ADVICE_PROCESS_DUTY`` of the time), else in time slices of the tick's slack: at most
``ADVICE_BUDGET_FRACTION`` of the period and only until ``ADVICE_DEADLINE_FRACTION`` of
the period after the tick started, nothing in a tick that carries a backlog; under sim
time a fixed ``ADVICE_SIM_STEPS`` steps per tick, so a lock-step replay
(``ros/lockstep.py`` runs with ``advice_process`` false) is reproducible; a live sim-time
twin keeps the clock's pace (benchmarks/README.md, "The sim-time twin fed by play").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

from floating_bridge_twin.analysis.crossing import ClassRule, ImpactMonitor, Quantities
from floating_bridge_twin.analysis.detector import ERROR, OK
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.errors import BridgeTwinError, InputError, NumericalError
from floating_bridge_twin.core.state import equilibrium_state
from floating_bridge_twin.io.bag_input import InputEvent, VehicleTracker
from floating_bridge_twin.io.contract import (FRAME_ID, TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED,
                                              VEHICLE_INPUTS)
from floating_bridge_twin.runtime.advice_worker import AdviceWorker
from floating_bridge_twin.runtime.advisor import SpeedAdvisor
from floating_bridge_twin.runtime.convoy_advice import ConvoyAdvisor
from floating_bridge_twin.runtime.crossing_monitor import CrossingMixin
from floating_bridge_twin.runtime.health import Status, node_health
from floating_bridge_twin.runtime.input_guard import InputGuard, Rejection
from floating_bridge_twin.runtime.log import LimitedLog, python_log
from floating_bridge_twin.runtime.recording_sink import RecordingSink
from floating_bridge_twin.runtime.sensor_fusion import NO_VEHICLE_X_M, SensorFusion
from floating_bridge_twin.runtime.tick_stats import TickStats
# re-exported: the node, the tests and the docs name them as runtime.twin's
from floating_bridge_twin.runtime.twin_outputs import (  # noqa: F401
    ADVICE_BUDGET_FRACTION, ADVICE_DEADLINE_FRACTION, ADVICE_SIM_STEPS, LEVEL_TEXT, STALE,
    Outputs, OutputsMixin, WaveWarning)
from floating_bridge_twin.runtime.wave_detector import WaveDetector

__all__ = ['Twin', 'TickResult', 'Outputs', 'WaveWarning', 'STALE', 'LEVEL_TEXT']

#: A tick does at most this many periods' worth of core steps; the rest is carried.
MAX_CATCHUP_PERIODS = 5
#: The core steps of a tick end this fraction of the period (wall clock) after the tick
#: started (not under sim time); the rest of the period is for publishing.
WALL_BUDGET_FRACTION = 0.4
#: Largest lag (s) of the simulated time behind the clock that is caught up over the next
#: ticks; a larger backlog is dropped (dropped_steps) and counts an overrun.
MAX_LAG_S = 0.5
#: Wave warning: a level falls only after this long below its release level (s).
DETECTOR_HOLD_S = 2.0
#: Speed advice in the tick (ADVICE_BUDGET_FRACTION, ADVICE_DEADLINE_FRACTION,
#: ADVICE_SIM_STEPS) and the warning levels (STALE, LEVEL_TEXT): runtime/twin_outputs.py.
#: Speed advice in the child process: a new request at most every this many s, and the
#: child busy at most this fraction of the time (benchmarks/README.md, bench_node.py).
ADVICE_PROCESS_INTERVAL_S = 0.08
ADVICE_PROCESS_DUTY = 0.5
#: Prediction horizon (s), step (s) and floor (m/s) of the speed advice.
ADVICE_HORIZON_S, ADVICE_DT_S, ADVICE_FLOOR_M_S = 3.0, 0.004, 1.0
#: Rejected inputs are logged at most this often (s; each is counted on diagnostics).
REJECTION_LOG_EVERY_S = 5.0
#: Inputs received before the clock runs (sim time, no /clock yet) that wait for the first
#: tick; more are rejected (no_clock).
PRE_CLOCK_MAX = 1000
#: Tick times kept in Twin.tick_times_ns (the oldest half is dropped beyond it).
TICK_TIMES_MAX = 100_000


@dataclass
class TickResult:
    """One tick: ``kind`` 'ok', 'numerical' (a numerical error restarted the twin;
    ``numerical`` is the report to publish first) or 'failed' (another core error reset
    the twin; nothing to publish); the bag inputs fed during the steps and the bag's
    sensor messages fed (``sensor_inputs``; both for recording, only while recording);
    ``outputs`` (None: nothing to publish); ``notices``: statuses to publish on
    diagnostics once (the sensor fusion's refusal)."""

    kind: str
    now_ns: int
    inputs: list
    outputs: Outputs | None = None
    numerical: Status | None = None
    wall0_s: float = 0.0
    mono0_ns: int = 0
    dropped: int = 0
    sensor_inputs: list = field(default_factory=list)
    notices: list = field(default_factory=list)


class Twin(CrossingMixin, OutputsMixin):
    """The floating-bridge twin as a running program.

    :param model: the bridge model.
    :param params: the mutable parameters (``runtime.params.MUTABLE``: rate_hz, markers_hz,
        vehicle_mass, warn/error_accumulation_m, lookahead_m, stale_after_s), validated.
    :param sim_time: the clock is simulated (``/clock``): no wall budget, fixed advice steps.
    :param input_events: vehicle inputs to feed by clock time (a bag's schedule; their
        times are shifted so that ``input_start_ns`` falls on the first tick), or None
        (inputs come through :meth:`on_input`).
    :param log: ``log(level, text)`` with level 'info', 'warning' or 'error' (default:
        Python logging); rejected inputs are logged at most every REJECTION_LOG_EVERY_S.
    :param wall_s: wall clock (s) for the tick budgets; :param mono_ns: monotonic clock
        (ns) for the overrun log (injectable for tests).
    :param frame_id: the bridge's frame (the node's ``frame_id`` parameter): vehicle
        positions must be in it (or in no frame).
    :param sensors: the pontoon sensors' SensorLayout (the node's ``sensors`` section),
        or None: the twin runs open loop, exactly as without this code
        (:mod:`~floating_bridge_twin.runtime.sensor_fusion` otherwise).
    :param sensor_settings: the ensemble's EstimatorSettings (members, seed, mass prior).
    :param sensor_catch_up: thin the analyses when the filter falls behind its data
        (the node's ``sensor_catch_up``; runtime/assimilation.py CatchUp).
    :param sensor_events: sensor messages of the input bag (``io/sensor_input.py``
        SensorEvent), fed by clock time shifted as the vehicle inputs are;
        ``sensor_t0_ns`` (ns): the bag's sensor time zero (its ``t0_ns`` metadata; None:
        the first vehicle input), which becomes the assimilation's t = 0.
    """

    def __init__(self, model, params: dict, *, sim_time: bool = False,
                 input_events: Sequence[InputEvent] | None = None, input_start_ns: int = 0,
                 log: Callable[[str, str], None] = python_log,
                 wall_s: Callable[[], float] = time.perf_counter,
                 mono_ns: Callable[[], int] = time.monotonic_ns, frame_id: str = FRAME_ID,
                 sensors=None, sensor_settings=None, sensor_events=None,
                 sensor_t0_ns: int | None = None, sensor_catch_up: bool = True):
        self.model = model
        self.fusion = None              # SensorFusion, with sensors (after _reset_core)
        self.frame_id = frame_id
        self.p = dict(params)
        self.sim_time = bool(sim_time)
        self._log, self._wall, self._mono = LimitedLog(log), wall_s, mono_ns
        self.detector = WaveDetector(self.p['warn_accumulation_m'],
                                     self.p['error_accumulation_m'], self.p['lookahead_m'],
                                     hold_s=DETECTOR_HOLD_S)
        self.classes = ClassRule(model.crossing_limits)   # the scenario's thresholds
        self.impacts = ImpactMonitor()
        self.static_table = None               # StaticTable of the vehicle's mass
        self._static_build = None            # (mass kg, table, generator) being built
        self.last_quantities = Quantities()
        self._accumulation_level = OK
        self.convoy = None                     # (clock ns, rows (K, 4)) of `vehicles`
        self.convoy_received = self.convoy_rejected = 0
        self.convoy_advisor = ConvoyAdvisor(model, log=self._log)
        self.advisor = SpeedAdvisor(threshold_m=self.p['warn_accumulation_m'],
                                    floor_m_s=ADVICE_FLOOR_M_S, horizon_s=ADVICE_HORIZON_S,
                                    lookahead_m=self.p['lookahead_m'], dt_s=ADVICE_DT_S,
                                    limits=self.classes.limits)
        self._from_bag = input_events is not None
        self._bag_events = list(input_events or ())
        self._bag_start_ns = int(input_start_ns)
        self._reset_core()
        self._warm_up()
        if sensors is not None:
            self.fusion = SensorFusion(model, sensors, sensor_settings, frame_id=frame_id,
                                       warn_m=self.p['warn_accumulation_m'],
                                       lookahead_m=self.p['lookahead_m'], log=self._log,
                                       catch_up=sensor_catch_up)
        self._sensor_events = list(sensor_events or ())
        self._sensor_t0_ns = sensor_t0_ns
        self.guard = InputGuard(model.bridge_length, self.p['stale_after_s'], frame_id=frame_id)
        self.recording = RecordingSink(self._log, self._on_record_error)
        self.stats = TickStats()
        self.period_s = 1.0 / self.p['rate_hz']
        self.rate_pending = False
        self.clock_jumps_back = 0
        self.resets = 0
        self.numerical_errors = 0
        self.dropped_steps = 0
        self.ticks = 0
        self.tick_times_ns: list[int] = []      # clock time of each tick (for tests)
        self.rejected = {t: 0 for t in VEHICLE_INPUTS}
        self.received = {t: 0 for t in VEHICLE_INPUTS}
        self.last_input_ns = {t: None for t in VEHICLE_INPUTS}
        #: per input topic, the Rejection of its latest message (None: accepted / none)
        self.last_rejected = {t: None for t in VEHICLE_INPUTS}
        self._pre_clock: list = []      # inputs received before the clock ran (sim time)
        self._first_tick_ns = None
        self._last_now_ns = None
        self.last_numerical = None             # (clock ns, error text) of the last one
        self._last_markers_ns = self._last_warning_ns = self._last_diag_ns = None
        self._last_level = None
        self.last_assessment = None

    # ------------------------------------------------------------------ set-up
    def start(self, advice_process: bool) -> None:
        """Before the first tick: compute the wave speed (an eigen-analysis, ~45 ms at
        N = 15) and, with ``advice_process`` (wall clock or sim time), start the advice's
        child process (staying time-sliced in the tick if processes cannot be started)."""
        self.detector.wave_speed_m_s(self.model)
        if self.fusion is not None:     # the ensemble in a child process on the wall clock
            self.fusion.start(process=not self.sim_time, eager=bool(self._sensor_events))
        if advice_process:
            try:
                self.advisor.worker = AdviceWorker(self.model)
            except (OSError, RuntimeError) as err:
                self._log('warning', f'advice process not started ({err}); the speed '
                                     'advice stays time-sliced in the tick')
            self.advisor.min_interval_s = ADVICE_PROCESS_INTERVAL_S
            self.advisor.max_duty = ADVICE_PROCESS_DUTY

    def _reset_core(self) -> None:
        self.state = equilibrium_state(self.model, vehicle_x=-1.0e6, vehicle_speed=0.0,
                                       vehicle_mass=0.0)
        self.tracker = VehicleTracker(default_mass_kg=self.p['vehicle_mass'])
        self.t0_ns = None
        self._bag_i = 0
        self.bag_offset_ns = None
        self.has_vehicle = False
        self._last_fix_ns = None
        self._last_fix_x_m = math.nan
        self.detector.reset()
        self.advisor.reset()
        self.classes.reset()
        self.impacts = ImpactMonitor()
        self._sensor_i = 0
        if self.fusion is not None:
            self.fusion.reset()

    def _warm_up(self) -> None:
        """One core step with a vehicle on a scratch copy of the state: a compiled engine
        compiles (or loads its cache) here, not in the first ticks (which would overrun)."""
        scratch = self.state.copy()
        scratch.vehicle_x, scratch.vehicle_speed = 0.5 * self.model.bridge_length, 1.0
        scratch.vehicle_mass = self.p['vehicle_mass']
        try:
            step(self.model, scratch)
        except BridgeTwinError as err:
            self._log('warning', f'core warm-up step failed: {err}')

    def set_params(self, new: dict) -> None:
        """Apply changed mutable parameters (already validated); a new rate_hz takes
        effect at the next tick (:meth:`apply_rate`)."""
        new = {**self.p, **new}
        rate_changed = new['rate_hz'] != self.p['rate_hz']
        self.p = new
        d, a = self.detector, self.advisor
        d.warn_m, d.error_m = new['warn_accumulation_m'], new['error_accumulation_m']
        d.lookahead_m = new['lookahead_m']
        a.threshold_m, a.lookahead_m = new['warn_accumulation_m'], new['lookahead_m']
        a.reset()
        self.tracker.default_mass_kg = new['vehicle_mass']
        self.guard.stale_after_s = new['stale_after_s']
        if self.fusion is not None:
            self.fusion.warn_m, self.fusion.lookahead_m = d.warn_m, d.lookahead_m
        if rate_changed:
            self.rate_pending = True

    def apply_rate(self) -> float:
        """Take a pending rate_hz change; the new period (s), for the caller's timer."""
        self.period_s = 1.0 / self.p['rate_hz']
        self.rate_pending = False
        return self.period_s

    def reset(self, now_ns: int, reason: str) -> Status:
        """Restart from the unloaded equilibrium with no vehicle (the ``reset`` service):
        the core's time starts again at the next tick's clock time ``>= now_ns`` (ns), an
        input bag plays again from its start, the vehicle track is forgotten; counters,
        the recording and the parameters stay. Returns the report to publish (and so
        record) on ``diagnostics``; ``reason`` (who asked) goes into it and the log."""
        st = self.state
        self.resets += 1
        self._log('warning', f'reset to the unloaded equilibrium ({reason}; reset '
                             f'{self.resets}, at sim time {st.t:.3f} s)')
        report = Status('reset', OK, f'reset to the unloaded equilibrium: {reason}', [
            ('resets', str(self.resets)), ('t_s', f'{st.t:.6f}'), ('steps', str(st.steps)),
            ('vehicle_x_m', repr(float(st.vehicle_x)) if self.has_vehicle else 'nan'),
            ('clock_ns', str(int(now_ns)))])
        self._reset_core()
        self.last_input_ns = {t: None for t in VEHICLE_INPUTS}     # stale from the reset on
        self._last_now_ns = None            # the next tick starts the core's time again
        self._first_tick_ns = None
        self._last_level = None
        return report

    def resume(self, now_ns: int) -> int:
        """After a pause (the managed node deactivated, then activated again): skip the
        clock time the twin did not run, so the next tick steps one period, not the whole
        pause (neither caught up nor counted as dropped); an input bag resumes where it
        stopped. Returns the skipped time (ns; 0 before the first tick)."""
        last = self._last_now_ns
        if self.t0_ns is None or last is None or now_ns <= last:
            return 0
        gap = now_ns - last - int(round(self.period_s * 1e9))
        if gap <= 0:
            return 0
        self.t0_ns += gap
        if self.bag_offset_ns is not None:
            self.bag_offset_ns += gap
        self._log('info', f'resumed after a pause of {gap * 1e-9:.3f} s (skipped)')
        return gap

    def close(self) -> None:
        """Finish the recording and stop the advice's child process (idempotent)."""
        self.recording.finish()
        self.convoy_advisor.close()
        if self.fusion is not None:
            self.fusion.close()
        if self.advisor.worker is not None:
            self.advisor.worker.close()

    # ------------------------------------------------------------------ inputs
    def on_input(self, topic: str, t_ns: int, value: float, stamp_ns: int,
                 frame_id: str | None = None) -> bool:
        """One vehicle input received at clock time ``t_ns`` (ns; ``stamp_ns`` its
        measurement time; ``frame_id`` its frame, None: the twin's own): checked by the
        :class:`InputGuard` (rules in input_guard.py) and fed to the tracker; a rejected
        input is dropped, counted and reported (False).
        An input received while the clock is not running (``t_ns`` <= 0: sim time before
        the first ``/clock``) waits, up to ``PRE_CLOCK_MAX`` of them, and is taken at the
        first tick as received then (its age is never counted from time 0); beyond that
        it is rejected (``no_clock``)."""
        frame_id = self.frame_id if frame_id is None else frame_id
        if t_ns <= 0 and len(self._pre_clock) < PRE_CLOCK_MAX:
            self._pre_clock.append((topic, value, stamp_ns, frame_id))
            return True
        self.received[topic] += 1
        g = self.guard
        reason = g.check_clock(topic, t_ns)
        if reason:
            pass
        elif topic == TOPIC_MASS:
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
                                      last_fix_ns=self._last_fix_ns, predicted_x_m=pred,
                                      last_fix_x_m=self._last_fix_x_m)
        if reason:
            self.rejected[topic] += 1
            self.last_rejected[topic] = g.last
            self._log('warning', f'rejected {topic} ({reason}): {g.last.detail} '
                                 f'({self.rejected[topic]} so far)', key='rejected',
                      every_s=REJECTION_LOG_EVERY_S)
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
            self.last_rejected[topic] = Rejection(topic, 'tracker', str(err), int(t_ns))
            self._log('warning', f'rejected {topic}: {err}', key='rejected by the tracker',
                      every_s=REJECTION_LOG_EVERY_S)
            return False
        self.last_input_ns[topic] = t_ns
        self.last_rejected[topic] = None
        if topic == TOPIC_POSITION:
            self._last_fix_ns, self._last_fix_x_m = stamp_ns, float(value)
        return True

    def _feed_bag(self, until_ns: int, fed: list | None) -> None:
        ev, off = self._bag_events, self.bag_offset_ns
        while self._bag_i < len(ev) and ev[self._bag_i].t_ns + off <= until_ns:
            e = ev[self._bag_i]
            self._bag_i += 1
            t, stamp = e.t_ns + off, e.stamp_ns + off
            self.on_input(e.topic, t, e.value, stamp)
            if fed is not None:
                fed.append(e._replace(t_ns=t, stamp_ns=stamp))

    # ------------------------------------------------------------------ ticks
    def tick(self, now_ns: int) -> TickResult | None:
        """Advance to clock time ``now_ns`` (ns) as far as the budgets allow and say what
        to publish; None before the clock runs (sim time without /clock yet). The caller
        publishes, then calls :meth:`end_tick`."""
        wall0, mono0 = self._wall(), self._mono()
        if now_ns <= 0:
            return None
        if self._last_now_ns is not None and now_ns < self._last_now_ns:
            self.clock_jumps_back += 1
            self._log('warning', 'node clock jumped back; resetting the twin to its unloaded '
                                 'equilibrium')
            self._reset_core()
            self._first_tick_ns = now_ns
        self._last_now_ns = now_ns
        if self._first_tick_ns is None:
            self._first_tick_ns = now_ns
        if self._pre_clock:             # inputs that came before the clock ran: received now
            held, self._pre_clock = self._pre_clock, []
            for topic, value, stamp_ns, frame_id in held:
                self.on_input(topic, now_ns, value, stamp_ns if stamp_ns > 0 else now_ns,
                              frame_id)
        if self.t0_ns is None:
            self.t0_ns = now_ns
            if self._from_bag:
                self.bag_offset_ns = now_ns - self._bag_start_ns
            if self.fusion is not None:
                self.fusion.set_origin(now_ns if self._sensor_t0_ns is None or not self._from_bag
                                       else self._sensor_t0_ns + self.bag_offset_ns)
        m, st = self.model, self.state
        dt = m.dt
        dt_ns = int(round(dt * 1e9))
        # due steps: everything up to the clock, the backlog of earlier ticks included
        n = max(int((now_ns - self.t0_ns - st.steps * dt_ns) // dt_ns), 0)
        dropped = 0
        if n * dt > MAX_LAG_S:
            # too far behind to catch up: keep one period's steps, drop the rest (the
            # simulation skips that time; counted, and an overrun)
            dropped = n - max(int(round(self.period_s / dt)), 1)
            self.dropped_steps += dropped
            self.t0_ns += dropped * dt_ns
            n -= dropped
        max_n = int(math.ceil(MAX_CATCHUP_PERIODS * self.period_s / dt))
        t_stop = math.inf if self.sim_time else wall0 + WALL_BUDGET_FRACTION * self.period_s
        mean_step_s = self.stats.mean_step_us * 1e-6 if self.stats.has_steps else 0.0
        fed = [] if self._from_bag and self.recording.active else None
        res = TickResult('ok', now_ns, fed if fed is not None else [], wall0_s=wall0,
                         mono0_ns=mono0, dropped=dropped)
        t_step0 = self._wall()
        done = 0
        try:
            while done < n and done < max_n:
                # never start a step that its mean cost says would end past t_stop
                if done and self._wall() + mean_step_s > t_stop:
                    break
                t_ns = self.t0_ns + st.steps * dt_ns
                if self._from_bag:
                    self._feed_bag(t_ns, fed)
                e = self.tracker.estimate(t_ns)
                if e.has_position:
                    st.vehicle_x = e.x_m
                    st.vehicle_speed = e.speed_m_s
                    st.vehicle_mass = e.mass_kg
                self.has_vehicle = e.has_position
                if self.convoy is not None or st.extra_vehicles.shape[0]:
                    self.has_vehicle |= self._apply_convoy(t_ns, e.has_position)
                self.impacts.before(st)
                step(m, st)
                self.impacts.after(st)
                done += 1
        except NumericalError as err:
            res.kind, res.numerical = 'numerical', self._on_numerical_error(err, now_ns)
            res.outputs = self._outputs(now_ns, wall0)   # the restarted state
            return res
        except BridgeTwinError as err:
            self.numerical_errors += 1
            self.last_numerical = (now_ns, str(err))
            self._log('error', f'core step failed ({err}); resetting the twin')
            self._reset_core()
            res.kind = 'failed'
            return res
        if done > 0:
            self.stats.add_steps(done, self._wall() - t_step0)
        # a tick that carries a backlog gives the advisor nothing: catching up first
        if self.fusion is not None:
            self._fuse(now_ns, res)
        res.outputs = self._outputs(now_ns, wall0 if done == n else None)
        return res

    def on_sensor(self, topic: str, t_ns: int, stamp_ns: int, frame_id: str, values) -> bool:
        """One pontoon-sensor message received at clock time ``t_ns`` (ns): checked and
        queued by the SensorFusion (module doc there); False if refused or without
        sensors."""
        if self.fusion is None:
            return False
        return self.fusion.on_message(topic, t_ns, stamp_ns, frame_id, values)

    def _fuse(self, now_ns: int, res: TickResult) -> None:
        """The input bag's sensor messages up to the clock, then the ensemble's turn
        (inline or handed to its process); a refusal's ERROR status goes out first."""
        ev, off = self._sensor_events, self.bag_offset_ns
        if off is not None:
            while self._sensor_i < len(ev) and ev[self._sensor_i].t_ns + off <= now_ns:
                e = ev[self._sensor_i]._replace(t_ns=ev[self._sensor_i].t_ns + off,
                                                stamp_ns=ev[self._sensor_i].stamp_ns + off)
                self._sensor_i += 1
                self.fusion.on_message(e.topic, e.t_ns, e.stamp_ns, e.frame_id, e.values)
                if self.recording.active:
                    res.sensor_inputs.append(e)
        e = self.tracker.estimate(now_ns)
        x, v = (e.x_m, e.speed_m_s) if e.has_position else (NO_VEHICLE_X_M, 0.0)
        self.fusion.tick(now_ns, x, v)
        notice = self.fusion.take_notice()
        if notice is not None:
            res.notices.append(notice)

    def end_tick(self, res: TickResult, now_ns: int) -> None:
        """After the caller published ``res``: count the tick and account its timing (lag
        of the simulation behind the clock time ``now_ns``, wall time, overrun)."""
        if res.kind == 'failed':
            return
        self.ticks += 1
        self.tick_times_ns.append(res.now_ns)
        if len(self.tick_times_ns) > TICK_TIMES_MAX:
            del self.tick_times_ns[:TICK_TIMES_MAX // 2]
        if res.kind != 'ok':
            return
        dt_ns = int(round(self.model.dt * 1e9))
        lag_ns = now_ns - (self.t0_ns + self.state.steps * dt_ns)
        tick_s = self._wall() - res.wall0_s
        self.stats.end_tick(lag_ns, self.period_s, tick_s, res.mono0_ns,
                            bool(res.dropped) or (not self.sim_time and tick_s > self.period_s))

    def _on_numerical_error(self, err: NumericalError, now_ns: int) -> Status:
        """Report the state that failed, then restart from the unloaded equilibrium at the
        same time (the failing state is the last one the core accepted, so restarting from
        it would fail again)."""
        bad = self.state
        self.numerical_errors += 1
        self.last_numerical = (now_ns, str(err))
        self._log('error', f'numerical error ({err}); restarting from the unloaded '
                           'equilibrium')
        report = Status('numerical health', ERROR,
                        f'numerical error: {err}; restarted from the unloaded equilibrium', [
                            ('t_s', repr(float(bad.t))), ('steps', str(bad.steps)),
                            ('vehicle_x_m', repr(float(bad.vehicle_x))),
                            ('vehicle_speed_m_s', repr(float(bad.vehicle_speed))),
                            ('vehicle_mass_kg', repr(float(bad.vehicle_mass))),
                            ('q', ','.join(repr(float(v)) for v in bad.q)),
                            ('dq', ','.join(repr(float(v)) for v in bad.dq))])
        fresh = equilibrium_state(self.model, vehicle_x=-1.0e6, vehicle_speed=0.0,
                                  vehicle_mass=0.0)
        fresh.t, fresh.steps = bad.t, bad.steps
        self.state = fresh
        return report

    # ------------------------------------------------------------------ health
    @property
    def mean_step_us(self) -> float:
        return self.stats.mean_step_us

    def health(self, now_ns: int) -> Status:
        """Node health at clock time ``now_ns`` (ns): see :func:`runtime.health.node_health`."""
        return node_health(self, now_ns)

    def _on_record_error(self, _err) -> None:
        self._last_diag_ns = None       # report the ERROR on the next tick
