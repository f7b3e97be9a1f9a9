"""The node's streaming assimilation (runtime/assimilation.py) against the offline
estimator on the same readings, and its outputs (probability of exceeding the warning
level, the mean's coordinates, late and unknown messages). The ensemble kernel takes the
coefficient water only: the prior is ``reference_50t_coefficients.yaml`` (the default is bem)."""

from __future__ import annotations

import numpy as np
import pytest

from floating_bridge_twin.analysis.detector import measure_deck
from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
from floating_bridge_twin.analysis.estimation.experiment import readings_table, run_estimator
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import node_displacements
from floating_bridge_twin.runtime.assimilation import SensorAssimilator


@pytest.fixture(scope='module')
def case():
    """5 pontoons, IMUs on 0 and 4, GNSS on 2, a 40 t truth against a 30 t prior, 1 s;
    stamps jittered by 0.5 ms, 10 % of the messages lost."""
    prior = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        pontoons=5, vehicle_speed=6.0, vehicle_start_x=-1.0, vehicle_mass=30000.0)
    layout = SensorLayout(imu_pontoons=(0, 4), gnss_pontoons=(2,), timestamp_jitter_s=0.0005,
                          dropout_probability=0.1)
    truth = run_truth(prior.replace(vehicle_mass=40000.0), layout, seed=3, duration_s=1.0)
    return prior, layout, truth


def _vehicle(t):
    return -1.0 + 6.0 * t, 6.0


def test_stream_equals_the_offline_estimator(case):
    """Messages fed one by one in arrival order (stamp + 3 ms latency, shuffled within
    each 10 ms) and advanced at 100 Hz ticks give the offline run_estimator's posterior on
    the same readings exactly (mean, spread and mass to 1e-12): the slotting by stamp, the
    order and the latency window lose and reorder nothing."""
    prior, layout, truth = case
    settings = EstimatorSettings(members=6, seed=4)
    t, y = readings_table(layout, truth.imu, truth.gnss)
    ref = run_estimator(prior, layout, t, y, vehicle=_vehicle, settings=settings)
    msgs = []
    for rd, kind in ((truth.imu, 'imu'), (truth.gnss, 'gnss')):
        for i, j in zip(*np.nonzero(rd.valid)):
            msgs.append((rd.t_s[i] + 0.003, kind, float(rd.stamp_s[i, j]),
                         rd.pontoons[j], rd.value[i, j]))
    rng = np.random.default_rng(0)
    msgs.sort(key=lambda m: (round(m[0] * 100), rng.random()))
    sa = SensorAssimilator(prior, layout, settings, vehicle_x_m=-1.0, vehicle_speed_m_s=6.0,
                           latency_s=0.02)
    k = 0
    for tick in np.arange(1, 103) * 0.01:
        while k < len(msgs) and msgs[k][0] <= tick:
            _, kind, stamp, p, v = msgs[k]
            ok = (sa.add_imu(stamp, p, *v) if kind == 'imu'
                  else sa.add_gnss(stamp, (p + 0.5) * prior.pontoon_length, v[0]))
            assert ok
            k += 1
        sa.advance(float(tick), _vehicle)
    snap = sa.snapshot(_vehicle(sa.est.t)[0])
    assert snap.t == pytest.approx(ref.t[-1], abs=1e-9)
    np.testing.assert_allclose(snap.mean_m, ref.mean_m[-1], rtol=0, atol=1e-12)
    np.testing.assert_allclose(snap.std_m, ref.std_m[-1], rtol=0, atol=1e-12)
    assert snap.mass_kg == pytest.approx(ref.params_mean[-1, 0], rel=1e-12)
    assert snap.analyses == int(np.count_nonzero(ref.dof > 0))


def test_outputs_probability_mean_coordinates_and_rejections(case):
    """probability_exceed_warn is the fraction of members whose detector uplift ahead is
    at least warn_m (recomputed here member by member); the mean's coordinates give the
    posterior mean's node displacements (1e-9 m); a message for an unconfigured pontoon or
    stamped in an analysed slot is refused and counted."""
    prior, layout, truth = case
    sa = SensorAssimilator(prior, layout, EstimatorSettings(members=6, seed=1),
                           vehicle_x_m=-1.0, vehicle_speed_m_s=6.0, warn_m=0.002)
    t, y = readings_table(layout, truth.imu, truth.gnss)
    for k in range(40):
        row = y[k]
        for j, p in enumerate(layout.imu_pontoons):
            if np.isfinite(row[3 * j]):
                sa.add_imu(t[k], p, *row[3 * j:3 * j + 3])
        sa.advance(t[k] + 0.02, _vehicle)
    x = _vehicle(sa.est.t)[0]
    snap = sa.snapshot(x)
    want = np.mean([measure_deck(prior, sa.est.ens.q[i], sa.est.ens.stop_side[i], x,
                                 30.0).uplift_m >= 0.002 for i in range(6)])
    assert snap.probability_exceed_warn == want
    np.testing.assert_allclose(node_displacements(prior, snap.q_mean), snap.mean_m, atol=1e-9)
    before = sa.rejected
    assert not sa.add_imu(0.05, 2, 0.0, 9.81, 0.0)          # no IMU on pontoon 2
    assert not sa.add_imu(0.05, 0, 0.0, 9.81, 0.0)          # its slot is analysed
    assert sa.rejected == before + 2


def test_gnss_readings_are_analysed(case):
    """Every reading row that carries a GNSS height is analysed, also off the IMU analysis
    slots (10 Hz GNSS never falls on every 5th 100 Hz IMU slot counted from 0.01 s): the
    offline estimator has an analysis (dof > 0) at each such row and none at the rows
    between its slots without one (the stream's equality is the test above)."""
    prior, layout, truth = case
    settings = EstimatorSettings(members=6, seed=4)
    t, y = readings_table(layout, truth.imu, truth.gnss)
    has_gnss = np.isfinite(y[:, layout.gnss_slice]).any(axis=1)
    assert has_gnss.sum() >= 7                        # 1 s at 10 Hz, 10 % lost
    ref = run_estimator(prior, layout, t, y, vehicle=_vehicle, settings=settings)
    assert np.all(ref.dof[has_gnss] > 0)
    off_slot = has_gnss & (np.arange(t.size) % settings.analysis_every != 0)
    assert off_slot.sum() >= 5                        # most GNSS rows are off the IMU slots
    forecast_only = ~has_gnss & (np.arange(t.size) % settings.analysis_every != 0)
    assert np.all(ref.dof[forecast_only] == 0)       # the other rows stay forecast only


def test_members_uplift_equals_measure_deck_of_each_member_bit_for_bit():
    """The snapshot's exceedance probability takes every member's uplift from
    detector.members_uplift_ahead in one pass; it equals measure_deck(...).uplift_m of each
    member (on chain_geometry, as the snapshot took it before) exactly, for 64 members
    with random pitches up to +-0.05 rad and heights, and windows before, across, at the
    end of and beyond the bridge, and with the vehicle's place unknown (nan)."""
    from floating_bridge_twin.analysis.detector import members_uplift_ahead
    from floating_bridge_twin.core.kinematics import chain_geometry
    from floating_bridge_twin.core.state import equilibrium_state
    model = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    rng = np.random.default_rng(4)
    q = np.tile(equilibrium_state(model).q, (64, 1))
    q[:, 0] += rng.normal(0.0, 0.05, 64)
    q[:, 1:] += rng.uniform(-0.05, 0.05, (64, q.shape[1] - 1))
    length = model.pontoons * model.pontoon_length
    positive = 0
    for x in (-40.0, -10.0, 0.0, 13.3, 0.5 * length, length - 5.0, length, length + 10.0,
              float('nan')):
        for ahead in (5.0, 30.0):
            got = members_uplift_ahead(model, q, x, ahead)
            ref = np.array([measure_deck(model, qi, np.zeros(q.shape[1] - 2, np.int8), x, ahead,
                                         chain_geometry(qi, model.pontoon_length)).uplift_m
                            for qi in q])
            assert np.array_equal(got, ref), (x, ahead, np.abs(got - ref).max())
            positive += int(np.count_nonzero(ref > 0))
    assert positive > 100          # the comparison is not only of zeros
