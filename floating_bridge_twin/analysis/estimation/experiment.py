"""Running the estimator over a whole record of readings, and twin experiments (pure).

:func:`readings_table` merges the IMU and GNSS readings of a run (or a bag) into one table
(K sample times, n_obs rows, NaN where a reading is missing); :func:`run_estimator` feeds
it to a :class:`~floating_bridge_twin.analysis.estimation.estimator.TwinEstimator` in time
order and keeps the posterior after every analysis; :func:`score` compares an estimate with
a truth history (RMS error at measured and unmeasured nodes, spread-to-error ratio, the
time for the mass estimate to come within a tolerance after the vehicle enters).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from floating_bridge_twin.analysis.estimation.estimator import (EstimatorSettings,
                                                                TwinEstimator)
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.core.errors import InputError

__all__ = ['readings_table', 'EstimateResult', 'run_estimator', 'score', 'on_time_base']


def readings_table(layout: SensorLayout, imu=None, gnss=None, *, sample_times: bool = True
                   ) -> tuple[np.ndarray, np.ndarray]:
    """(t (K,) s, y (K, n_obs)) from SensorReadings-like ``imu`` and ``gnss`` (attributes
    ``t_s`` (k,), ``stamp_s`` (k, S), ``value`` (k, S, c), ``valid`` (k, S)); t is the
    sample time (``sample_times``) or the mean header stamp of the sample; rows as
    ``layout.rows``; a lost message is NaN."""
    parts = []
    for rd, sl, c in ((imu, layout.imu_slice, 3), (gnss, layout.gnss_slice, 1)):
        if rd is None or rd.value.shape[0] == 0:
            continue
        k, S = rd.valid.shape
        v = np.where(rd.valid[:, :, None], rd.value, np.nan).reshape(k, S * c)
        t = rd.t_s if sample_times else rd.stamp_s.mean(axis=1)
        parts.append((np.asarray(t, dtype=float), sl, v))
    if not parts:
        raise InputError('no sensor readings (neither IMU nor GNSS messages)')
    t_all = np.unique(np.concatenate([p[0] for p in parts]))
    y = np.full((t_all.size, layout.n_obs), np.nan)
    for t, sl, v in parts:
        y[np.searchsorted(t_all, t), sl] = v
    return t_all, y


@dataclass(frozen=True)
class EstimateResult:
    """The posterior after each analysis: t (K,) s; mean_m, std_m (K, N+1) node
    displacements (m); params_mean, params_std (K, 4) (estimator.PARAMETERS); nis (K,),
    dof (K,) int; excluded: sensor row -> analyses it was excluded from, by reason;
    members_m (K, M, N+1) when kept; wall_time_s (s); obs_std_final: observation-error
    standard deviation per component (unit of the reading) the filter ended with (the
    prescribed one, or the adaptive estimate); obs_std_diagnosed: Desroziers' estimate of
    it from the run's residuals (:meth:`TwinEstimator.r_diagnosed`); forecast_water: the
    line naming the members' water (TwinEstimator.forecast_water); members: M, the
    ensemble size (0: unknown)."""

    t: np.ndarray
    mean_m: np.ndarray
    std_m: np.ndarray
    params_mean: np.ndarray
    params_std: np.ndarray
    nis: np.ndarray
    dof: np.ndarray
    excluded: dict
    members_m: np.ndarray | None
    wall_time_s: float
    obs_std_final: dict | None = None
    obs_std_diagnosed: dict | None = None
    forecast_water: str = ''
    members: int = 0


def run_estimator(model, layout: SensorLayout, t_s, y, *,
                  vehicle: Callable[[float], tuple[float, float]],
                  settings: EstimatorSettings | None = None, keep_members: bool = False,
                  progress: Callable[[float], None] | None = None,
                  forecast_water: str = 'auto', realtime: bool = True) -> EstimateResult:
    """Assimilate readings y (K, n_obs) at times t_s (K,) (s, increasing, from the run's
    start) in order (an analysis where ``TwinEstimator.analysis_due``: every
    ``settings.analysis_every``-th row and every row with a GNSS height; a forecast only
    at the others); ``vehicle(t)`` gives the vehicle's (x m, speed m/s) at t (from the
    vehicle topics); forecast_water, realtime: the members' water
    (:func:`~floating_bridge_twin.analysis.estimation.forecast_water.choose_forecast`;
    the result's ``forecast_water`` names it); returns the posterior after each analysis."""
    t_s = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    if t_s.ndim != 1 or y.shape != (t_s.size, layout.n_obs):
        raise InputError(f'y must have shape (K={t_s.size}, n_obs={layout.n_obs}), got '
                         f'{y.shape}')
    if t_s.size and (np.any(np.diff(t_s) < 0) or t_s[0] < 0):
        raise InputError('t_s must be increasing sample times >= 0 s')
    x0, v0 = vehicle(0.0)
    est = TwinEstimator(model, layout, settings, vehicle_x_m=x0, vehicle_speed_m_s=v0,
                        forecast_water=forecast_water, realtime=realtime)
    K, n1 = t_s.size, model.pontoons + 1
    mean, std = np.empty((K, n1)), np.empty((K, n1))
    pm, ps = np.empty((K, 4)), np.empty((K, 4))
    nis, dof = np.empty(K), np.zeros(K, dtype=int)
    members = np.empty((K, est.M, n1)) if keep_members else None
    excluded: dict = {}
    wall0 = time.perf_counter()
    for k in range(K):
        xv, vv = vehicle(float(est.t))
        est.forecast_to(float(t_s[k]), vehicle_x_m=xv, vehicle_speed_m_s=vv)
        if not est.analysis_due(k, y[k]):
            an = None
            post = est.posterior()
            mean[k], std[k], pm[k], ps[k] = (post.mean_m, post.std_m, post.params_mean,
                                             post.params_std)
            nis[k] = np.nan
            if keep_members:
                members[k] = post.members_m
            continue
        an = est.assimilate(y[k])
        for j, why in an.excluded().items():
            excluded.setdefault(layout.rows[j].name, {}).setdefault(why, 0)
            excluded[layout.rows[j].name][why] += 1
        post = est.posterior()
        mean[k], std[k], pm[k], ps[k] = post.mean_m, post.std_m, post.params_mean, post.params_std
        nis[k], dof[k] = an.nis, an.dof
        if keep_members:
            members[k] = post.members_m
        if progress is not None and k % 100 == 0:
            progress(float(t_s[k]))
    obs_std, obs_diag = {}, {}
    for row, r, rd in zip(layout.rows, est.r, est.r_diagnosed()):
        obs_std.setdefault(row.component, float(np.sqrt(r)))
        obs_diag.setdefault(row.component, float(np.sqrt(rd)))
    return EstimateResult(t_s, mean, std, pm, ps, nis, dof, excluded, members,
                          time.perf_counter() - wall0, obs_std, obs_diag, est.forecast_water,
                          est.M)


def on_time_base(t_src, values, t_dst) -> np.ndarray:
    """``values`` (K, ...) at times t_src (K,) linearly interpolated onto t_dst (s); before
    the first source time the first value is held."""
    t_src = np.asarray(t_src, dtype=float)
    v = np.asarray(values, dtype=float)
    flat = v.reshape(v.shape[0], -1)
    out = np.column_stack([np.interp(t_dst, t_src, flat[:, j]) for j in range(flat.shape[1])])
    return out.reshape((len(t_dst),) + v.shape[1:])


def score(result: EstimateResult, truth_t, truth_nodes, layout: SensorLayout, *,
          true_mass_kg: float | None = None, entry_time_s: float | None = None,
          open_loop_nodes=None, mass_tolerance: float = 0.10) -> dict:
    """Scores of an estimate against a truth history (truth_t (T,) s, truth_nodes (T, N+1)
    m), over the result's times (every reading time): RMS error (m) at measured nodes (the
    two nodes of each sensed pontoon) and at the others; spread-to-error ratio (all nodes
    and times: sqrt((M + 1) / M) times the RMS ensemble std (ddof 1) over the RMS error of
    the ensemble mean, 1 for a reliable ensemble of M members: Fortin, Abaza, Anctil and
    Turcotte 2014, J. Hydrometeorology 15, "Why should ensemble spread match the RMSE of
    the ensemble mean?": E[(mean - truth)^2] = (M + 1) / M E[s^2] for a reliable ensemble;
    also Leutbecher and Palmer 2008; the factor is 1 when M is unknown); with
    ``open_loop_nodes`` (T, N+1) the open-loop twin's RMS errors and the ratios; with
    true_mass_kg and entry_time_s, the first time (s after entry) from which the mass
    estimate stays within mass_tolerance (relative) and the final relative mass error; NIS
    mean per degree of freedom."""
    truth = on_time_base(truth_t, truth_nodes, result.t)
    err = result.mean_m - truth
    n1 = truth.shape[1]
    sensed = sorted({k for k in layout.imu_pontoons + layout.gnss_pontoons})
    measured = np.zeros(n1, dtype=bool)
    measured[sensed] = True
    measured[[k + 1 for k in sensed]] = True

    M = result.members
    fortin = math.sqrt((M + 1) / M) if M >= 2 else 1.0

    def rms(a, cols):
        return float(np.sqrt(np.mean(a[:, cols] ** 2)))

    out = {'rms_measured_m': rms(err, measured), 'rms_unmeasured_m': rms(err, ~measured),
           'spread_to_error': float(fortin * np.sqrt(np.mean(result.std_m ** 2))
                                    / np.sqrt(np.mean(err ** 2))),
           'nis_per_dof': float(np.nansum(result.nis) / max(result.dof.sum(), 1)),
           'analyses': int(result.t.size), 'wall_time_s': result.wall_time_s,
           'measured_nodes': np.flatnonzero(measured).tolist()}
    if open_loop_nodes is not None:
        ol = on_time_base(truth_t, open_loop_nodes, result.t) - truth
        out['open_loop_rms_measured_m'] = rms(ol, measured)
        out['open_loop_rms_unmeasured_m'] = rms(ol, ~measured)
        out['unmeasured_ratio_to_open_loop'] = out['rms_unmeasured_m'] / out[
            'open_loop_rms_unmeasured_m']
    if true_mass_kg is not None:
        rel = np.abs(result.params_mean[:, 0] - true_mass_kg) / true_mass_kg
        out['mass_final_kg'] = float(result.params_mean[-1, 0])
        out['mass_final_std_kg'] = float(result.params_std[-1, 0])
        out['mass_final_rel_error'] = float(rel[-1])
        if entry_time_s is not None:
            bad = np.flatnonzero(rel > mass_tolerance)
            if bad.size == 0:
                out['mass_within_tol_after_entry_s'] = 0.0
            elif bad[-1] + 1 < result.t.size:
                t_ok = max(float(result.t[bad[-1] + 1]), entry_time_s)
                out['mass_within_tol_after_entry_s'] = t_ok - entry_time_s
            else:
                out['mass_within_tol_after_entry_s'] = math.inf
    return out
