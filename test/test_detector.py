"""Detector: deck measures on hand-built deck profiles, levels with hysteresis, per-node
accumulation (issue 5)."""

import math

import numpy as np
import pytest

from floating_bridge_twin.analysis import detector as dt
from floating_bridge_twin.core.errors import ConfigError, InputError
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.state import equilibrium_state


def _q_from_pitches(model, theta):
    """Coordinates (z1 at its unloaded height, th1, a2..aN) giving absolute pitches theta."""
    q = equilibrium_state(model, vehicle_mass=0.0).q.copy()
    q[1] = theta[0]
    q[2:] = np.diff(theta)
    return q


@pytest.mark.parametrize('hinge_height', [1.2, 0.6])
def test_hand_built_bump_uplift_location_grade(hinge_height):
    """A bump built by hand: pontoon 2 rises at angle b, pontoon 3 falls back, so node 2
    stands l sin(b) above the others (deck on the hinge line), or l sin(b) - e (1 - cos b)
    with the deck e above the hinge line; the detector finds that height at deck
    abscissa 2 l, and a vehicle on pontoon 2 meets a grade of +100 tan(b) (uphill)."""
    m = BridgeModel(pontoons=6, hinge_height=hinge_height, hinge_play=None)
    l, b = m.pontoon_length, 0.02
    e = m.pontoon_depth - hinge_height
    q = _q_from_pitches(m, np.array([0.0, -b, b, 0.0, 0.0, 0.0]))
    meas = dt.measure_deck(m, q, np.zeros(5), 1.5 * l, 30.0)
    expect = l * math.sin(b) - e * (1.0 - math.cos(b))
    assert meas.uplift_m == pytest.approx(expect, abs=1e-12)
    assert meas.uplift_x_m == pytest.approx(2 * l, abs=1e-12) and meas.uplift_node == 2
    assert meas.grade_percent == pytest.approx(100 * math.tan(b), rel=1e-12)
    assert meas.max_grade_ahead_percent == pytest.approx(100 * math.tan(b), rel=1e-12)
    # a short look-ahead ends on the rising slope: uplift at the window's end, 0.3 l ahead
    short = dt.measure_deck(m, q, np.zeros(5), 1.5 * l, 0.3 * l)
    z_end = 0.8 * l * math.sin(b) + e * (math.cos(b) - 1.0)
    assert short.uplift_m == pytest.approx(z_end, abs=1e-12)
    assert short.uplift_x_m == pytest.approx(1.8 * l, abs=1e-12)
    # vehicle past the bump: nothing ahead rises
    past = dt.measure_deck(m, q, np.zeros(5), 3.2 * l, 30.0)
    assert past.uplift_m == pytest.approx(0.0, abs=1e-12) and past.grade_percent == 0.0


def test_emerged_awash_and_stops():
    """Lifting the bridge by more than the draft puts every keel above the water line;
    sinking it by more than the freeboard puts every deck end under it; the hinges at
    their stops are those with a nonzero stop side (reported by node index)."""
    m = BridgeModel(pontoons=5)
    q = equilibrium_state(m, vehicle_mass=0.0).q
    up = q.copy()
    up[0] += m.draft + 0.01
    a = dt.measure_deck(m, up, np.zeros(4), math.nan, 30.0)
    assert a.emerged.tolist() == [0, 1, 2, 3, 4] and a.awash.size == 0
    down = q.copy()
    down[0] -= m.pontoon_depth - m.draft + 0.01
    b = dt.measure_deck(m, down, np.array([0, 1, 0, -1], np.int8), math.nan, 30.0)
    assert b.awash.size == 5 and b.emerged.size == 0
    assert b.hinges_at_stops.tolist() == [2, 4]
    level = dt.measure_deck(m, q, np.zeros(4), 0.0, 30.0)
    assert level.emerged.size == 0 and level.awash.size == 0


def test_levels_switch_at_thresholds_with_plain_hysteresis():
    """hold_s = 0: rise at the thresholds, fall only below 80 % of the current level's
    threshold (the sequence of the provisional rule it replaces)."""
    cfg = dt.DetectorConfig(0.05, 0.15, 30.0, hold_s=0.0, release_fraction=0.8)
    level, since, out = dt.OK, None, []
    for i, v in enumerate((0.0, 0.0501, 0.041, 0.039, 0.1501, 0.121, 0.119, 0.039)):
        level, since = dt.level_rule(level, v, since, float(i), cfg)
        out.append(level)
    assert out == [dt.OK, dt.WARN, dt.WARN, dt.OK, dt.ERROR, dt.ERROR, dt.WARN, dt.OK]


def test_hold_time_stops_flicker_on_an_oscillating_wave():
    """An uplift oscillating at 1 Hz between 0 and 6 cm (warn 5 cm): without a hold the
    level flickers every period; with a 2 s hold it rises once and stays WARN, and
    falls to OK exactly 2 s after the last sample above the release level."""
    t = np.arange(0.0, 10.0, 0.01)
    wave = np.where(t < 6.0, 0.06 * np.abs(np.sin(math.pi * t)), 0.0)

    def run(hold):
        cfg = dt.DetectorConfig(0.05, 0.15, 30.0, hold_s=hold)
        level, since, out = dt.OK, None, []
        for ti, v in zip(t, wave):
            level, since = dt.level_rule(level, v, since, ti, cfg)
            out.append(level)
        return np.array(out)
    flick = run(0.0)
    assert np.count_nonzero(np.diff(flick)) >= 10
    held = run(2.0)
    changes = np.flatnonzero(np.diff(held)) + 1
    assert len(changes) == 2 and held[changes[0]] == dt.WARN and held[changes[1]] == dt.OK
    last_above = t[(wave >= 0.8 * 0.05)].max()
    first_below = t[(t > last_above)][0]
    assert t[changes[1]] == pytest.approx(first_below + 2.0, abs=1e-9)


def test_detector_per_node_accumulation_equals_simulate():
    """Stepping the core by hand with the detector updated after every step gives the
    same per-node accumulation as simulate's tracker (same definition, section 8)."""
    m = BridgeModel(pontoons=4, dt=0.002, vehicle_speed=8.0)
    res = simulate(m, duration_s=1.5, keep_history=False)
    st = equilibrium_state(m)
    det = dt.WaveDetector(dt.DetectorConfig(hold_s=1.0))
    det.update(m, st.q, st.stop_side, st.vehicle_x, st.t)
    for _ in range(res.summary['run']['steps']):
        step(m, st)
        a = det.update(m, st.q, st.stop_side, st.vehicle_x, st.t)
    want = [n['accumulation_m'] for n in res.summary['nodes']]
    np.testing.assert_allclose(a.node_accumulation_m, want, rtol=0, atol=1e-15)
    assert a.lookahead_m == 30.0 and a.level in (dt.OK, dt.WARN, dt.ERROR)


def test_config_errors_name_the_field():
    with pytest.raises(ConfigError, match='warn_m'):
        dt.DetectorConfig(0.2, 0.15)
    with pytest.raises(ConfigError, match=r'detector\.hold_s.*s'):
        dt.DetectorConfig(hold_s=-1.0)
    with pytest.raises(InputError, match='t_s'):
        m = BridgeModel(pontoons=2)
        dt.WaveDetector().update(m, equilibrium_state(m).q, np.zeros(1), 0.0, math.nan)
