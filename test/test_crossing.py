"""Crossing classes: thresholds with hysteresis, the classes of real crossings, the advice
and the column spacing that keep a crossing normal.

Bridges (coarse step 4 ms, 8 bays, so a test runs in seconds): ``reference``, the
reference pontoons (msg_config/reference_50t_coefficients.yaml) on 8 bays (wave speed 18.6 m/s);
``slow``, the same with added heave mass 10 m and added pitch inertia 20 I (wave
speed 4.15 m/s, analysis/linear.py), a bridge built to have a slow wave.
"""

import math

import pytest

from floating_bridge_twin.analysis.crossing import (CAUTION, HALT, NORMAL, RISK, ClassLimits,
                                                    ClassRule, Quantities, classify)
from floating_bridge_twin.analysis.crossing_run import (advise_speed, run_crossing,
                                                        spacing_table)
from floating_bridge_twin.analysis.linear import analyse
from floating_bridge_twin.analysis.static_table import StaticTable
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.errors import ConfigError
from floating_bridge_twin.core.model import BridgeModel

MASS = 50000.0


def _bridge(**kw):
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    return m.replace(**{'pontoons': 8, 'dt': 0.004, **kw})


@pytest.fixture(scope='module')
def reference():
    m = _bridge()
    return m, StaticTable.for_model(m, [MASS])


@pytest.fixture(scope='module')
def slow():
    m = _bridge(added_mass_coefficient=10.0, added_pitch_inertia_coefficient=20.0)
    return m, StaticTable.for_model(m, [MASS])


def test_levels_switch_at_thresholds_with_hysteresis():
    """Each quantity puts the crossing in the class of the highest threshold it reaches,
    at once; the class falls only after every quantity has stayed below the threshold
    minus its band for hold_s (a dip into the band, or a short dip, keeps it)."""
    lim = ClassLimits(hold_s=1.0)
    r = ClassRule(lim)
    seq = [(0.0, 0.039, NORMAL), (0.1, 0.040, CAUTION), (0.2, 0.035, CAUTION),
           (0.3, 0.029, CAUTION), (0.8, 0.029, CAUTION), (0.9, 0.041, CAUTION),
           (1.0, 0.020, CAUTION), (1.9, 0.020, CAUTION), (2.0, 0.020, NORMAL),
           (2.1, 0.081, RISK), (2.2, 0.150, HALT), (2.3, 0.0, HALT), (3.3, 0.0, NORMAL)]
    got = [r.update(Quantities(excess_ahead_m=e), t) for t, e, _ in seq]
    assert got == [c for _, _, c in seq]
    # a quantity where smaller is worse: freeboard 0.30 / 0.15 / 0.0 m, band 5 cm
    r = ClassRule(ClassLimits(hold_s=0.0))
    fb = [(0.31, NORMAL), (0.30, CAUTION), (0.33, CAUTION), (0.36, NORMAL), (0.15, RISK),
          (-0.01, HALT), (0.04, HALT), (0.06, RISK)]
    got = [r.update(Quantities(freeboard_m=f), i * 0.1) for i, (f, _) in enumerate(fb)]
    assert got == [c for _, c in fb]
    c, which, why = classify(Quantities(impact_rad_s=1.2, grade_percent=6.5), ClassLimits())
    assert (c, which) == (RISK, 'impact_rad_s') and 'hinge-stop impact 1.20 rad/s' in why
    with pytest.raises(ConfigError, match='crossing.freeboard_m thresholds must decrease'):
        ClassLimits(freeboard_m=(0.0, 0.15, 0.30))


def test_reference_bridge_3_ms_is_normal_and_a_faster_crossing_is_not(reference):
    """Reference pontoons, 50 t: the whole 3 m/s crossing is normal (the wave warning
    OK: dynamic excess < 4 cm, hinge impacts < 0.5 rad/s); at 6 m/s the dynamic excess
    grows (to 5.6 cm on the 15-bay bridge) and the crossing is caution (WARN)."""
    m, table = reference
    slow_run = run_crossing(m, table, 3.0, [MASS], every=10)
    assert slow_run['class'] == NORMAL, slow_run['reason']
    fast_run = run_crossing(m, table, 6.0, [MASS], every=10)
    assert fast_run['class'] >= CAUTION, fast_run
    assert fast_run['max']['excess_ahead_m'] > slow_run['max']['excess_ahead_m'] + 0.01
    assert fast_run['max']['excess_ahead_m'] >= ClassLimits().excess_ahead_m[0]


def test_slow_wave_bridge_warns_as_the_speed_nears_its_wave(slow):
    """The slow-wave bridge (4.15 m/s): 1 m/s is normal; at 3 m/s (0.72 of the wave
    speed) the dynamic excess ahead itself passes the caution threshold."""
    m, table = slow
    assert analyse(m)['wave_speed_m_s'] == pytest.approx(4.15, abs=0.05)
    ok = run_crossing(m, table, 1.0, [MASS], every=10)
    assert ok['class'] == NORMAL, ok['reason']
    warn = run_crossing(m, table, 3.0, [MASS], every=10, stop_at_class=CAUTION)
    assert warn['class'] == CAUTION and 'dynamic excess ahead' in warn['reason'], warn


def test_advised_speed_stays_normal_in_the_full_step_run(slow):
    """The offline advice on the slow-wave bridge (bisection of whole crossings at the
    4 ms step, 1.5 .. 4 m/s, tolerance 1.5 m/s) is feasible, the speed above it that the
    bisection tried is not normal, and a crossing at the advised speed with half the
    step (2 ms: the full step of the twin's own runs, not the prediction's) stays normal."""
    m, table = slow
    adv = advise_speed(m, table, MASS, floor_m_s=1.5, top_m_s=4.0, tol_m_s=1.5, every=10)
    v = adv['advised_speed_m_s']
    assert adv['feasible'] and 1.5 <= v < 4.0, adv
    above = [r for r in adv['runs'] if r['speed_m_s'] > v]
    assert above and all(r['class'] != NORMAL for r in above), adv
    fine = run_crossing(m.replace(dt=0.002), table, v, [MASS], every=20)
    assert fine['class'] == NORMAL, (v, fine['reason'])


def test_column_spacing_advice_holds_at_it_and_not_at_half(reference):
    """Three 50 t vehicles at 3 m/s on the reference pontoons: the spacing table's
    minimum spacing is the doctrine's 30.5 m (normal there), and at half of it the
    column is not normal."""
    m, table = reference
    sp = spacing_table(m, table, 3.0, MASS, 3, (15.25, 30.5), every=10)
    assert sp['min_spacing_m'] == 30.5, sp
    half = [r for r in sp['rows'] if r['spacing_m'] == 15.25][0]
    assert half['class'] != NORMAL and math.isfinite(half['max_excess_ahead_m']), half


def test_assessed_quantities_are_the_detectors_measures():
    """crossing.assess (lean, for the predictions) gives the quantities the detector's own
    deck measures give (measure_deck: grades ahead, assess_pontoons' deck and keel ends)
    on a bent, moving bridge: same grade, freeboard and keel immersion to 1e-12."""
    import numpy as np

    from floating_bridge_twin.analysis.crossing import assess, quantities_from_state
    from floating_bridge_twin.analysis.detector import measure_deck
    from floating_bridge_twin.core.engines import step
    from floating_bridge_twin.core.kinematics import chain_geometry
    from floating_bridge_twin.core.state import equilibrium_state
    m = _bridge(pontoons=5)
    st = equilibrium_state(m, vehicle_x=0.0, vehicle_speed=8.0, vehicle_mass=MASS)
    for _ in range(400):
        step(m, st)
    a = assess(m, None, st.q, st.stop_side, st.vehicle_x, MASS, 30.0, 0.2)
    kin = chain_geometry(st.q, m.pontoon_length)
    b = quantities_from_state(m, kin, measure_deck(m, st.q, st.stop_side, st.vehicle_x,
                                                   30.0, kin), math.nan, 0.2)
    assert a.grade_percent > 1.0 and math.isnan(a.excess_ahead_m)
    for key in ('grade_percent', 'freeboard_m', 'keel_depth_m', 'impact_rad_s'):
        assert getattr(a, key) == pytest.approx(getattr(b, key), abs=1e-12), key
    assert np.isfinite(a.freeboard_m) and a.freeboard_m < 1.1


def test_crossing_section_sets_the_bridges_limits_and_bad_values_are_named():
    """A scenario's ``crossing:`` section (core/crossing_limits.py) sets the bridge's class
    thresholds: the keys given replace the defaults, the others (bands given in part
    included) keep them; no section is exactly ClassLimits() and writes no section back
    (every existing YAML keeps its form); a section round-trips through to_dict (the
    advice and convoy children rebuild the model from it) and the model stays hashable.
    Bad values are ConfigErrors naming the key, the value and the unit."""
    base = _bridge()            # the coefficient reference file: no crossing section
    assert base.crossing_limits == ClassLimits() and 'crossing' not in base.to_dict()
    cfg = base.to_dict()
    cfg['crossing'] = {'excess_ahead_m': [0.07, 0.10, 0.15], 'bands': {'grade_percent': 1.0},
                       'hold_s': '1.5'}
    m = BridgeModel.from_dict(cfg)
    lim = m.crossing_limits
    assert lim.excess_ahead_m == (0.07, 0.10, 0.15) and lim.hold_s == 1.5
    assert lim.grade_percent == ClassLimits().grade_percent
    assert lim.bands['grade_percent'] == 1.0 and lim.bands['excess_ahead_m'] == 0.01
    assert BridgeModel.from_dict(m.to_dict()) == m and hash(m) == hash(m.replace())
    assert m.replace(crossing_limits=None).crossing_limits == ClassLimits()
    bad = [({'excess': [1, 2, 3]}, r"unknown key\(s\) crossing.\['excess'\]"),
           ({'excess_ahead_m': [0.07, 0.05, 0.15]},
            r'crossing.excess_ahead_m thresholds must increase from caution to halt \(m\)'),
           ({'excess_ahead_m': [0.07, 'x', 0.15]},
            r"crossing.excess_ahead_m\[1\] must be a number \(m\), got 'x'"),
           ({'freeboard_m': [0.3, 0.15]}, r'crossing.freeboard_m must be three numbers '
                                           r'\(caution, risk, halt; m\), got 2'),
           ({'impact_rad_s': 0.5}, r'crossing.impact_rad_s must be three numbers'),
           ({'grade_percent': [6, 8, True]}, r'crossing.grade_percent\[2\] must be a number'),
           ({'hold_s': -1}, r'crossing.hold_s must be >= 0 s, got -1 s'),
           ({'bands': {'impact_rad_s': -0.1}},
            r'crossing.bands.impact_rad_s must be >= 0 rad/s, got -0.1 rad/s'),
           ({'bands': {'speed': 1}}, r"crossing.bands: unknown quantity \['speed'\]"),
           ([0.07, 0.1, 0.15], r'section crossing must be a mapping')]
    for body, match in bad:
        with pytest.raises(ConfigError, match=match):
            BridgeModel.from_dict({**cfg, 'crossing': body}, source='s.yaml')


def test_run_crossing_and_the_twin_use_the_bridges_own_limits(reference):
    """run_crossing without ``limits`` classifies against model.crossing_limits (the same
    3 m/s crossing is normal under the defaults and caution on the excess once the
    scenario's caution threshold is below its excess; an explicit ``limits`` overrides the
    model's: the default bridge with the tight limits given is caution at the same step),
    and the running twin's class rule and speed advisor hold the model's limits object."""
    from floating_bridge_twin.runtime.params import MUTABLE, PARAMS
    from floating_bridge_twin.runtime.twin import Twin
    m, table = reference
    tight = m.replace(crossing_limits={'excess_ahead_m': [0.002, 0.5, 0.6]})
    base = run_crossing(m, table, 3.0, [MASS], every=10)
    assert base['class'] == NORMAL and base['max']['excess_ahead_m'] > 0.002, base
    got = run_crossing(tight, table, 3.0, [MASS], every=10, stop_at_class=CAUTION)
    assert got['class'] == CAUTION and 'dynamic excess ahead' in got['reason'], got
    assert 'caution threshold' in got['reason'] and '0.2 cm' in got['reason'], got
    over = run_crossing(m, table, 3.0, [MASS], every=10, limits=tight.crossing_limits,
                        stop_at_class=CAUTION)
    assert over['class'] == CAUTION and over['steps'] == got['steps'], (over, got)
    p = {x.name: x.default for x in PARAMS if x.name in MUTABLE}
    p['vehicle_mass'] = MASS
    twin = Twin(tight, p, sim_time=True, log=lambda level, text: None)
    assert twin.classes.limits is tight.crossing_limits
    assert twin.advisor.limits is tight.crossing_limits
