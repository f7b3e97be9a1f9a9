"""InputGuard: each stated rule rejects what it says, at its boundary, and nothing in real data.

The boundaries are the documented constants; the independent check is the bundled
bags (realistic noise, rates, jitter and latency): fed through the guard and the
tracker exactly as the node does, not one of their messages may be rejected.
"""

import math
from pathlib import Path

import pytest

from floating_bridge_twin.runtime import input_guard as ig
from floating_bridge_twin.io.bag_input import VehicleTracker, read_vehicle_bag
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED

#: the single-vehicle bags (the convoy bags carry only convoy/vehicles, no speed/position)
BAGS = sorted(b for b in (Path(__file__).resolve().parent.parent / 'bags').glob('*.mcap')
              if not b.name.startswith('convoy_'))
S = 1_000_000_000
T0 = 100 * S


def _guard():
    return ig.InputGuard(bridge_length_m=100.5, stale_after_s=2.0)


def test_speed_and_mass_rules_at_their_boundaries():
    """Speed: |v| <= 50 m/s accepted, beyond or non-finite rejected; mass: (0, 500 t]
    accepted, 0, negative, above 500 t or non-finite rejected; each counted by reason."""
    g = _guard()
    assert g.check_speed(TOPIC_SPEED, 50.0, T0) == ''
    assert g.check_speed(TOPIC_SPEED, -50.0, T0) == ''
    assert g.check_speed(TOPIC_SPEED, 50.001, T0) == 'out_of_range'
    assert g.check_speed(TOPIC_SPEED, math.nan, T0) == 'nonfinite'
    assert g.check_speed(TOPIC_SPEED, math.inf, T0) == 'nonfinite'
    assert g.check_mass(TOPIC_MASS, 500_000.0, T0) == ''
    assert g.check_mass(TOPIC_MASS, 500_001.0, T0) == 'out_of_range'
    assert g.check_mass(TOPIC_MASS, 0.0, T0) == 'out_of_range'
    assert g.check_mass(TOPIC_MASS, -1.0, T0) == 'out_of_range'
    assert g.check_mass(TOPIC_MASS, math.nan, T0) == 'nonfinite'
    assert g.counts == {(TOPIC_SPEED, 'out_of_range'): 1, (TOPIC_SPEED, 'nonfinite'): 2,
                        (TOPIC_MASS, 'out_of_range'): 3, (TOPIC_MASS, 'nonfinite'): 1}
    assert g.total == 7
    assert g.last.topic == TOPIC_MASS and g.last.reason == 'nonfinite'


def test_position_rules_at_their_boundaries():
    """Frame 'bridge' or '' only; x within 200 m of the deck; stamp at most 0.5 s in the
    future (unless the node clock is still 0); never before the last accepted fix; within
    2 m + 5 m/s x dt of the prediction while the track is fresh, anything once it is older
    than stale_after_s."""
    g = _guard()

    def chk(x, frame='bridge', stamp=T0, now=T0, last=None, pred=math.nan):
        return g.check_position(TOPIC_POSITION, x, frame, stamp, now, last_fix_ns=last,
                                predicted_x_m=pred)
    assert chk(10.0) == '' and chk(10.0, frame='') == ''
    assert chk(10.0, frame='map') == 'wrong_frame'
    assert chk(math.nan) == 'nonfinite'
    assert chk(-200.0) == '' and chk(300.5) == ''
    assert chk(-200.01) == 'out_of_range' and chk(300.51) == 'out_of_range'
    assert chk(10.0, stamp=T0 + S // 2) == ''
    assert chk(10.0, stamp=T0 + S // 2 + 1_000_000) == 'future_stamp'
    assert chk(10.0, stamp=T0, now=0) == ''      # sim time before the first /clock
    assert chk(10.0, stamp=T0 - 1, last=T0) == 'out_of_order'
    assert chk(10.0, stamp=T0, last=T0, pred=10.0) == ''          # same stamp: accepted
    # 0.1 s after the last fix the tolerance is 2 + 5 * 0.1 = 2.5 m
    assert chk(12.49, stamp=T0 + S // 10, last=T0, pred=10.0) == ''
    assert chk(12.51, stamp=T0 + S // 10, last=T0, pred=10.0) == 'jump'
    assert chk(7.49, stamp=T0 + S // 10, last=T0, pred=10.0) == 'jump'
    # a track older than stale_after_s (2 s) is restarted by any plausible fix
    assert chk(90.0, stamp=T0 + 2 * S + 1, now=T0 + 2 * S + 1, last=T0, pred=10.0) == ''
    assert chk(90.0, stamp=T0 + 2 * S - 1, now=T0 + 2 * S, last=T0, pred=10.0) == 'jump'
    assert g.counts[(TOPIC_POSITION, 'jump')] == 3
    assert 'predicted' in g.last.detail and g.last.reason == 'jump'


@pytest.mark.parametrize('bag', BAGS, ids=[b.stem for b in BAGS])
def test_no_message_of_the_bundled_bags_is_rejected(bag):
    """Every speed, position and mass message of each bundled bag, fed in log-time order
    through the guard and then the tracker (as the node does, node clock = log time), is
    accepted: the rules leave real sensor data alone."""
    g = ig.InputGuard(bridge_length_m=100.5, stale_after_s=2.0)
    tr = VehicleTracker(default_mass_kg=50_000.0)
    last_fix = None
    for e in read_vehicle_bag(bag).schedule():
        if e.topic == TOPIC_SPEED:
            assert g.check_speed(e.topic, e.value, e.t_ns) == '', g.last
            tr.update_speed(e.t_ns, e.value)
        elif e.topic == TOPIC_MASS:
            assert g.check_mass(e.topic, e.value, e.t_ns) == '', g.last
            tr.update_mass(e.t_ns, e.value)
        else:
            pred = tr.estimate(e.stamp_ns).x_m if last_fix is not None else math.nan
            assert g.check_position(e.topic, e.value, 'bridge', e.stamp_ns, e.t_ns,
                                    last_fix_ns=last_fix, predicted_x_m=pred) == '', g.last
            tr.update_position(e.stamp_ns, e.value)
            last_fix = e.stamp_ns
    assert g.total == 0


def test_fix_stamped_far_behind_the_node_clock_is_rejected_not_dead_reckoned():
    """A fix stamped more than stale_after_s (2 s) behind the node clock is 'stale_stamp'
    (the README's case: a bag's 2025 stamps played to a wall-clock twin in 2026, which
    dead-reckoned at 10 m/s would put the vehicle ~6e8 m away); at the limit it is
    accepted; the limit follows stale_after_s; an input before the clock runs is
    'no_clock'."""
    g = _guard()

    def chk(stamp, now):
        return g.check_position(TOPIC_POSITION, 10.0, 'bridge', stamp, now, last_fix_ns=None,
                                predicted_x_m=math.nan)
    assert chk(T0 - 2 * S, T0) == ''
    assert chk(T0 - 2 * S - 1_000, T0) == 'stale_stamp'
    bag_2025, now_2026 = 1_735_689_600 * S, 1_797_000_000 * S
    assert chk(bag_2025, now_2026) == 'stale_stamp'
    assert 'stamp 6.13104e+07 s behind the node clock' in g.last.detail, g.last.detail
    g.stale_after_s = 10.0
    assert chk(T0 - 9 * S, T0) == ''
    assert g.check_clock(TOPIC_SPEED, 0) == 'no_clock' and g.check_clock(TOPIC_SPEED, 1) == ''
    assert g.counts == {(TOPIC_POSITION, 'stale_stamp'): 2, (TOPIC_SPEED, 'no_clock'): 1}


def test_a_jump_from_off_the_deck_to_off_the_deck_restarts_the_track():
    """A looped bag (105.4 m past the right end, then -19.7 m on the approach 10 ms
    later) is accepted: both fixes are off the 100.5 m deck, so no vehicle is on it on
    either side of the jump; the same jump onto the deck (to 5 m) or from it (from 95 m)
    is still 'jump'."""
    g = _guard()

    def chk(x, last_x, pred):
        return g.check_position(TOPIC_POSITION, x, 'bridge', T0 + S // 100, T0 + S // 100,
                                last_fix_ns=T0, predicted_x_m=pred, last_fix_x_m=last_x)
    assert chk(-19.7, 105.4, 105.5) == ''
    assert chk(5.0, 105.4, 105.5) == 'jump'
    assert chk(-19.7, 95.0, 95.1) == 'jump'
    assert chk(101.0, -0.5, -0.4) == ''          # over the whole deck in 10 ms: both off
    assert g.counts == {(TOPIC_POSITION, 'jump'): 2}
