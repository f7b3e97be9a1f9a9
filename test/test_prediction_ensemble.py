"""The speed advice on ensembles (analysis/prediction_ensemble.py, prediction._advise_gen)
against the one-prediction-at-a-time path.

Independent side: ``prediction._predict_gen`` (the core step per speed, then
``detector.deck_uplift_ahead``, ``AccumulationTracker``, ``ImpactMonitor``,
``crossing.assess`` with ``split`` and ``classify``, all Python) and ``_bisect_gen``, the
bisection the ensemble search replaced. The compiled kernel shares only the core step
with them (itself bit-equal to ``fast.step``, test_ensemble).

Tolerances: the kernel's sin/cos (libm through numba) and numpy's may differ in the last
bit, so measured uplifts agree to 1e-12 m (not bit for bit); classes, reasons and steps
exactly. The advice: the ensemble search and the bisection both return a simulated good
speed with a simulated bad one at most tol above it, so under a monotone outcome (good
below a critical speed, bad above) they agree within tol; on these cases they do. The
ensemble kernel takes the coefficient water only, so the bridge is
``reference_50t_coefficients.yaml`` (the default ``reference_50t.yaml`` is bem).
"""

import numpy as np
import pytest

from floating_bridge_twin.analysis import prediction as P
from floating_bridge_twin.analysis.crossing import NORMAL, ClassLimits
from floating_bridge_twin.analysis.prediction import run_to_end
from floating_bridge_twin.analysis.prediction_ensemble import predict_members
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.engines import fast, warm
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

REF = 'msg_config/reference_50t_coefficients.yaml'


@pytest.fixture(scope='module')
def bridge():
    """N = 6 reference bridge, its static table for the 50 t vehicle, and two states:
    entering, and 1 s into a 9 m/s crossing (a wave ahead, stops engaged)."""
    warm.warm_up()
    m = BridgeModel.from_yaml(REF).replace(pontoons=6)
    tbl = P.table_for(m, m.vehicle_mass)
    st_in = equilibrium_state(m, vehicle_x=-2.0, vehicle_speed=9.0)
    st_on = simulate(m, speed_m_s=9.0, duration_s=1.0, keep_history=False).final_state
    return m, tbl, st_in, st_on


def test_ensemble_members_equal_one_prediction_per_speed(bridge):
    """Five speeds as ensemble members (none dropped), with crossing classes and the static
    table: each member's accumulation, where and when, per-node accumulation, end position,
    steps, class and reason equal _predict_gen's prediction at that speed (uplifts to
    1e-12 m); the horizon reaches classes above normal (so the class path is exercised)."""
    m, tbl, _, st = bridge
    lim = ClassLimits(excess_ahead_m=(0.01, 0.03, 0.06))
    speeds = [2.0, 5.0, 9.0, 12.0, 16.0]
    got = run_to_end(predict_members(m, st, speeds, 0.8, 30.0, 0.004, tbl, lim, keep=range(5)))
    classes = []
    for v, g in zip(speeds, got):
        p = run_to_end(P._predict_gen(m, st, v, 0.8, 30.0, 0.004, tbl, lim))
        assert g['steps'] == p.steps == 200
        assert g['crossing_class'] == p.crossing_class and g['reason'] == p.reason, v
        assert g['accumulation_m'] == pytest.approx(p.accumulation_m, abs=1e-12)
        assert g['in_s'] == p.in_s and g['x_m'] == pytest.approx(p.x_m, abs=1e-9)
        np.testing.assert_allclose(g['node_accumulation_m'], p.node_accumulation_m,
                                   rtol=0, atol=1e-12)
        assert g['vehicle_x_end_m'] == p.vehicle_x_end_m
        classes.append(p.crossing_class)
    assert min(classes) == NORMAL and max(classes) > NORMAL, classes


@pytest.mark.parametrize('case', ['entering-accumulation', 'on-classes', 'on-accumulation'])
def test_ensemble_advice_agrees_with_the_bisection_within_tol(bridge, case):
    """Advice by ensembles (ADVICE_MEMBERS per level) and by the old bisection from the same
    state: same feasibility, advised speeds within tol_m_s, the top's prediction identical;
    and the ensemble advice's own guarantee checked on its predictions: the advised speed
    was simulated good and a simulated bad speed lies at most tol above it."""
    m, tbl, st_in, st_on = bridge
    tol = 0.25
    if case == 'entering-accumulation':
        st, thr, table, lim = st_in, 0.03, None, None
    elif case == 'on-classes':
        st, thr, table, lim = st_on, 0.05, tbl, ClassLimits(excess_ahead_m=(0.02, 0.04, 0.08))
    else:
        st, thr, table, lim = st_on, 0.04, None, None
    args = P._advice_args(m, st, thr, 1.0, 14.0, 1.0, 30.0, 0.004, tol, 0.002, table, lim)
    ens = run_to_end(P._advise_gen(*args))
    bis = run_to_end(P._bisect_gen(*args))
    assert ens.feasible == bis.feasible
    assert abs(ens.advised_speed_m_s - bis.advised_speed_m_s) <= tol, (ens, bis)
    assert ens.predicted_at_current_m == bis.predicted_at_current_m
    assert ens.advised_speed_m_s < 14.0                   # the search really ran
    good = (lambda p: p.crossing_class == NORMAL) if lim is not None else \
        (lambda p: p.accumulation_m < thr - 0.002)
    by_speed = {p.speed_m_s: p for p in ens.predictions}
    assert good(by_speed[ens.advised_speed_m_s]) == ens.feasible
    if ens.feasible:
        bad_above = [v for v, p in by_speed.items() if not good(p)
                     and ens.advised_speed_m_s < v <= ens.advised_speed_m_s + tol + 1e-12]
        assert bad_above, sorted(by_speed)


def test_reference_engine_takes_the_same_search_one_prediction_at_a_time(bridge):
    """A model the ensemble kernel cannot step (engine: reference) gets the same search
    with one prediction at a time: the same candidate speeds (the top, then the floor and
    its grid) and the same advice as the fast engine (the engines differ by round-off
    only, test_fast_step); short horizon, the wave already ahead: the floor, infeasible."""
    m, _, _, st_on = bridge
    kw = dict(threshold_m=0.02, floor_m_s=1.0, top_m_s=14.0, horizon_s=0.2, dt_s=0.004,
              tol_m_s=5.0)
    a_fast = P.advise(m, st_on, **kw)
    a_ref = P.advise(m.replace(engine='reference'), st_on, **kw)
    assert a_fast.evaluations == 1 + P.ADVICE_MEMBERS and not a_fast.feasible
    assert (a_ref.advised_speed_m_s, a_ref.feasible) == (a_fast.advised_speed_m_s, False)
    assert [p.speed_m_s for p in a_ref.predictions] == [p.speed_m_s for p in a_fast.predictions]
    assert a_ref.predicted_at_current_m == pytest.approx(a_fast.predicted_at_current_m,
                                                         abs=1e-9)
