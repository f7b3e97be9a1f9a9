"""The LETKF analysis (floating_bridge_twin.analysis.estimation.enkf) against an exact Kalman
filter written here independently with plain numpy, and its localisation, gating, exclusion,
inflation and NIS bookkeeping on small seeded cases."""

from __future__ import annotations

import math

import numpy as np
import pytest

from floating_bridge_twin.analysis.estimation.enkf import (OBS_DEAD, OBS_GATED, OBS_MISSING,
                                                           OBS_STALE, OBS_USED, FilterSettings,
                                                           NisMonitor, ObsErrorEstimator, analyse,
                                                           gaspari_cohn)
from floating_bridge_twin.core.errors import InputError


def kalman_update(xb, Pb, H, R, y):
    """The textbook Kalman analysis (Joseph form), independent of the module under test."""
    S = H @ Pb @ H.T + R
    K = np.linalg.solve(S, H @ Pb).T
    xa = xb + K @ (y - H @ xb)
    IKH = np.eye(xb.size) - K @ H
    return xa, IKH @ Pb @ IKH.T + K @ R @ K.T


def _linear_system(n=6, p=3, seed=0):
    """A damped, lightly coupled chain of oscillators (stable F), p observed positions."""
    rng = np.random.default_rng(seed)
    dt, k, c = 0.1, 4.0, 0.3
    half = n // 2
    A = np.zeros((n, n))
    A[:half, half:] = np.eye(half)
    L = 2 * np.eye(half) - np.eye(half, k=1) - np.eye(half, k=-1)
    A[half:, :half] = -k * L
    A[half:, half:] = -c * np.eye(half)
    F = np.eye(n) + dt * A + 0.5 * dt * dt * A @ A
    H = np.zeros((p, n))
    H[np.arange(p), rng.permutation(half)[:p]] = 1.0
    Q = np.diag(np.r_[np.full(half, 1e-4), np.full(n - half, 4e-3)])
    R = np.diag(np.full(p, 0.02 ** 2))
    return F, H, Q, R


def test_single_analysis_is_the_kalman_update_of_the_prior_sample():
    """Without localisation, with and without inflation rho: the analysis ensemble's mean and
    covariance equal the exact Kalman update of the prior sample's mean and rho * covariance
    (to round-off): the ETKF transform is the Kalman filter in ensemble space; the
    residual it reports is y - H xa of that update, its prior variance diag(H rho Pb H^T)."""
    rng = np.random.default_rng(1)
    m, n, p = 9, 6, 3
    X = rng.normal(size=(m, n)) @ rng.normal(size=(n, n)) + rng.normal(size=n)
    H = rng.normal(size=(p, n))
    r = np.array([0.3, 0.5, 0.2])
    y = rng.normal(size=p)
    for rho in (1.0, 1.3):
        Xa, an = analyse(X, X @ H.T, y, r, settings=FilterSettings(inflation=rho))
        xb, Pb = X.mean(0), np.cov(X.T) * rho
        xa, Pa = kalman_update(xb, Pb, H, np.diag(r), y)
        np.testing.assert_allclose(Xa.mean(0), xa, rtol=0, atol=1e-10)
        np.testing.assert_allclose(np.cov(Xa.T), Pa, rtol=0, atol=1e-10)
        assert an.dof == p and np.all(an.status == OBS_USED)
        d = y - (X @ H.T).mean(0)
        assert an.nis == pytest.approx(d @ np.linalg.solve(H @ Pb @ H.T + np.diag(r), d))
        # the residual in observation space is y - H xa of the Kalman analysis
        np.testing.assert_allclose(an.residual, y - H @ xa, rtol=0, atol=1e-10)
        np.testing.assert_allclose(an.prior_var, np.diag(H @ Pb @ H.T), rtol=1e-12)


def _cycle(m, seed, steps=25):
    """Cycle the filter and the exact Kalman filter on one truth/observation sequence;
    return the relative errors of the ensemble mean and covariance at the end, and NIS."""
    F, H, Q, R = _linear_system()
    n = F.shape[0]
    rng = np.random.default_rng(1000 + seed)
    truth = rng.multivariate_normal(np.zeros(n), 0.01 * np.eye(n))
    xk, Pk = np.zeros(n), 0.01 * np.eye(n)
    X = rng.multivariate_normal(xk, Pk, size=m)
    mon = NisMonitor()
    r = np.diag(R)
    for _ in range(steps):
        truth = F @ truth + rng.multivariate_normal(np.zeros(n), Q)
        y = H @ truth + rng.multivariate_normal(np.zeros(H.shape[0]), R)
        xk, Pk = F @ xk, F @ Pk @ F.T + Q
        X = X @ F.T + rng.multivariate_normal(np.zeros(n), Q, size=m)
        xk, Pk = kalman_update(xk, Pk, H, R, y)
        X, an = analyse(X, X @ H.T, y, r)
        mon.update(an)
    sd = np.sqrt(np.diag(Pk))
    mean_err = np.sqrt(np.mean(((X.mean(0) - xk) / sd) ** 2))
    cov_err = np.linalg.norm(np.cov(X.T) - Pk) / np.linalg.norm(Pk)
    return mean_err, cov_err, mon


def test_cycling_filter_converges_to_the_exact_kalman_filter_as_members_grow():
    """Linear model, Gaussian noise, 25 forecast/analysis cycles: the ensemble mean's error
    (in units of the Kalman standard deviation) and the covariance's relative error against
    the exact Kalman filter shrink like M^-1/2 (fitted log-log slope in [-0.8, -0.3] over
    M = 16, 64, 256, 4 seeds each), and are small (< 0.15 and < 0.2; measured 0.105 and 0.124) at M = 256."""
    ms = (16, 64, 256)
    errs = np.array([[_cycle(m, s)[:2] for s in range(4)] for m in ms]).mean(axis=1)
    for col, name in ((0, 'mean'), (1, 'covariance')):
        slope = np.polyfit(np.log(ms), np.log(errs[:, col]), 1)[0]
        assert -0.8 <= slope <= -0.3, f'{name} error slope {slope:.2f}: {errs[:, col]}'
    assert errs[-1, 0] < 0.15 and errs[-1, 1] < 0.2, errs


def test_nis_of_a_consistent_filter_is_its_degrees_of_freedom():
    """With the true Q and R the normalised innovation squared averages its number of
    observations (chi-square mean): sum NIS / sum dof within 0.8-1.25 over 4 x 60 cycles at
    M = 64 (the standard error of that ratio here is ~0.05)."""
    ratios = [_cycle(64, s, steps=60)[2].ratio() for s in range(4)]
    assert 0.8 <= np.mean(ratios) <= 1.25, ratios


def test_desroziers_estimate_recovers_the_true_observation_error():
    """Desroziers et al. (2005): cycling the linear-Gaussian filter with R prescribed 9 times
    too large (sigma x 3) and replacing R by the estimate E[(y - ya)(y - yb)] after each
    analysis (memory 50 analyses, 200 cycles, M = 32), the estimate comes down to the true
    variance (within -20 / +45 %; measured 1.18-1.32 of it over 4 seeds: the 32-member
    sample covariance's error is attributed to R) and the NIS per degree of freedom of
    the last 100 cycles is within 0.8-1.25 (measured 0.95-1.06); with R held at 9 times the
    truth it is below 0.45 (measured 0.24-0.33: the diagnostic of a miscalibrated R, as
    docs/estimation.md's 0.05-0.1)."""
    F, H, Q, R = _linear_system()
    n, p = F.shape[0], H.shape[0]
    r_true = np.diag(R)
    out = {}
    for adapt in (True, False):
        rng = np.random.default_rng(50)
        truth = np.zeros(n)
        X = rng.multivariate_normal(np.zeros(n), 0.01 * np.eye(n), size=32)
        est = ObsErrorEstimator(np.zeros(p, dtype=int), memory=50.0, min_count=30.0)
        r = 9.0 * r_true
        late = NisMonitor()
        for k in range(200):
            truth = F @ truth + rng.multivariate_normal(np.zeros(n), Q)
            y = H @ truth + rng.multivariate_normal(np.zeros(p), R)
            X = X @ F.T + rng.multivariate_normal(np.zeros(n), Q, size=32)
            X, an = analyse(X, X @ H.T, y, r)
            est.update(an)
            if adapt and not np.isnan(est.variances()[0]):
                r = np.full(p, est.variances()[0])
            if k >= 100:
                late.update(an)
        out[adapt] = (r[0] / r_true[0], late.ratio())
    assert 0.8 < out[True][0] < 1.45, out
    assert 0.8 <= out[True][1] <= 1.25, out
    assert out[False][1] < 0.45, out


def test_obs_error_estimator_classes_bounds_and_bad_input():
    """Per class: the estimate is the memory-weighted mean of (y - ya)(y - yb) over the used
    observations only (a gated or missing one adds nothing), NaN below min_count, clipped
    to [lower, upper]; bad classes / memory are InputErrors naming the argument."""
    est = ObsErrorEstimator(np.array([0, 1, 1]), memory=2.0, min_count=1.5,
                            lower=np.array([0.0, 0.5]), upper=np.array([10.0, 3.0]))
    from floating_bridge_twin.analysis.estimation.enkf import Analysis
    an = Analysis(np.array([OBS_USED, OBS_USED, OBS_GATED], dtype=np.int8),
                  np.array([2.0, 1.0, 9.0]), np.zeros(3), 0.0, 2, np.array([1.0, 0.1, 9.0]),
                  np.zeros(3))
    est.update(an)
    assert np.isnan(est.variances()).all()            # one observation per class < 1.5
    est.update(an)                                     # weights 0.5 + 1: 1.5 each
    np.testing.assert_allclose(est.variances(), [2.0, 0.5])   # 2*1; 0.1 -> lower 0.5
    with pytest.raises(InputError, match='memory'):
        ObsErrorEstimator(np.zeros(2, dtype=int), memory=0.5)
    with pytest.raises(InputError, match='classes'):
        ObsErrorEstimator(np.array([-1, 0]))


def test_gaspari_cohn_values_and_support():
    """GC is 1 at 0, 5/24 at the half-width c (eq. 4.10 of Gaspari and Cohn 1999), 0 from
    2c on, continuous at c and monotone decreasing between."""
    c = 3.0
    g = gaspari_cohn(np.array([0.0, c, 2 * c, 2.5 * c, -c]), c)
    np.testing.assert_allclose(g, [1.0, 5 / 24, 0.0, 0.0, 5 / 24], atol=1e-14)
    eps = 1e-9
    assert abs(gaspari_cohn(np.array([c - eps]), c)[0] - gaspari_cohn(np.array([c + eps]), c)[0]) < 1e-8
    d = np.linspace(0, 2 * c, 201)
    assert np.all(np.diff(gaspari_cohn(d, c)) <= 1e-15)


def test_localisation_keeps_far_variables_and_updates_global_ones_fully():
    """A variable more than 2c pontoons from every sensor keeps its prior members (to round-off);
    a global variable (location NaN) gets the unlocalised update; a variable at the sensor
    itself too (GC = 1 there)."""
    rng = np.random.default_rng(3)
    m = 12
    X = rng.normal(size=(m, 4))
    X[:, 1] += 0.8 * X[:, 0]
    X[:, 2] += 0.8 * X[:, 0]
    X[:, 3] += 0.8 * X[:, 0]
    Y = X[:, :1].copy()
    y, r = np.array([1.5]), np.array([0.1])
    loc = np.array([2.0, 2.0, 9.0, np.nan])
    Xl, _ = analyse(X, Y, y, r, settings=FilterSettings(localisation_pontoons=2.0),
                    state_loc=loc, obs_loc=np.array([2.0]))
    Xg, _ = analyse(X, Y, y, r)
    np.testing.assert_allclose(Xl[:, 2], X[:, 2], rtol=0, atol=1e-14)
    np.testing.assert_allclose(Xl[:, [0, 1, 3]], Xg[:, [0, 1, 3]], atol=1e-12)
    assert abs(Xg[:, 2].mean() - X[:, 2].mean()) > 1e-3


def test_outliers_gated_and_excluded_sensors_drop_out_of_the_analysis():
    """An observation 1e3 sigma off is gated (status OBS_GATED) and the analysis equals the
    one without it; NaN values are OBS_MISSING, caller-marked stale and dead sensors keep
    their codes, and all of them leave the analysis exactly as if absent; NIS counts only
    the used ones."""
    rng = np.random.default_rng(4)
    m, n = 10, 5
    X = rng.normal(size=(m, n))
    H = rng.normal(size=(5, n))
    Y = X @ H.T
    r = np.full(5, 0.05)
    y = Y.mean(0) + 0.2 * rng.normal(size=5)
    y_bad = y.copy()
    y_bad[1] = 1e3 * math.sqrt(r[1] + Y[:, 1].var(ddof=1))
    y_bad[2] = np.nan
    ex = np.array([0, 0, 0, OBS_STALE, OBS_DEAD], dtype=np.int8)
    Xa, an = analyse(X, Y, y_bad, r, settings=FilterSettings(gate_sigma=5.0), exclude=ex)
    assert an.status.tolist() == [OBS_USED, OBS_GATED, OBS_MISSING, OBS_STALE, OBS_DEAD]
    assert an.excluded() == {1: 'gated', 2: 'missing', 3: 'stale', 4: 'dead'}
    Xr, ar = analyse(X, Y[:, :1], y[:1], r[:1])
    np.testing.assert_allclose(Xa, Xr, atol=1e-12)
    assert an.dof == 1 and an.nis == pytest.approx(ar.nis)
    mon = NisMonitor()
    mon.update(an)
    assert mon.gated == 1 and mon.count == 1


def test_rtps_full_relaxation_restores_prior_spread_and_no_obs_means_inflation_only():
    """RTPS with alpha = 1 gives each variable its prior spread back (mean unchanged); with no
    usable observation the analysis is the prior with perturbations scaled by sqrt(rho)."""
    rng = np.random.default_rng(5)
    X = rng.normal(size=(8, 3))
    Y, y, r = X[:, :2], np.array([0.3, -0.2]), np.array([0.1, 0.1])
    Xa, _ = analyse(X, Y, y, r)
    Xr, _ = analyse(X, Y, y, r, settings=FilterSettings(rtps=1.0))
    np.testing.assert_allclose(Xr.mean(0), Xa.mean(0), atol=1e-12)
    np.testing.assert_allclose(Xr.std(0, ddof=1), X.std(0, ddof=1), rtol=1e-10)
    Xn, an = analyse(X, Y, np.array([np.nan, np.nan]), r, settings=FilterSettings(inflation=1.44))
    np.testing.assert_allclose(Xn - X.mean(0), 1.2 * (X - X.mean(0)), atol=1e-12)
    assert an.dof == 0 and math.isnan(an.nis)


@pytest.mark.parametrize('kwargs, word', [({'inflation': 0.9}, 'inflation'),
                                          ({'rtps': 1.5}, 'rtps'),
                                          ({'localisation_pontoons': 0.0}, 'localisation'),
                                          ({'gate_sigma': float('nan')}, 'gate_sigma')])
def test_bad_settings_name_the_argument(kwargs, word):
    """Invalid settings raise InputError naming the setting and its value."""
    with pytest.raises(InputError, match=word):
        FilterSettings(**kwargs)


def test_bad_shapes_are_input_errors():
    """Mismatched ensemble and observation shapes, and r <= 0, raise InputError."""
    X = np.zeros((4, 3))
    with pytest.raises(InputError, match='Y must be'):
        analyse(X, np.zeros((3, 2)), np.zeros(2), np.ones(2))
    with pytest.raises(InputError, match='r '):
        analyse(X + np.arange(4)[:, None], np.zeros((4, 2)), np.zeros(2), np.array([1.0, 0.0]))


def test_localised_transform_equals_the_per_location_textbook_formulas():
    """With localisation (c = 2 pontoons: each location sees some sensors with weight 0,
    some with GC weights in between), inflation 1.2 and no RTPS, every variable's analysis
    members equal Hunt et al.'s (2007) formulas evaluated directly at its location, to
    1e-10: A_l = (M-1)/rho I + Yp diag(w_l/r) Yp^T (M x M), wbar = A_l^-1 Yp diag(w_l/r)
    (y - yb), W_l = [(M-1) A_l^-1]^(1/2) by an M x M eigen-decomposition, Xa = xb +
    Xp^T (wbar + W_l); so the batched p x p (Woodbury) form of analyse is that transform,
    including where a location's weighted Yp has rank below p."""
    rng = np.random.default_rng(8)
    m, p = 12, 6
    s_loc = np.array([0.0, 1.5, 3.0, 4.5, 7.0, 9.5, np.nan])
    o_loc = np.array([0.5, 1.0, 3.5, 5.0, 8.0, 9.0])
    X = rng.normal(size=(m, s_loc.size))
    Y = X[:, :p] @ rng.normal(size=(p, p)) + 0.1 * rng.normal(size=(m, p))
    y = rng.normal(size=p)
    r = rng.uniform(0.2, 1.0, p)
    rho, c = 1.2, 2.0
    Xa, _ = analyse(X, Y, y, r, settings=FilterSettings(inflation=rho, localisation_pontoons=c),
                    state_loc=s_loc, obs_loc=o_loc)
    xb, yb = X.mean(axis=0), Y.mean(axis=0)
    Xp, Yp = X - xb, Y - yb
    for j, loc in enumerate(s_loc):
        w = np.ones(p) if np.isnan(loc) else gaspari_cohn(np.abs(o_loc - loc), c)
        A = (m - 1) / rho * np.eye(m) + Yp @ np.diag(w / r) @ Yp.T
        lam, V = np.linalg.eigh(A)
        Ainv = V @ np.diag(1.0 / lam) @ V.T
        W = V @ np.diag(np.sqrt((m - 1) / lam)) @ V.T
        wbar = Ainv @ Yp @ ((w / r) * (y - yb))
        ref = xb[j] + Xp[:, j] @ (wbar[:, None] + W)
        np.testing.assert_allclose(Xa[:, j], ref, rtol=0, atol=1e-10, err_msg=str(j))
