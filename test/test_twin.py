"""The ROS-free twin runtime (:class:`~floating_bridge_twin.runtime.twin.Twin`) without rclpy.

Time is handed in as integer ns (a fake clock); the wall clock the tick budgets use and
the monotonic clock of the overrun log are injected, so stalls, budgets and overruns are
exact here. The same behaviours the node tests check through ROS (test_node*.py) are
checked on the runtime alone.
"""

import math
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from offline_helpers import offline_q

from floating_bridge_twin.analysis.detector import ERROR, WARN
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state
from floating_bridge_twin.io.bag_input import read_vehicle_bag
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED
from floating_bridge_twin.runtime import tick_stats
from floating_bridge_twin.runtime import twin as twin_mod
from floating_bridge_twin.runtime.log import LimitedLog
from floating_bridge_twin.runtime.params import MUTABLE, PARAMS, validate
from floating_bridge_twin.runtime.twin import STALE, Twin

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'crossing_50t_15ms.mcap'
T0 = 1_000_000_000_000
PERIOD = 10_000_000                  # ns, 100 Hz
S = 1_000_000_000


class FakeWall:
    """A wall clock (s) that advances only by ``cost_s`` per reading (and by hand)."""

    def __init__(self, cost_s=0.0):
        self.t, self.cost_s = 100.0, cost_s

    def __call__(self):
        self.t += self.cost_s
        return self.t


def _params(**kw):
    p = {x.name: x.default for x in PARAMS if x.name in MUTABLE}
    p['vehicle_mass'] = 50_000.0
    p.update(kw)
    return p


def _twin(sim_time=True, wall=None, logs=None, **kw):
    model = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    log = (lambda level, text: logs.append((level, text))) if logs is not None else \
        (lambda level, text: None)
    return Twin(model, _params(**kw.pop('params', {})), sim_time=sim_time, log=log,
                wall_s=wall or FakeWall(), mono_ns=lambda: 42, **kw)


class Driver:
    """Ticks a twin at clock times it chooses, as the node's timer does."""

    def __init__(self, twin, t_ns=T0):
        self.twin, self.t_ns, self.results = twin, t_ns, []

    def tick(self, n=1, feed=None, step_ns=PERIOD):
        for _ in range(n):
            if feed is not None:
                feed(self)
            res = self.twin.tick(self.t_ns)
            if res is not None:
                self.twin.end_tick(res, self.t_ns)
                self.results.append(res)
            self.t_ns += step_ns
        return self.results[-1] if self.results else None

    def send(self, speed=None, x=None, mass=None, frame='bridge', stamp_ns=None):
        tw, now, ok = self.twin, self.t_ns, []
        if mass is not None:
            ok.append(tw.on_input(TOPIC_MASS, now, mass, now))
        if speed is not None:
            ok.append(tw.on_input(TOPIC_SPEED, now, speed, now))
        if x is not None:
            ok.append(tw.on_input(TOPIC_POSITION, now, x, now if stamp_ns is None else stamp_ns,
                                  frame))
        return ok


def _vehicle(speed=5.0, x0=-2.0, every=10):
    state = {'k': 0}

    def feed(d):
        if state['k'] % every == 0:
            d.send(speed=speed, x=x0 + speed * (d.t_ns - T0) * 1e-9, mass=50_000.0)
        state['k'] += 1
    return feed


def test_runtime_imports_no_rclpy():
    """The runtime layer (twin, params, log, recording sink) loads without rclpy."""
    code = ('import sys; import floating_bridge_twin.runtime.twin, '
            'floating_bridge_twin.runtime.params, floating_bridge_twin.runtime.log; '
            "bad = [m for m in sys.modules if m.split('.')[0] in ('rclpy', 'rosidl_runtime_py')]; "
            'assert not bad, bad')
    subprocess.run([sys.executable, '-c', code], check=True, cwd=ROOT)


def test_lock_step_follows_the_clock_to_the_step():
    """Under sim time each 10 ms tick does exactly 10 core steps; ticks count, tick times
    are the clock's, and nothing is late, dropped or overrun."""
    tw = _twin()
    d = Driver(tw)
    d.tick(100, _vehicle())
    assert tw.state.steps == 990 and tw.ticks == 100      # the first tick sets t0
    assert tw.tick_times_ns[:2] == [T0, T0 + PERIOD]
    assert tw.dropped_steps == 0 and tw.stats.overruns == 0 and tw.stats.late_ticks == 0
    assert tw.tick(0) is None                              # sim time before any /clock


def test_stall_is_caught_up_not_dropped_and_bag_run_stays_exact():
    """A 60 ms gap of the clock between two ticks (a stall) on the wall clock: the backlog
    is carried (a tick does at most MAX_CATCHUP_PERIODS periods' worth), the lag is above a
    period right after and falls below one within a few ticks, no step is dropped, and a
    bag-fed run still equals the offline simulate() of the same inputs to the bit."""
    tw = _twin(sim_time=False, input_events=read_vehicle_bag(BAG).schedule(),
               input_start_ns=read_vehicle_bag(BAG).start_ns)
    d = Driver(tw)
    d.tick(150)
    d.t_ns += 6 * PERIOD                    # the stall: 6 periods pass without a tick
    lags = []
    for _ in range(20):
        d.tick(1)
        lags.append(tw.stats.lag_ms)
    assert tw.dropped_steps == 0
    assert lags[0] > 10.0 and min(lags[1:5]) < 10.0, lags
    assert tw.stats.late_ticks >= 1 and tw.stats.max_lag_ms >= lags[0]
    kv = dict(tw.health(d.t_ns).values)
    assert int(kv['late_ticks']) == tw.stats.late_ticks and kv['dropped_steps'] == '0'
    steps = tw.state.steps
    assert steps == (d.t_ns - PERIOD - tw.t0_ns) // 1_000_000    # on the clock again
    np.testing.assert_array_equal(
        offline_q(BAG, tw.model, 50_000.0, steps, tw.t0_ns, tw.bag_offset_ns), tw.state.q)


def test_stall_longer_than_max_lag_drops_and_counts_an_overrun():
    """A 0.7 s gap (above MAX_LAG_S = 0.5 s): the backlog beyond one period is dropped once
    (dropped_steps, an overrun logged with the tick's monotonic start), and the next ticks
    are on the clock again."""
    tw = _twin(sim_time=False)
    d = Driver(tw)
    d.tick(50)
    d.t_ns += 70 * PERIOD
    d.tick(1)
    assert tw.dropped_steps == 700 + 10 - 10       # due 710 steps, one period's kept
    assert tw.dropped_steps * tw.model.dt >= 0.7 - twin_mod.MAX_LAG_S - 0.05
    assert tw.stats.overruns == 1
    np.testing.assert_array_equal(tw.stats.overrun_ticks_ns()[:, 0], [42])
    d.tick(5)
    assert tw.stats.lag_ms < 10.0 and tw.stats.overruns == 1


def test_wall_budget_carries_steps_to_the_next_ticks():
    """On the wall clock a tick starts no step past WALL_BUDGET_FRACTION of the period
    (every reading of the injected wall clock costs 0.5 ms, so a step does too and fewer
    than a period's 10 steps fit in the 4 ms budget): the due steps are carried, not
    dropped, and caught up once steps are cheap again; a tick longer than the period is
    an overrun; the overrun log keeps at most OVERRUN_LOG ticks, oldest first."""
    wall = FakeWall()
    tw = _twin(sim_time=False, wall=wall)
    d = Driver(tw)
    d.tick(1)                               # sets t0: no step due
    wall.cost_s = 0.0005
    d.tick(4)
    due = (d.t_ns - PERIOD - tw.t0_ns) // 1_000_000
    assert 4 <= tw.state.steps < due - 10, (tw.state.steps, due)
    assert tw.dropped_steps == 0 and tw.stats.late_ticks >= 1
    wall.cost_s = 0.0
    d.tick(3)                               # free steps again: the backlog is caught up
    assert tw.state.steps == (d.t_ns - PERIOD - tw.t0_ns) // 1_000_000
    wall.cost_s = 0.004                     # every tick now takes longer than a period
    n0 = tw.stats.overruns
    d.tick(3)
    assert tw.stats.overruns == n0 + 3
    assert len(tw.stats.overrun_ticks_ns()) == min(tw.stats.overruns, tick_stats.OVERRUN_LOG)


def test_bad_and_out_of_order_inputs_rejected_counted_and_reported():
    """NaN and 60 m/s speeds, a 600 t mass, a position in frame 'map', one 40 m ahead of the
    track, one stamped 5 s in the future and one older than the last fix (out of order) are
    each rejected, counted under their reason, logged (at most every 5 s per kind) and
    reported in health (WARN with the last rejection); a fix stamped equal to the last is
    accepted; the vehicle stays where the good inputs put it."""
    logs = []
    tw = _twin(logs=logs)
    d = Driver(tw)
    d.tick(50, _vehicle(speed=5.0, x0=0.0))
    assert d.send(speed=math.nan) == [False] and d.send(speed=60.0) == [False]
    assert d.send(mass=600_000.0) == [False]
    assert d.send(x=3.0, frame='map') == [False]
    assert d.send(x=45.0) == [False]
    assert d.send(x=2.6, stamp_ns=d.t_ns + 5 * S) == [False]
    assert d.send(x=1.0, stamp_ns=d.t_ns - 300_000_000) == [False]
    assert d.send(x=2.45, stamp_ns=tw._last_fix_ns) == [True]     # equal stamp: accepted
    assert tw.guard.counts == {
        ('vehicle/speed', 'nonfinite'): 1, ('vehicle/speed', 'out_of_range'): 1,
        ('vehicle/mass', 'out_of_range'): 1, ('vehicle/position', 'wrong_frame'): 1,
        ('vehicle/position', 'jump'): 1, ('vehicle/position', 'future_stamp'): 1,
        ('vehicle/position', 'out_of_order'): 1}
    assert tw.rejected == {'vehicle/speed': 2, 'vehicle/position': 4, 'vehicle/mass': 1}
    assert sum(1 for lv, t in logs if t.startswith('rejected')) == 1     # rate-limited
    h = tw.health(d.t_ns)
    kv = dict(h.values)
    assert kv['vehicle/position_rejected_jump'] == '1'
    assert kv['vehicle/speed_rejected_nonfinite'] == '1' and 'last_rejection' in kv
    assert h.level == WARN and 'rejected vehicle/position (out_of_order)' in h.message
    assert 'rejected' not in tw.health(d.t_ns + 6 * S).message     # after REJECTION_HOLD_S
    d.tick(150, _vehicle(speed=5.0, x0=0.0))
    e = tw.tracker.estimate(d.t_ns)
    assert abs(e.x_m - 5.0 * 2.0) < 0.6 and e.speed_m_s == 5.0 and e.mass_kg == 50_000.0
    assert all(r.outputs is None or np.all(np.isfinite(r.outputs.q)) for r in d.results)


def test_stale_inputs_make_the_warning_stale_not_ok():
    """A vehicle fed for 1 s, then nothing: after stale_after_s (2 s) without inputs the
    due wave warning is STALE (stale topics, a message starting 'STALE' that keeps the
    last assessment), the twin keeps stepping, health says 'stale input'; fresh inputs
    end it."""
    tw = _twin()
    d = Driver(tw)
    d.tick(100, _vehicle())
    steps = tw.state.steps
    warnings = lambda rs: [r.outputs.warning for r in rs if r.outputs.warning is not None]
    d.tick(180)
    assert all(w.level != STALE for w in warnings(d.results))
    d.tick(30)
    w = warnings(d.results)[-1]
    assert w.level == STALE and 'vehicle/position' in w.stale
    assert [x.level for x in warnings(d.results) if x.changed][-1] == STALE
    assert w.stale_message.startswith('STALE inputs (') and 'last assessment' in w.stale_message
    assert tw.state.steps == steps + 2100
    assert 'stale input' in tw.health(d.t_ns).message
    d.tick(20, _vehicle(x0=20.0))
    assert warnings(d.results)[-1].level != STALE


def test_clock_jump_back_restarts_and_is_counted():
    """A clock going back 1 s restarts the twin from its unloaded equilibrium with no
    vehicle, counts it and reports it in health."""
    logs = []
    tw = _twin(logs=logs)
    d = Driver(tw)
    d.tick(100, _vehicle())
    assert tw.state.steps == 990 and tw.has_vehicle
    d.t_ns -= S
    d.tick(120)
    assert tw.clock_jumps_back == 1 and not tw.has_vehicle
    assert tw.state.steps == 1190
    assert dict(tw.health(d.t_ns).values)['clock_jumps_back'] == '1'
    assert any('jumped back' in t for _, t in logs)


def test_numerical_error_reports_restarts_and_keeps_going():
    """An infinite heave velocity in the state makes the step raise NumericalError: the
    tick returns a numerical report (ERROR, the failing state's dq) and the restarted
    (equilibrium) state to publish, no step is lost from the count, the twin goes on,
    and health is ERROR 'numerical error'."""
    tw = _twin()
    d = Driver(tw)
    d.tick(50, _vehicle())
    tw.state.dq[0] = math.inf
    bad_dq = tw.state.dq.copy()
    steps = tw.state.steps
    res = d.tick(1)
    assert res.kind == 'numerical' and res.numerical.level == ERROR
    assert res.numerical.name == 'numerical health'
    np.testing.assert_array_equal(
        np.array([float(v) for v in dict(res.numerical.values)['dq'].split(',')]), bad_dq)
    assert tw.numerical_errors == 1 and tw.state.steps == steps and tw.ticks == 51
    np.testing.assert_array_equal(res.outputs.q, equilibrium_state(tw.model).q)
    d.tick(120, _vehicle(x0=0.0))
    assert tw.state.steps == steps + 1210 and tw.state.is_finite()
    h = tw.health(d.t_ns)
    assert h.level == ERROR and 'numerical error' in h.message


def test_outputs_due_at_their_rates():
    """Poses every tick, markers and the wave warning at markers_hz (10 Hz), health at 1 Hz;
    a rate_hz change takes effect through apply_rate (the node's timer)."""
    tw = _twin()
    d = Driver(tw)
    d.tick(200, _vehicle())
    outs = [r.outputs for r in d.results]
    assert all(o is not None for o in outs)
    assert sum(o.markers for o in outs) == 20
    assert sum(o.warning is not None for o in outs) >= 20
    assert sum(o.health is not None for o in outs) == 2
    assert outs[-1].has_vehicle and math.isfinite(outs[-1].vehicle_x_m)
    # an advised speed only once one has been computed (nan, nothing published, before)
    assert (tw.advisor.last is None) == math.isnan(outs[-1].advised_speed_m_s)
    assert math.isnan(outs[0].advised_speed_m_s)
    tw.set_params({'rate_hz': 50.0, 'lookahead_m': 40.0, 'vehicle_mass': 1000.0})
    assert tw.rate_pending and tw.detector.lookahead_m == 40.0
    assert tw.advisor.lookahead_m == 40.0 and tw.tracker.default_mass_kg == 1000.0
    assert tw.apply_rate() == 0.02 and not tw.rate_pending


def test_sim_time_advice_is_reproducible():
    """Under sim time the advisor takes a fixed number of steps per tick, so two runs of the
    same inputs give the same advised speeds tick by tick."""
    runs = []
    for _ in range(2):
        tw = _twin()
        d = Driver(tw)
        d.tick(150, _vehicle(speed=12.0, x0=2.0))
        runs.append([r.outputs.advised_speed_m_s for r in d.results])
    assert runs[0] == runs[1]


def test_recording_batches_a_tick_and_refuses_paths_outside_record_dir(tmp_path):
    """The recording sink writes what it is given (outside a tick at once, inside a tick
    in one batch at its end) to a finished MCAP; a record_path outside record_dir is
    refused: the twin runs unrecorded and its health is ERROR 'record_path refused'."""
    from floating_bridge_twin.io.mcap_read import read_messages
    tw = _twin()
    rec = tw.recording
    rec.open(str(tmp_path / 'r.mcap'), record_dir='', overwrite=False, max_bytes=0,
             max_duration_s=0.0, metadata={}, topics={'/vehicle/speed': 'std_msgs/msg/Float64'})
    cdr = lambda v: b'\x00\x01\x00\x00' + struct.pack('<d', v)
    assert rec.active
    rec.record('/vehicle/speed', cdr(1.0), 10)
    rec.begin_tick()
    rec.record('/vehicle/speed', cdr(2.0), 20)
    rec.record('/vehicle/speed', cdr(3.0), 30)
    assert rec._batch == [('/vehicle/speed', cdr(2.0), 20), ('/vehicle/speed', cdr(3.0), 30)]
    rec.end_tick()
    tw.close()
    msgs = list(read_messages(tmp_path / 'r.mcap', '/vehicle/speed'))
    assert [m.message.data for m in msgs] == [1.0, 2.0, 3.0]
    assert [m.log_time_ns for m in msgs] == [10, 20, 30]
    tw2 = _twin()
    tw2.recording.open('../out.mcap', record_dir=str(tmp_path / 'rec'), overwrite=False,
                       max_bytes=0, max_duration_s=0.0, metadata={}, topics={})
    assert tw2.recording.recorder is None and 'outside' in tw2.recording.error
    h = tw2.health(T0)
    assert h.level == ERROR and 'record_path refused' in h.message
    assert not (tmp_path / 'out.mcap').exists()


def test_parameter_rule_names_parameter_range_and_unit():
    """validate(): '' for the defaults; a value out of its range, a non-finite one, a bool
    and warn >= error are refused with a reason naming the parameter, range and unit."""
    good = {**_params(), 'input_depth': 1000, 'record_max_bytes': 0,
            'record_max_duration_s': 0.0}
    assert validate(good) == ''
    assert 'rate_hz must be in (0, 1000] Hz' in validate({**good, 'rate_hz': -5.0})
    assert 'vehicle_mass' in validate({**good, 'vehicle_mass': math.nan})
    assert 'record_max_duration_s' in validate({**good, 'record_max_duration_s': math.inf})
    assert 'input_depth' in validate({**good, 'input_depth': 0})
    assert 'input_depth' in validate({**good, 'input_depth': True})
    assert 'error_accumulation_m' in validate({**good, 'warn_accumulation_m': 0.2})


def test_limited_log_once_and_every():
    """LimitedLog: a keyed message at most once (once) or every every_s seconds; unkeyed
    messages always."""
    out, now = [], [0.0]
    log = LimitedLog(lambda lv, t: out.append(t), clock=lambda: now[0])
    for i in range(3):
        log('error', f'once {i}', key='a', once=True)
        log('warning', f'every {i}', key='b', every_s=5.0)
        log('info', f'plain {i}')
        now[0] += 3.0
    assert out == ['once 0', 'every 0', 'plain 0', 'plain 1', 'every 2', 'plain 2']


@pytest.mark.parametrize('bad', [{'rate_hz': 0.0}, {'markers_hz': 101.0},
                                 {'stale_after_s': 0.0}, {'lookahead_m': -1.0}])
def test_parameter_ranges_open_and_closed_ends(bad):
    """Open ends (rate_hz > 0, stale_after_s > 0, lookahead_m > 0) and closed upper ends
    (markers_hz <= 100) are enforced by validate()."""
    name = next(iter(bad))
    assert name in validate({**_params(), **bad})


def test_vehicles_input_puts_a_convoy_on_the_bridge_and_classes_the_warning():
    """A `vehicles` message (rows id, x m, speed m/s, mass kg) with no single-vehicle
    topics: the lead (largest x) becomes the twin's own vehicle, the other rows the
    state's extra vehicles, advanced with their speed; the wave warning carries the
    crossing class, its quantities and the vehicle count; a malformed message is
    rejected and counted, the twin goes on; no advised speed exists before an advice."""
    tw = _twin()
    d = Driver(tw)
    rows = [[7.0, 10.0, 3.0, 50000.0], [8.0, -20.5, 3.0, 50000.0]]
    d.tick(1, lambda dr: tw.on_vehicles(dr.t_ns, [v for r in rows for v in r]))
    assert not tw.on_vehicles(d.t_ns, [1.0, 2.0, 3.0])             # not rows of 4
    assert not tw.on_vehicles(d.t_ns, [1.0, 2.0, 3.0, -5.0])       # negative mass
    assert tw.convoy_rejected == 2 and tw.convoy_received == 3
    d.tick(30)
    st = tw.state
    assert tw.has_vehicle and st.vehicle_mass == 50000.0
    assert st.vehicle_x == pytest.approx(10.0 + 3.0 * st.t, abs=0.05)
    assert st.extra_vehicles.shape == (1, 5)
    assert st.extra_vehicles[0, 0] == pytest.approx(-20.5 + 3.0 * st.t, abs=0.05)
    w = [r.outputs.warning for r in d.results if r.outputs and r.outputs.warning][-1]
    assert w.extra['crossing_class'] in ('normal', 'caution', 'risk', 'halt')
    assert w.extra['vehicles'] == 2 and math.isfinite(w.extra['max_grade_percent'])
    assert 'crossing class' in tw.last_assessment.message
    assert math.isnan(d.results[0].outputs.advised_speed_m_s)
