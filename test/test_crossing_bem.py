"""Crossing classes on the reference bridge under the BEM water (issue 13's demonstration
under issue 12's water model; docs/validation.md section 0c).

The whole 15-bay reference bridge as the default scenario has it (msg_config/
reference_50t.yaml: hydro.model bem with the shipped deep-water database; a database
does not shrink to fewer bays), 50 t, the 4 ms step of the predictions. Measured (1 ms and
4 ms agree to 0.1 mm at 3 m/s): the largest dynamic excess ahead is 5.8, 6.4, 6.0, 7.3,
8.0, 11.6 and 18.5 cm at 2, 3, 4, 5, 6, 9 and 15 m/s, against 2.7-3.4 cm at 3 m/s under
the coefficient model from which the default 4 cm caution threshold was set: under bem
a 3 m/s crossing is caution on the excess with the default thresholds, and the
thresholds that make it normal (caution 7 cm) would never warn on test_crossing.py's
slow-wave coefficient bridge (its excess peaks at 4.7 cm). This test holds the measured
facts the README's threshold note rests on.
"""

import pytest

from floating_bridge_twin.analysis.crossing import CAUTION, NORMAL, ClassLimits, classify
from floating_bridge_twin.analysis.crossing_run import run_crossing
from floating_bridge_twin.analysis.static_table import StaticTable
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel

MASS = 50000.0
#: the thresholds under which the bem bridge's 3 m/s crossing is normal (README note)
BEM_LIMITS = ClassLimits(excess_ahead_m=(0.07, 0.10, 0.15))


@pytest.fixture(scope='module')
def bem():
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t.yaml').replace(dt=0.004)
    assert m.hydro_model == 'bem'
    # a quarter-pontoon grid (the default eighth moves the 3 m/s peak by 0.08 cm)
    return m, StaticTable.for_model(m, [MASS], per_pontoon=4)


def test_bem_reference_3_ms_excess_sits_between_the_thresholds_and_grows_by_6_ms(bem):
    """3 m/s under bem: the largest dynamic excess ahead is above the default caution
    threshold (4 cm: with the default thresholds the crossing's maxima classify as
    caution, on the excess) and below 7 cm, so with caution at 7 cm the whole crossing
    is normal (hinge impacts, grade, freeboard and keel immersion normal too); at 6 m/s
    the excess grows (by 0.8 cm by its first caution, to 8.0 cm over the crossing) and
    passes 7 cm: caution or worse (WARN) on the excess itself."""
    m, table = bem
    ok = run_crossing(m, table, 3.0, [MASS], every=10, limits=BEM_LIMITS)
    assert ok['class'] == NORMAL, ok['reason']
    e3 = ok['max']['excess_ahead_m']
    assert ClassLimits().excess_ahead_m[0] < e3 < BEM_LIMITS.excess_ahead_m[0], e3
    c, which, why = classify(ok['quantities'], ClassLimits())
    assert (c, which) == (CAUTION, 'excess_ahead_m'), why
    fast = run_crossing(m, table, 6.0, [MASS], every=10, limits=BEM_LIMITS,
                        stop_at_class=CAUTION)
    assert fast['class'] >= CAUTION and 'dynamic excess ahead' in fast['reason'], fast
    assert fast['max']['excess_ahead_m'] > e3 + 0.005
