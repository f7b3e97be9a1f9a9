"""Crossing classes on the reference bridge under the BEM water (issue 13's demonstration
under issue 12's water model; docs/validation.md section 0c).

The whole 15-bay reference bridge with the shipped deep-water database
(msg_config/reference_50t.yaml, the default; a database does not shrink to
fewer bays), 50 t, the 4 ms step of the predictions (1 ms and 4 ms agree to 0.1 mm at
3 m/s). The scenario carries its own class thresholds (``crossing: {excess_ahead_m:
[0.07, 0.10, 0.15]}``): measured on this test's quarter-pontoon static table, the
largest dynamic excess ahead is 5.8, 6.3, 6.0, 7.3, 8.0 and 11.8 cm at 2, 3, 4, 5, 6 and
9 m/s (the default eighth-pontoon table: 5.8, 6.4, 6.0, 7.3, 8.0, 11.6 cm): below the 4.86 m/s wave speed a lag of
the heavily water-loaded, radiation-damped bridge (5.4-6.0 cm over the bridge from 2 to
4 m/s), growing again past it. The default 4 cm caution threshold was set on the
coefficient model (3.4 cm at 3 m/s) and would put every bem crossing from 1 m/s on in
caution; caution at 7 cm sits between the plateau and the growth. The slow-wave
coefficient bridge of test_crossing.py keeps the default 4 cm (its excess peaks at
4.6 cm at 3 m/s and falls past its wave speed), so no one bare threshold serves both:
the limits are the bridge's (docs/validation.md section 0c).
"""

import pytest

from floating_bridge_twin.analysis.crossing import CAUTION, NORMAL, ClassLimits, classify
from floating_bridge_twin.analysis.crossing_run import advise_speed, run_crossing
from floating_bridge_twin.analysis.static_table import StaticTable
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel

MASS = 50000.0


@pytest.fixture(scope='module')
def bem():
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t.yaml').replace(dt=0.004)
    assert m.hydro_model == 'bem'
    # a quarter-pontoon grid (the default eighth moves the 3 m/s peak by 0.08 cm)
    return m, StaticTable.for_model(m, [MASS], per_pontoon=4)


def test_bem_reference_3_ms_is_normal_5_ms_warns_and_the_advice_holds(bem):
    """With the scenario's own thresholds (no limits passed: model.crossing_limits, from
    its crossing section) the offline advice (whole full-step crossings, 3 .. 5 m/s,
    tolerance 1 m/s) is feasible at 4 m/s, and its runs are the demonstration:
    - 3 m/s: normal (OK) over the whole crossing (grade, freeboard, keel immersion and
      hinge impacts normal too), with a largest excess above the default 4 cm caution
      threshold (so under ClassLimits() its maxima are caution, on the excess: why the
      bem bridge carries its own limits) and below 7 cm;
    - 5 m/s, past the wave speed where the excess grows: caution (WARN) on the dynamic
      excess itself, above the 3 m/s run's largest excess;
    - 4 m/s, the advised speed: normal over the whole crossing (the full-step run the
      advice rests on ran to the end: every vehicle position up to the far end).
    And 6 m/s: caution on the excess, by more than 0.5 cm above the 3 m/s excess."""
    m, table = bem
    lim = m.crossing_limits
    assert lim.excess_ahead_m == (0.07, 0.10, 0.15) and lim.impact_rad_s == (0.5, 1.0, 2.0)
    adv = advise_speed(m, table, MASS, floor_m_s=3.0, top_m_s=5.0, tol_m_s=1.0, every=10)
    by = {r['speed_m_s']: r for r in adv['runs']}
    assert sorted(by) == [3.0, 4.0, 5.0], sorted(by)
    assert adv['feasible'] and adv['advised_speed_m_s'] == 4.0, adv['reason']
    ok = by[3.0]
    assert ok['class'] == NORMAL and ok['reason'] == 'normal throughout', ok['reason']
    assert ok['simulated_s'] * 3.0 >= m.bridge_length
    e3 = ok['max']['excess_ahead_m']
    assert ClassLimits().excess_ahead_m[0] < e3 < lim.excess_ahead_m[0], e3
    c, which, why = classify(ok['quantities'], ClassLimits())
    assert (c, which) == (CAUTION, 'excess_ahead_m'), why
    warn = by[5.0]
    assert warn['class'] == CAUTION and 'dynamic excess ahead' in warn['reason'], warn['reason']
    assert warn['max']['excess_ahead_m'] >= lim.excess_ahead_m[0] > e3
    at = by[4.0]
    assert at['class'] == NORMAL and at['simulated_s'] * 4.0 >= m.bridge_length, at['reason']
    fast = run_crossing(m, table, 6.0, [MASS], every=10, stop_at_class=CAUTION)
    assert fast['class'] >= CAUTION and 'dynamic excess ahead' in fast['reason'], fast
    assert fast['max']['excess_ahead_m'] > e3 + 0.005
