"""Prediction and speed advice against what then happens (issue 5).

"What then happens" is the simulation run on from the same state at the model's own
step (1 ms) and constant speed, measuring the same quantity after every step; the
prediction uses the node's coarser step (4 ms). Stated tolerance: 2 mm, which is
also the advice's default margin.
"""

import math

import numpy as np
import pytest

from floating_bridge_twin.analysis.detector import deck_uplift_ahead
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.kinematics import kinematics
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.prediction import ADVICE_MEMBERS, AdviceJob, advise, predict
from floating_bridge_twin.runtime.advisor import SpeedAdvisor
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.state import equilibrium_state

TOL_M = 0.002
REF = 'msg_config/reference_50t_coefficients.yaml'


def _what_happens(model, state, speed, horizon_s, lookahead_m=30.0):
    """Run on at model.dt and constant speed; largest deck uplift ahead seen, and where."""
    st = state.copy()
    st.vehicle_speed, st.vehicle_accel = speed, 0.0
    best, where = 0.0, math.nan
    for _ in range(int(round(horizon_s / model.dt))):
        step(model, st)
        kin = kinematics(st.q, st.dq, model.pontoon_length)
        up, x, _ = deck_uplift_ahead(model, kin.theta, kin.node_z, st.vehicle_x,
                                     st.vehicle_x + lookahead_m)
        if up > best:
            best, where = up, x
    return best, where, st


def test_prediction_matches_the_continued_run():
    """From a state 1.5 s into a 10 m/s crossing, the 2 s prediction at a 4 ms step gives the
    largest uplift ahead, its place and the vehicle's end position as the 1 ms run that
    follows does, within 2 mm (place: within one pontoon); the state is not modified."""
    m = BridgeModel.from_yaml(REF)
    st = simulate(m, speed_m_s=10.0, duration_s=1.5, keep_history=False).final_state
    q0 = st.q.copy()
    p = predict(m, st, horizon_s=2.0, dt_s=0.004)
    got, where, end = _what_happens(m, st, 10.0, 2.0)
    assert got > 0.02                               # a real hill, not a zero-vs-zero check
    assert p.accumulation_m == pytest.approx(got, abs=TOL_M)
    assert abs(p.x_m - where) <= m.pontoon_length
    assert p.vehicle_x_end_m == pytest.approx(end.vehicle_x, abs=1e-9)
    np.testing.assert_array_equal(st.q, q0)
    assert p.steps == 500 and p.horizon_s == pytest.approx(2.0)


def test_advised_speed_keeps_the_accumulation_below_the_threshold():
    """A 50 t vehicle 5 m before the bridge: entering fast raises a bigger hill within 3 s
    than entering slowly. With the threshold half-way between the predictions at the
    floor and at the current speed, the advice is a speed in between, and driving it
    (1 ms run) keeps the uplift ahead below the threshold while the current speed
    exceeds it."""
    m = BridgeModel.from_yaml(REF)
    st = equilibrium_state(m, vehicle_x=-5.0, vehicle_speed=15.0)
    floor = 3.0
    lo = predict(m, st, speed_m_s=floor, horizon_s=3.0).accumulation_m
    hi = predict(m, st, speed_m_s=15.0, horizon_s=3.0).accumulation_m
    assert hi - lo > 0.02
    thr = 0.5 * (lo + hi)
    a = advise(m, st, threshold_m=thr, floor_m_s=floor, horizon_s=3.0, dt_s=0.004)
    assert a.feasible and floor <= a.advised_speed_m_s < 15.0
    assert a.predicted_at_current_m > thr > a.predicted_at_advised_m + 0.002
    got_adv, _, _ = _what_happens(m, st, a.advised_speed_m_s, 3.0)
    got_cur, _, _ = _what_happens(m, st, 15.0, 3.0)
    assert got_adv < thr < got_cur


def test_advice_when_safe_or_hopeless():
    """Below the threshold at the current speed the advice is the current speed; when even
    the floor is predicted above it, the floor with feasible False."""
    m = BridgeModel.from_yaml(REF).replace(pontoons=6)
    st = equilibrium_state(m, vehicle_x=-2.0, vehicle_speed=6.0)
    safe = advise(m, st, threshold_m=1.0, horizon_s=1.0, dt_s=0.004)
    assert safe.feasible and safe.advised_speed_m_s == 6.0 and safe.evaluations == 1
    st2 = simulate(m, speed_m_s=6.0, duration_s=1.5, keep_history=False).final_state
    now = predict(m, st2, horizon_s=0.5, dt_s=0.004).accumulation_m
    assert now > 0.01
    bad = advise(m, st2, threshold_m=0.5 * now, floor_m_s=1.0, horizon_s=0.5, dt_s=0.004,
                 margin_m=0.0)
    assert not bad.feasible and bad.advised_speed_m_s == 1.0
    assert bad.evaluations == 1 + ADVICE_MEMBERS     # the top, then the floor and its grid


def test_time_sliced_job_equals_one_shot_and_advisor_ticks():
    """Running the advice a few steps at a time gives exactly the one-shot result; the
    advisor starts a new job from a copy of the live state after each result."""
    m = BridgeModel.from_yaml(REF).replace(pontoons=6)
    st = equilibrium_state(m, vehicle_x=-2.0, vehicle_speed=8.0)
    kw = dict(threshold_m=0.03, floor_m_s=2.0, horizon_s=0.6, dt_s=0.004)
    one = advise(m, st, **kw)
    job = AdviceJob(m, st, **kw)
    calls = 0
    while job.run(37) is None:
        calls += 1
    assert calls > 3 and job.result.advised_speed_m_s == one.advised_speed_m_s
    assert job.result.predicted_at_advised_m == one.predicted_at_advised_m
    adv = SpeedAdvisor(threshold_m=0.03, floor_m_s=2.0, horizon_s=0.6, dt_s=0.004)
    res = None
    for _ in range(1000):
        res = adv.tick(m, st, wall_budget_s=1.0, max_steps=50)
        if res is not None:
            break
    assert res is not None and res.advised_speed_m_s == one.advised_speed_m_s
    assert adv.age_s(st.t + 1.0) == pytest.approx(1.0)


def test_job_never_starts_a_step_past_its_budget():
    """AdviceJob.run starts no step that its running mean step time says would end past
    the budget: with a budget of half a mean step (or 0) it takes no step, with a huge
    one exactly max_steps; SpeedAdvisor carries the mean into its next job, so a fresh
    job given less than one mean step takes none either (the old check after the step
    took one)."""
    m = BridgeModel.from_yaml(REF).replace(pontoons=6)
    st = equilibrium_state(m, vehicle_x=-2.0, vehicle_speed=8.0)
    kw = dict(threshold_m=0.03, floor_m_s=2.0, horizon_s=0.6, dt_s=0.004)
    job = AdviceJob(m, st, **kw)
    assert math.isnan(job.mean_step_s)
    assert job.run(5) is None and job.steps == 5 and job.mean_step_s > 0.0
    for budget in (0.0, 0.5 * job.mean_step_s, 1e-12):
        job.run(1000, wall_budget_s=budget)
        assert job.steps == 5, budget
    job.run(50, wall_budget_s=1e6)
    assert job.steps == 55 and job.step_s_n == 55
    adv = SpeedAdvisor(**kw)
    adv.tick(m, st, wall_budget_s=1e6, max_steps=20)
    assert adv.job.steps == 20
    adv.reset()
    adv.tick(m, st, wall_budget_s=0.5 * adv._step_s[0] / adv._step_s[1])
    assert adv.job is not None and adv.job.steps == 0
    adv.tick(m, st, wall_budget_s=0.0)
    assert adv.job.steps == 0


def test_bad_arguments_name_themselves():
    m = BridgeModel(pontoons=3)
    st = equilibrium_state(m)
    with pytest.raises(InputError, match='horizon_s'):
        predict(m, st, horizon_s=-1.0)
    with pytest.raises(InputError, match='threshold_m'):
        advise(m, st, threshold_m=float('nan'))
    with pytest.raises(InputError, match='margin_m'):
        advise(m, st, threshold_m=0.01, margin_m=0.02)


def test_node_advisor_and_warning_keys():
    """The node's path without spinning: the advisor returns nan (nothing to publish)
    until an advice exists and with no vehicle, then the advice (never above the current
    speed);
    the warning message carries the prediction keys and the speed / wave-speed ratio."""
    from floating_bridge_twin.core.engines.warm import warm_up
    from floating_bridge_twin.ros import convert as rc
    from floating_bridge_twin.runtime.wave_detector import WaveDetector
    warm_up()    # a first step that compiles the kernels would set the job's mean step time
    m = BridgeModel.from_yaml(REF).replace(pontoons=6)
    st = equilibrium_state(m, vehicle_x=-2.0, vehicle_speed=8.0)
    adv = SpeedAdvisor(threshold_m=0.03, floor_m_s=2.0, horizon_s=0.6, dt_s=0.004)
    assert math.isnan(adv.advised_speed(m, st, 8.0, False, 1.0)) and adv.job is None
    first = adv.advised_speed(m, st, 8.0, True, 1.0, max_steps=10)
    assert math.isnan(first) and adv.last is None
    assert adv.keys(st.t) == {'advice_available': False}
    want = advise(m, st, threshold_m=0.03, floor_m_s=2.0, horizon_s=0.6, dt_s=0.004)
    v = first
    for _ in range(1000):
        v = adv.advised_speed(m, st, 8.0, True, 1.0, max_steps=50)
        if adv.last is not None:
            break
    assert v == min(want.advised_speed_m_s, 8.0)
    det = WaveDetector(0.03, 0.1, 30.0, hold_s=2.0)
    a = det.update(m, st.q, st.stop_side, st.vehicle_x, True, t_s=st.t, speed_m_s=8.0)
    c = det.wave_speed_m_s(m)
    assert 5.0 < c < 40.0 and a.wave_speed_ratio == pytest.approx(8.0 / c)
    msg = rc.wave_warning_msg(a, 0, advised_speed_m_s=v, extra=adv.keys(st.t))
    kv = {x.key: x.value for x in msg.status[0].values}
    assert kv['advice_available'] == 'True' and float(kv['advised_speed_m_s']) == pytest.approx(v)
    assert float(kv['predicted_accumulation_m']) == pytest.approx(want.predicted_at_current_m,
                                                                  rel=1e-5)
    assert 'wave_speed_ratio' in kv and 'max_grade_ahead_percent' in kv
