"""The live filter's catch-up (runtime/assimilation.py CatchUp, issue 14 items 4 and 7): a
request with a backlog is analysed less often and the posterior still reaches its newest
reading; without backlog nothing changes; the interval steps back to the configured one;
the node's diagnostics carry it. The ensemble kernel takes the coefficient water only:
the prior is ``reference_50t_coefficients.yaml``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
from floating_bridge_twin.analysis.estimation.experiment import readings_table
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.runtime.assimilation import (CATCH_UP_ENTER_S, CATCH_UP_LEAVE_S,
                                                       CATCH_UP_MAX_GAP_S, CatchUp,
                                                       SensorAssimilator)
from floating_bridge_twin.runtime.assimilation_worker import Batch, VehicleHistory, apply_batch

SECONDS = 3.4


@pytest.fixture(scope='module')
def case():
    """5 pontoons, IMUs on 0 and 4 (no GNSS: every analysis is on the IMU schedule), a
    40 t truth against a 30 t prior, 3.4 s, 5 % of the messages lost."""
    prior = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        pontoons=5, vehicle_speed=6.0, vehicle_start_x=-1.0, vehicle_mass=30000.0)
    layout = SensorLayout(imu_pontoons=(0, 4), dropout_probability=0.05)
    truth = run_truth(prior.replace(vehicle_mass=40000.0), layout, seed=5, duration_s=SECONDS)
    t, y = readings_table(layout, truth.imu)
    return prior, layout, t, y


def _vehicle(t):
    return -1.0 + 6.0 * t, 6.0


def _batch(layout, t, y, lo, hi):
    """The IMU messages of readings lo..hi-1 and the clock 25 ms after reading hi-1 (the
    20 ms latency window and half a slot: reading hi-1 is ready, hi is not)."""
    msgs = [('imu', float(t[k]), p, *map(float, y[k, 3 * j:3 * j + 3]))
            for k in range(lo, hi) for j, p in enumerate(layout.imu_pontoons)
            if np.isfinite(y[k, 3 * j])]
    now = float(t[hi - 1]) + 0.025
    return Batch(msgs, [(0.0, *_vehicle(0.0))], now, 0.05, 30.0, _vehicle(now)[0])


def _run(prior, layout, t, y, catch_up, plan):
    """An assimilator fed requests ending at the reading counts ``plan``; the snapshots."""
    sa = SensorAssimilator(prior, layout, EstimatorSettings(members=6, seed=2),
                           vehicle_x_m=-1.0, vehicle_speed_m_s=6.0, catch_up=catch_up)
    hist, lo, snaps = VehicleHistory(), 0, []
    for hi in plan:
        snaps.append(apply_batch(sa, hist, _batch(layout, t, y, lo, hi))[0])
        lo = hi
    return sa, snaps


def test_policy_steps_up_to_the_cap_holds_and_steps_back():
    """CatchUp alone, on backlogs (s): each request above CATCH_UP_ENTER_S doubles the
    interval (5 -> 10 -> 20 readings at 100 Hz), never past CATCH_UP_MAX_GAP_S = 0.2 s
    between analyses (20, not 40); between the bounds it holds; each request under
    CATCH_UP_LEAVE_S halves it, back to the configured 5 and no lower. At 400 Hz the
    cap is 80 readings; a configured interval already past the cap is kept. Disabled,
    it stays at 5 whatever the backlog; a non-bool switch is refused."""
    c = CatchUp(5, 100.0)
    assert CATCH_UP_MAX_GAP_S == 0.2
    up = [c.update(3.0) for _ in range(4)]
    assert up == [10, 20, 20, 20]
    mid = 0.5 * (CATCH_UP_ENTER_S + CATCH_UP_LEAVE_S)
    assert [c.update(mid) for _ in range(3)] == [20, 20, 20]
    assert [c.update(0.01) for _ in range(4)] == [10, 5, 5, 5]
    assert c.update(CATCH_UP_ENTER_S) == 5                   # the bound itself: no step
    fast = CatchUp(5, 400.0)
    assert [fast.update(1.0) for _ in range(5)] == [10, 20, 40, 80, 80]
    assert CatchUp(50, 100.0).update(3.0) == 50              # 0.5 s configured: kept
    off = CatchUp(5, 100.0, enabled=False)
    assert [off.update(b) for b in (3.0, 3.0, 0.0)] == [5, 5, 5]
    with pytest.raises(InputError, match='catch_up'):
        CatchUp(5, 100.0, enabled='yes')


def test_backlog_is_caught_up_with_fewer_analyses_and_without_backlog_bit_for_bit(case):
    """Fed 0.2 s in 10 ms requests, the assimilator with catch-up is bit for bit the one
    without (mean, spread, mass, NIS; nothing thinned, interval 5). Then one request
    carrying the next 3 s (a 3 s backlog, as a child that fell behind gets): with
    catch-up it analyses every 10th reading (half the analyses: 30, not 60), counts the
    30 left out, and its posterior's time still reaches the newest reading, with a finite
    spread and a mass moved from the prior; without, every 5th. The next 10 ms requests
    (backlog under CATCH_UP_LEAVE_S) bring the interval back to 5, and over the last 0.2 s
    both analyse the same readings."""
    prior, layout, t, y = case
    head = list(range(1, 21))                          # 0.01 .. 0.2 s, one reading each
    tail = list(range(321, 341))                       # 3.21 .. 3.4 s
    plan = head + [320] + tail
    on, s_on = _run(prior, layout, t, y, True, plan)
    off, s_off = _run(prior, layout, t, y, False, plan)
    for a, b in zip(s_on[:20], s_off[:20]):
        np.testing.assert_array_equal(a.mean_m, b.mean_m)
        np.testing.assert_array_equal(a.std_m, b.std_m)
        assert a.mass_kg == b.mass_kg and a.nis_ratio == b.nis_ratio
        assert a.analysis_every == 5 and a.thinned == 0
    big_on, big_off = s_on[20], s_off[20]
    assert big_on.t == big_off.t == pytest.approx(t[319], abs=1e-9)   # reaches the newest
    n_on = big_on.analyses - s_on[19].analyses
    n_off = big_off.analyses - s_off[19].analyses
    assert (n_on, n_off) == (30, 60)
    assert big_on.analysis_every == 10 and big_on.thinned == 30
    assert big_off.analysis_every == 5 and big_off.thinned == 0
    assert np.all(np.isfinite(big_on.mean_m)) and np.all(big_on.std_m > 0)
    assert math.isfinite(big_on.mass_kg) and big_on.mass_kg != 30000.0
    back = s_on[21:]
    assert all(s.analysis_every == 5 for s in back)
    assert back[-1].analyses - big_on.analyses == s_off[-1].analyses - big_off.analyses == 4
    assert on.thinned == 30 and off.thinned == 0


def test_node_diagnostics_carry_the_interval_and_the_thinned_count(case):
    """SensorFusion.health puts the snapshot's interval and thinned analyses on
    diagnostics as ``sensor_analysis_every`` and ``sensor_catch_up``; the switch reaches
    the assimilator it builds (inline and, through the same keywords, the child), and
    ``sensor_catch_up`` False turns the policy off."""
    from floating_bridge_twin.runtime.sensor_fusion import SensorFusion
    prior, layout, t, y = case
    f = SensorFusion(prior, layout, EstimatorSettings(members=4), frame_id='bridge',
                     warn_m=0.05, lookahead_m=30.0, log=lambda *a, **k: None)
    assert f._sa.catch_up.enabled
    sa, hist = f._sa, VehicleHistory()
    f.snapshot = apply_batch(sa, hist, _batch(layout, t, y, 0, 60))[0]   # 0.6 s backlog
    f.started, f.origin_ns = True, 0
    kv = dict(f.health(int(0.62e9))[2])
    assert kv['sensor_analysis_every'] == '10'
    assert kv['sensor_catch_up'] == str(f.snapshot.thinned) and f.snapshot.thinned > 0
    off = SensorFusion(prior, layout, EstimatorSettings(members=4), frame_id='bridge',
                       warn_m=0.05, lookahead_m=30.0, log=lambda *a, **k: None,
                       catch_up=False)
    assert not off._sa.catch_up.enabled and off.catch_up is False
