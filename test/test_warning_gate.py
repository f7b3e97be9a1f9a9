"""The wave warning is never OK (nor WARN/ERROR) on a vehicle state the twin cannot vouch for.

Runtime only (no rclpy), on a fake clock: the gate of ``runtime/warning_gate.py`` turns the
warning STALE, with the reason, while the vehicle's state is unknown, its latest input was
rejected, or it is dead-reckoned outside every plausible range; fixes stamped on another
clock are rejected (``stale_stamp``) instead of dead-reckoned; a looped bag restarts the
track without a rejection. The independent reference for the loop is the bag itself: the
twin must put the vehicle where the bag's own fixes say, in the second pass as in the first.
"""

import math
from pathlib import Path

from test_twin import PERIOD, S, T0, Driver, _twin

from floating_bridge_twin.analysis.detector import OK
from floating_bridge_twin.io.bag_input import read_vehicle_bag
from floating_bridge_twin.io.contract import TOPIC_POSITION
from floating_bridge_twin.runtime.twin import STALE
from floating_bridge_twin.runtime.warning_gate import vehicle_state_problem

BAG10 = Path(__file__).resolve().parent.parent / 'bags' / 'crossing_50t_10ms.mcap'
BAG15 = BAG10.with_name('crossing_50t_15ms.mcap')


def _warnings(d):
    return [r.outputs.warning for r in d.results
            if r.outputs is not None and r.outputs.warning is not None]


def test_gate_reasons_in_order():
    """The gate's rules, each alone: a rejected latest input (position first), no fix yet,
    x beyond 200 m of the deck or non-finite, |speed| above 50 m/s; None when all hold."""
    from floating_bridge_twin.runtime.input_guard import Rejection
    ok = dict(has_vehicle=True, x_m=50.0, speed_m_s=10.0, bridge_length_m=100.5,
              last_rejected={})
    assert vehicle_state_problem(**ok) is None
    rej = Rejection(TOPIC_POSITION, 'jump', 'x 80 m is 30 m from the predicted 50 m', 1)
    t, why = vehicle_state_problem(**{**ok, 'last_rejected': {TOPIC_POSITION: rej}})
    assert t == TOPIC_POSITION and 'rejected (jump: x 80 m' in why
    assert 'no vehicle/position fix' in vehicle_state_problem(**{**ok, 'has_vehicle': False})[1]
    assert vehicle_state_problem(**{**ok, 'x_m': 300.5}) is None
    assert 'outside the plausible [-200, 300.5] m' in vehicle_state_problem(
        **{**ok, 'x_m': 6.1e8})[1]
    assert vehicle_state_problem(**{**ok, 'x_m': math.nan}) is not None
    assert vehicle_state_problem(**{**ok, 'speed_m_s': -50.5})[0] == 'vehicle/speed'


def test_warning_stale_while_vehicle_unknown_rejected_or_implausible():
    """On the twin: STALE (not OK) from the first tick while no fix has come; the assessed
    level once a fix is accepted; STALE with the rejection while the latest fix is
    rejected (a 30 m jump), back once a good fix follows; STALE when the last fix and
    speed (290 m, 40 m/s) dead-reckon the vehicle past L + 200 m = 300.5 m."""
    tw = _twin()
    d = Driver(tw)
    d.tick(20, lambda d: d.send(speed=5.0))
    ws = _warnings(d)
    assert ws and all(w.level == STALE for w in ws)
    assert 'STALE vehicle state: vehicle state unknown' in ws[-1].stale_message
    assert 'vehicle/speed' not in ws[-1].stale            # speed is fresh
    d.send(speed=5.0, x=10.0, mass=50_000.0)
    d.tick(2)
    assert _warnings(d)[-1].level == OK
    assert d.send(x=40.0) == [False]
    n = len(d.results)
    d.tick(2)
    w = _warnings(d)[-1]
    assert w.level == STALE and w.changed and 'latest vehicle/position rejected (jump' in \
        w.stale_message, w.stale_message
    assert all(r.outputs.warning is None or r.outputs.warning.level == STALE
               for r in d.results[n:])
    assert d.send(x=10.0 + 5.0 * 0.04) == [True]
    d.tick(1)
    assert _warnings(d)[-1].level == OK
    tw2 = _twin()
    d2 = Driver(tw2)
    d2.send(speed=40.0, x=290.0, mass=50_000.0)
    d2.tick(40)                                          # 290 + 40 * 0.4 = 306 m
    w = _warnings(d2)[-1]
    assert w.level == STALE and 'outside the plausible [-200, 300.5] m' in w.stale_message


def test_bag_stamps_of_another_year_are_rejected_and_never_ok():
    """The README's false all-clear on the runtime: a wall-clock twin whose clock reads
    2026 fed the 10 m/s bag with its recorded 2025 stamps (speed and mass are stamped on
    receipt, so they are fresh): every fix is rejected as stale_stamp and counted, the
    vehicle is never placed (no dead reckoning over the year), and no warning is OK:
    STALE naming the rejection."""
    tw = _twin()
    now0 = 1_797_000_000 * S
    d = Driver(tw, t_ns=now0)
    ev = read_vehicle_bag(BAG10).schedule()
    t_first = ev[0].t_ns
    it = iter(ev)
    pending = [next(it)]

    def feed(d):
        while pending and pending[0].t_ns - t_first <= d.t_ns - now0:
            e = pending.pop()
            recv = now0 + (e.t_ns - t_first)             # received now, stamped in 2025
            d.twin.on_input(e.topic, recv, e.value,
                            e.stamp_ns if e.topic == TOPIC_POSITION else recv)
            nxt = next(it, None)
            if nxt is not None:
                pending.append(nxt)
    d.tick(600, feed)                                   # 6 s: the vehicle on the deck
    n_fix = tw.received[TOPIC_POSITION]
    assert n_fix > 50 and tw.guard.counts == {(TOPIC_POSITION, 'stale_stamp'): n_fix}
    assert not tw.has_vehicle and not tw.tracker.estimate(d.t_ns).has_position
    ws = _warnings(d)
    assert ws and all(w.level == STALE for w in ws)
    assert 'latest vehicle/position rejected (stale_stamp: stamp 6.13' in ws[-1].stale_message


def _looped(events, passes, gap_ns):
    """The events of ``passes`` passes of a bag as ``play --loop`` publishes them: each
    pass shifted (log time and stamp) by the bag's duration plus ``gap_ns``."""
    dur = max(e.t_ns for e in events) - min(e.t_ns for e in events)
    return [e._replace(t_ns=e.t_ns + k * (dur + gap_ns), stamp_ns=e.stamp_ns + k * (dur + gap_ns))
            for k in range(passes) for e in events]


def test_looped_bag_restarts_the_track_cleanly():
    """Two passes of the 15 m/s bag as play --loop sends them (10 ms apart; the twin at
    20 Hz): no input is rejected (the jump from 104 m back to -29 m is off the deck at
    both ends), and in the second pass the twin's vehicle follows the bag's fixes as in
    the first (within 2 m of the bag's latest fix, checked every 0.5 s: 15 m/s over one
    0.1 s fix interval plus noise), up to mid-deck; the warning is never STALE while the
    vehicle is on the deck in either pass."""
    ev = read_vehicle_bag(BAG15).schedule()
    events = _looped(ev, 2, PERIOD)
    tw = _twin(input_events=events, input_start_ns=ev[0].t_ns, params={'rate_hz': 20.0})
    d = Driver(tw)
    fixes = [(e.t_ns - ev[0].t_ns, e.value) for e in events if e.topic == TOPIC_POSITION]
    errs, levels, passes = [], [], [0]
    x_bag = -math.inf
    while not (passes[-1] and x_bag > 50.0):
        d.tick(10, step_ns=5 * PERIOD)
        t_rel = d.t_ns - 5 * PERIOD - T0                 # the last tick's time, since t0
        x_prev, x_bag = x_bag, [x for t, x in fixes if t <= t_rel][-1]
        if x_bag < x_prev - 50.0:
            passes.append(1)
        errs.append((len(passes) - 1, abs(tw.state.vehicle_x - x_bag)))
        if 0.0 < x_bag < 100.5:
            levels += [w.level for w in _warnings(d)[-10:]]
    assert sum(tw.rejected.values()) == 0, tw.guard.counts
    assert len(passes) == 2 and max(e for _, e in errs) < 2.0, errs
    assert sum(1 for k, _ in errs if k == 1) >= 8, errs
    assert levels and STALE not in levels


def test_inputs_before_the_clock_runs_are_taken_at_the_first_tick():
    """Sim time before the first /clock (clock 0): a speed and a fix received then wait and
    are taken at the first tick as received then, so no input is rejected, the first
    warning is the assessed level (the fix placed the vehicle), and once the inputs go
    stale the warning gives their age from the first tick (2.5 s, not the 1e9 s of
    'received at time 0')."""
    tw = _twin()
    assert tw.on_input('vehicle/speed', 0, 5.0, 0) and tw.on_input(TOPIC_POSITION, 0, 10.0,
                                                                    T0 - 1_000_000)
    d = Driver(tw)
    d.tick(1)
    assert sum(tw.rejected.values()) == 0 and tw.last_input_ns['vehicle/speed'] == T0
    assert _warnings(d)[0].level == OK
    d.tick(250)
    w = _warnings(d)[-1]
    assert w.level == STALE and 'vehicle/speed 2.5 s old' in w.stale_message, w.stale_message
    assert float(dict(tw.health(d.t_ns).values)['vehicle/speed_age_s']) < 3.0
