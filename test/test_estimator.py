"""The ensemble twin (analysis/estimation/estimator.py, experiment.py) and the ``estimate``
command on small seeded twin experiments: a 5-pontoon bridge, short runs, few members.
The members step on the ensemble kernel, which takes the coefficient water only, so the
prior is ``reference_50t_coefficients.yaml`` (the default ``reference_50t.yaml`` is bem)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from floating_bridge_twin.analysis.estimation.enkf import OBS_DEAD, OBS_MISSING, OBS_STALE
from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings, TwinEstimator
from floating_bridge_twin.analysis.estimation.experiment import readings_table
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.cli.main import main
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.core.model import BridgeModel

FIXED = dict(play_prior_rel=0.0, play_walk=0.0, damping_prior_rel=0.0, damping_walk=0.0,
             added_mass_prior_rel=0.0, added_mass_walk=0.0)


@pytest.fixture(scope='module')
def small():
    """A 5-pontoon bridge (reference sections), IMUs on pontoons 0 and 4, a GNSS (deck
    height, 10 Hz) on pontoon 2; the vehicle at
    6 m/s enters at 0.5 s; a perfect model (truth = prior), 1.5 s."""
    prior = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        pontoons=5, vehicle_speed=6.0, vehicle_start_x=-3.0, vehicle_mass=30000.0)
    layout = SensorLayout(imu_pontoons=(0, 4), gnss_pontoons=(2,))
    truth = run_truth(prior, layout, seed=7, duration_s=1.5)
    return prior, layout, truth


def test_node_coordinates_map_back_exactly(small):
    """The analysis' coordinates (node heights, w_0 and pontoon pitch rates) map back to the
    members' (z1, th1, a2..aN) and rates exactly (1e-12) for states inside the hinge play."""
    prior, layout, _ = small
    est = TwinEstimator(prior, layout, EstimatorSettings(members=4, **FIXED))
    rng = np.random.default_rng(0)
    q = est.ens.q + rng.uniform(-0.8, 0.8, est.ens.q.shape) * prior.hinge_play
    dq = rng.normal(size=q.shape) * 0.05
    est.ens.q[:], est.ens.dq[:] = q, dq
    u, _ = est.node_state()
    est._set_nodes(u, est._rates(dq))
    np.testing.assert_allclose(est.ens.q, q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(est.ens.dq, dq, rtol=0, atol=1e-12)


def test_perfect_model_filter_tracks_the_truth_consistently(small):
    """Perfect model (truth = prior, parameters fixed), members around the truth's start
    (2 mm spread), 1.5 s of IMU and GNSS readings with the vehicle driving on at 0.5 s:
    the ensemble mean stays within 1 cm RMS of the truth's node displacements at every
    analysis while the vehicle deflects the bridge by ~10 cm, and the NIS per degree of
    freedom is within 0.3-3 (a wrong time alignment, observation operator or coordinate
    map gives innovations of the size of the response itself: NIS >> 1 and drift)."""
    prior, layout, truth = small
    t, y = readings_table(layout, truth.imu, truth.gnss)
    # a perfect model has only the interval-mean acceleration's representation error (the
    # defaults' larger ones also cover model error and make NIS / dof ~0.1-0.4 here)
    est = TwinEstimator(prior, layout, EstimatorSettings(members=8, seed=2, accel_repr_m_s2=0.3,
                                                         gyro_repr_rad_s=0.0, **FIXED),
                        vehicle_x_m=-3.0, vehicle_speed_m_s=6.0)
    err, peak = [], 0.0
    for k in range(t.size):
        est.forecast_to(t[k], vehicle_x_m=-3.0 + 6.0 * est.t, vehicle_speed_m_s=6.0)
        est.assimilate(y[k])
        d = truth.result.disp[int(round(t[k] / prior.dt))]
        peak = max(peak, float(np.abs(d).max()))
        err.append(np.sqrt(np.mean((est.posterior().mean_m - d) ** 2)))
    assert peak > 0.05 and max(err) < 0.01, (peak, max(err))
    assert 0.3 < est.nis.ratio() < 3.0, est.nis.ratio()


def test_a_silent_sensor_is_reported_stale_then_dead(small):
    """An IMU that stops sending is excluded: stale after stale_after_s (0.1 s), dead after
    dead_after_s (1 s); the others stay in use; a y of the wrong length is an InputError."""
    prior, layout, truth = small
    t, y = readings_table(layout, truth.imu, truth.gnss)
    y = y.copy()
    y[t > 0.3, 3:6] = np.nan                    # pontoon 4's IMU goes silent at 0.3 s
    est = TwinEstimator(prior, layout, EstimatorSettings(members=4, **FIXED))
    seen = {}
    for k in range(int(np.searchsorted(t, 1.5))):
        est.forecast_to(t[k], vehicle_x_m=-3.0 + 6.0 * est.t, vehicle_speed_m_s=6.0)
        an = est.assimilate(y[k])
        seen[round(float(t[k]), 2)] = an.status.copy()
    assert np.all(seen[0.35][3:6] == OBS_MISSING)
    assert np.all(seen[0.5][3:6] == OBS_STALE) and np.all(seen[1.4][3:6] == OBS_DEAD)
    assert np.all(seen[1.4][:3] == 0) and np.all(seen[1.4][6:] != OBS_STALE)
    with pytest.raises(InputError, match='y must have shape'):
        est.assimilate(np.zeros(4))


def test_estimate_command_on_a_sensor_bag(tmp_path, capsys):
    """make-sensor-bag then estimate: the CSV has t on the truth CSV's time base and the
    columns t, node_0..node_15, std_0..std_15, mass_kg, mass_std_kg; the JSON summary has
    the score against the truth; a corrupt bag is one line on stderr and exit 2."""
    cfg = str(config_dir() / 'reference_50t_coefficients.yaml')
    bag = tmp_path / 's.mcap'
    assert main(['make-sensor-bag', cfg, '--out', str(bag), '--duration', '1.0',
                 '--truth', 'vehicle.mass=65000,vehicle.start_x=-3.0', '--truth-rate-hz',
                 '100']) == 0
    capsys.readouterr()
    out = tmp_path / 'est.csv'
    truth = tmp_path / 's_truth.csv'
    assert main(['estimate', cfg, str(bag), '--csv', str(out), '--members', '4', '--truth',
                 str(truth)]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert {'rms_measured_m', 'rms_unmeasured_m', 'spread_to_error'} <= set(summary['score'])
    head = out.read_text().splitlines()[0].split(',')
    assert head == (['t'] + [f'node_{j}' for j in range(16)] + [f'std_{j}' for j in range(16)]
                    + ['mass_kg', 'mass_std_kg'])
    est_t = np.loadtxt(out, delimiter=',', skiprows=1)[:, 0]
    np.testing.assert_allclose(est_t, np.loadtxt(truth, delimiter=',', skiprows=1)[:, 0])
    bad = tmp_path / 'bad.mcap'
    bad.write_bytes(b'\x89MCAP0\r\n' + bytes(range(256)) * 4)
    assert main(['estimate', cfg, str(bad), '--csv', str(tmp_path / 'x.csv')]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'estimate: error:' in err[0], err


def test_hinges_past_the_play_are_projected_not_clipped(small):
    """Analysed node heights whose hinge angles exceed the play (up to 2x) are mapped to the
    feasible state nearest in the heights: every relative angle within the play, the
    height misfit within 1 % of an independent nonlinear bounded least-squares solve on
    the exact chain geometry (scipy least_squares on node_state; the projection solves a
    problem linearised at the analysed angles) and its heights within 0.5 mm of that
    solve's, and moved far less than by clipping the angles alone (which
    rotates the rest of the chain)."""
    from scipy.optimize import least_squares
    prior, layout, _ = small
    est = TwinEstimator(prior, layout, EstimatorSettings(members=2, **FIXED))
    play = prior.hinge_play
    q0 = est.ens.q[0].copy()
    q0[2:] += np.array([2.0, -1.5, 1.8, 0.5]) * play
    est.ens.q[:] = q0
    target = est.node_state()[0][0]

    def heights(q):
        est.ens.q[:] = q
        return est.node_state()[0][0]

    proj = est._project_heights(q0.copy(), play)
    assert np.all(np.abs(proj[2:]) <= play * (1 + 1e-9))
    lo = np.r_[-np.inf, -np.inf, np.full(q0.size - 2, -play)]
    hi = np.r_[np.inf, np.inf, np.full(q0.size - 2, play)]
    ref = least_squares(lambda q: heights(q) - target, np.clip(q0, lo, hi), bounds=(lo, hi),
                        xtol=1e-14, ftol=1e-14, gtol=1e-14).x
    misfit_proj = np.linalg.norm(heights(proj) - target)
    misfit_ref = np.linalg.norm(heights(ref) - target)
    assert misfit_proj <= 1.01 * misfit_ref, (misfit_proj, misfit_ref)
    np.testing.assert_allclose(heights(proj), heights(ref), rtol=0, atol=5e-4)
    clipped = q0.copy()
    clipped[2:] = np.clip(clipped[2:], -play, play)
    moved_proj = np.abs(heights(proj) - target).max()
    moved_clip = np.abs(heights(clipped) - target).max()
    assert moved_proj < 0.2 * moved_clip, (moved_proj, moved_clip)


def test_batched_projection_equals_scipy_bvls(small):
    """The projection's active-set solve (projection.bounded_lstsq_batch, all members past
    their stops at once) finds the minimiser scipy's lsq_linear(method='bvls') finds, to
    round-off: on 40 members of the 5-pontoon estimator with 1-4 hinges up to 3x past the
    play (|dx| <= 1e-12 rad), and on 200 random box-constrained problems with a right-hand
    side, unbounded, one-sided and two-sided variables (|dx| <= 1e-9 of the scale); bad
    shapes and lo > hi are refused with an InputError naming the argument."""
    from scipy.optimize import lsq_linear

    from floating_bridge_twin.analysis.estimation.projection import (bounded_lstsq,
                                                                     bounded_lstsq_batch)
    prior, layout, _ = small
    est = TwinEstimator(prior, layout, EstimatorSettings(members=2, **FIXED))
    rng = np.random.default_rng(5)
    play = prior.hinge_play * rng.uniform(0.5, 2.0, 40)
    q = np.tile(est.ens.q[0], (40, 1))
    q[:, 2:] += rng.uniform(-3.0, 3.0, (40, q.shape[1] - 2)) * play[:, None]
    got = est._project_rows(q.copy(), play)
    n = q.shape[1]
    for i in range(40):
        th = np.cumsum(q[i, 1:])
        J = np.zeros((est.N + 1, n))
        J[:, 0] = 1.0
        J[1:, 1:] = -est.l * np.cumsum(np.cos(th)[:, None] * np.tril(np.ones((est.N, est.N))),
                                       axis=0)
        lo = np.r_[-np.inf, -np.inf, -play[i] - q[i, 2:]]
        hi = np.r_[np.inf, np.inf, play[i] - q[i, 2:]]
        ref = q[i] + lsq_linear(J, np.zeros(est.N + 1), bounds=(lo, hi), method='bvls',
                                tol=1e-14).x
        np.testing.assert_allclose(got[i], ref, rtol=0, atol=1e-12, err_msg=str(i))
        assert np.all(np.abs(got[i, 2:]) <= play[i] * (1 + 1e-12))
    for k in range(200):
        m = int(rng.integers(3, 12))
        nv = int(rng.integers(1, m + 1))
        A, b = rng.standard_normal((m, nv)), rng.standard_normal(m) * 3
        lo, hi = -rng.uniform(0, 1, nv), rng.uniform(0, 1, nv)
        lo[rng.random(nv) < 0.2] = -np.inf
        hi[rng.random(nv) < 0.2] = np.inf
        x = bounded_lstsq(A, b, lo, hi)
        ref = lsq_linear(A, b, bounds=(lo, hi), method='bvls', tol=1e-14).x
        np.testing.assert_allclose(x, ref, rtol=0, atol=1e-9 * max(1.0, np.abs(ref).max()),
                                   err_msg=str(k))
    with pytest.raises(InputError, match=r'lo\[0, 1\]'):
        bounded_lstsq_batch(np.eye(2)[None], np.zeros((1, 2)), np.array([[0.0, 1.0]]),
                            np.array([[1.0, 0.0]]))
    with pytest.raises(InputError, match='m >= n'):
        bounded_lstsq(np.ones((1, 2)), np.zeros(1), np.zeros(2), np.ones(2))


def test_estimated_play_keeps_members_within_the_engine_stops(small):
    """With the hinge play estimated, after every analysis each member's relative hinge
    angles are within the play its engine steps with (the parameters reach the engine at
    every analysis: the engine's P_ALPHA0 equals the clipped estimate), so no analysis
    leaves a hinge past a stop for the next step to hit."""
    from floating_bridge_twin.core.engines import fast_layout as fl
    prior, layout, truth = small
    t, y = readings_table(layout, truth.imu, truth.gnss)
    est = TwinEstimator(prior, layout, EstimatorSettings(members=6, seed=3),
                        vehicle_x_m=-3.0, vehicle_speed_m_s=6.0)
    for k in range(0, int(np.searchsorted(t, 1.0)), 5):
        est.forecast_to(t[k], vehicle_x_m=-3.0 + 6.0 * est.t, vehicle_speed_m_s=6.0)
        est.assimilate(y[k])
        play = np.exp(est.log_params[:, 1])
        np.testing.assert_allclose(est.par[:, fl.P_ALPHA0], np.clip(play, 1e-5, np.pi / 4))
        assert np.all(np.abs(est.ens.q[:, 2:]) <= est.par[:, fl.P_ALPHA0][:, None] + 1e-12)


def test_mass_spread_floor_decays_from_the_vehicle_entry(small):
    """With mass_floor_decay_s = tau the mass's spread floor is held (param_spread_floor
    times its prior's) until the vehicle is on the bridge, then is floor * exp(-(t -
    t_entry) / tau); the other parameters' floors stay; the
    members' mean log-parameters are kept. Checked on members drawn with a tiny spread,
    so the floor binds, before and 2 s after the entry (spreads 1e-12 relative, means 1e-9:
    the perturbations are scaled up 1e4 times)."""
    prior, layout, _ = small
    s = EstimatorSettings(members=8, seed=1, mass_floor_decay_s=1.5, param_spread_floor=0.2)
    est = TwinEstimator(prior, layout, s, vehicle_x_m=-3.0, vehicle_speed_m_s=6.0)
    rng = np.random.default_rng(4)
    lp = np.log([3e4, 0.03, 1.0, 1.0]) + 1e-6 * rng.standard_normal((8, 4))
    floor0 = 0.2 * np.array([s.mass_prior_rel, s.play_prior_rel, s.damping_prior_rel,
                             s.added_mass_prior_rel])
    est.t = 0.3
    out = est._floor_spread(lp)
    np.testing.assert_allclose(out.std(axis=0, ddof=1), floor0, rtol=1e-12)
    np.testing.assert_allclose(out.mean(axis=0), lp.mean(axis=0), rtol=0, atol=1e-9)
    est._t_entry, est.t = 0.5, 2.5
    out = est._floor_spread(lp)
    want = floor0 * np.array([np.exp(-2.0 / 1.5), 1.0, 1.0, 1.0])
    np.testing.assert_allclose(out.std(axis=0, ddof=1), want, rtol=1e-12)



def test_spread_to_error_is_one_for_a_reliable_ensemble():
    """score's spread-to-error ratio is 1 for a statistically reliable ensemble: truth and
    M = 4 members drawn independently from the same N(0, sigma^2) at 16 nodes x 4000
    times (seeded), for which E[(mean - truth)^2] = (1 + 1/M) sigma^2 while the unbiased
    ensemble variance is sigma^2 (Fortin et al. 2014). With the sqrt((M+1)/M) factor the
    ratio is within 1.5 % of 1; without it (M unknown) it would be sqrt(M/(M+1)) = 0.894."""
    from floating_bridge_twin.analysis.estimation.experiment import EstimateResult, score
    rng = np.random.default_rng(3)
    K, M, n1, sigma = 4000, 4, 16, 0.01
    t = np.arange(K) * 0.01
    truth = rng.standard_normal((K, n1)) * sigma
    members = rng.standard_normal((K, M, n1)) * sigma
    layout = SensorLayout(imu_pontoons=(0, 7))

    def result(m):
        return EstimateResult(t, members.mean(axis=1), members.std(axis=1, ddof=1),
                              np.ones((K, 4)), np.zeros((K, 4)), np.full(K, np.nan),
                              np.zeros(K, dtype=int), {}, None, 0.0, members=m)
    ratio = score(result(M), t, truth, layout)['spread_to_error']
    assert abs(ratio - 1.0) < 0.015
    bare = score(result(0), t, truth, layout)['spread_to_error']
    assert bare == pytest.approx(ratio * np.sqrt(M / (M + 1)), rel=1e-12)
    assert abs(bare - np.sqrt(M / (M + 1))) < 0.015
