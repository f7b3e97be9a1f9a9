"""Twin experiments of the ensemble twin under bem water (docs/estimation.md, "Under bem
water"): the TRUTH is the bem model; the filter's forecast is either the bem ensemble
(``bem``) or the coefficient surrogate fitted to the bem modes (``surrogate``).

The reference bridge under bem (msg_config/reference_50t.yaml, the default: 15 pontoons, deep-water
database, solver.dt = 1 ms), the vehicle at 6 m/s entering at t = 1 s (start_x = -6 m);
IMUs on pontoons 0, 4, 7, 10, 14 at 100 Hz (0.02 m/s^2, 0.002 rad/s, 0.5 ms jitter), 32
members, 8 s of data, prior vehicle mass 50 t. Truths (all bem):

- ``bem_model_error``: hinge play x 1.5, both damping ratios x 2 (the viscous damping
  added to the radiation damping), vehicle 65 t (the prior 30 % off). The issue's "added
  mass +-20 %" has no key under bem (the added mass is the database's A_inf and memory),
  so it is left out of the truth; the surrogate still estimates an added-mass scale on its
  coefficients;
- ``bem_mass_only``: the prior model with a 65 t vehicle, the filter estimating the mass
  only;
- ``bem_model_error_dead`` / ``_dropout``: the model-error truth with pontoon 7's IMU
  silent / 10 % of the IMU messages lost.

``bem_model_error/bem_memory``: the bem forecast with the members' radiation states
analysed with the rest (``Forecast.analyse_memory``; measured worse, so off). Each
against five forecasts: ``bem``, ``surrogate`` (the A_inf-diagonal surrogate, method
``a_inf``, the default until h15cal), ``surrogate_modes`` (fitted to the 8 longest
modes), ``surrogate_band`` (A(omega_1) and B(omega_1) at the longest bem mode) and
``surrogate_bandmass`` (A(omega_1), the configured damping ratios: method ``band_mass``,
the node's default now); "open loop"
is the prior bem twin run without sensors (the twin the default scenario runs), and
``open_loop_surrogate`` that forecast's surrogate run open loop.
Writes docs/estimation_bem_study.json and prints the table of docs/estimation.md.

    nice -n 10 .venv/bin/python scripts/estimation_bem_study.py [--members 32] [--seconds 8]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
from floating_bridge_twin.analysis.estimation.experiment import (on_time_base, readings_table,
                                                                 run_estimator, score)
from floating_bridge_twin.analysis.estimation import forecast_water as fw
from floating_bridge_twin.analysis.estimation.forecast_water import coefficient_surrogate
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parents[1]
FIXED = dict(play_prior_rel=0.0, play_walk=0.0, damping_prior_rel=0.0, damping_walk=0.0,
             added_mass_prior_rel=0.0, added_mass_walk=0.0)
SPEED, START_X, PRIOR_T, TRUE_T = 6.0, -6.0, 50000.0, 65000.0


def cases(prior):
    err = prior.replace(hinge_play=prior.hinge_play * 1.5,
                        heave_damping_ratio=prior.heave_damping_ratio * 2,
                        pitch_damping_ratio=prior.pitch_damping_ratio * 2, vehicle_mass=TRUE_T)
    mass = prior.replace(vehicle_mass=TRUE_T)
    out = [('bem_model_error/bem_memory', err, 'bem_memory', {}, {})]
    for water in ('bem', 'surrogate', 'surrogate_modes', 'surrogate_band',
                  'surrogate_bandmass'):
        out += [(f'bem_model_error/{water}', err, water, {}, {}),
                (f'bem_mass_only/{water}', mass, water, FIXED, {}),
                (f'bem_model_error_dead/{water}', err, water, {}, {'dead': 7}),
                (f'bem_model_error_dropout/{water}', err, water, {}, {'dropout': 0.1})]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--only', help='run only these cases (comma-separated: a full case '
                    'name, or a part of names)')
    args = ap.parse_args()
    prior = BridgeModel.from_yaml(config_dir() / 'reference_50t.yaml').replace(
        vehicle_speed=SPEED, vehicle_start_x=START_X, vehicle_mass=PRIOR_T)
    imus = (0, 4, 7, 10, 14)
    t0 = time.perf_counter()
    fit = coefficient_surrogate(prior, method='a_inf')
    fit_m = coefficient_surrogate(prior, method='modes')
    fit_b = coefficient_surrogate(prior, method='band')
    fit_bm = coefficient_surrogate(prior, method='band_mass')
    fit_s = time.perf_counter() - t0
    print('surrogates', json.dumps([fit.summary(), fit_m.summary(), fit_b.summary()]),
          f'({fit_s:.2f} s)', flush=True)
    ol = simulate(prior, duration_s=args.seconds)
    # each surrogate run open loop ('': the a_inf one, also the bem rows' reference)
    ol_surrogate = {'': simulate(fit.model, duration_s=args.seconds).disp,
                    '_modes': simulate(fit_m.model, duration_s=args.seconds).disp,
                    '_band': simulate(fit_b.model, duration_s=args.seconds).disp,
                    '_bandmass': simulate(fit_bm.model, duration_s=args.seconds).disp}
    results, truths = {}, {}
    names = {c[0] for c in cases(prior)}
    for name, truth_model, water, fixed, opts in cases(prior):
        if args.only and not any(o == name or (o not in names and o in name)
                                 for o in args.only.split(',')):
            continue
        layout = SensorLayout(imu_pontoons=imus, timestamp_jitter_s=0.0005,
                              dropout_probability=opts.get('dropout', 0.0))
        key = (name.split('/')[0].replace('_dead', ''), opts.get('dropout', 0.0))
        if key not in truths:
            truths[key] = run_truth(truth_model, layout, seed=11, duration_s=args.seconds)
        truth = truths[key]
        t, y = readings_table(layout, truth.imu)
        if 'dead' in opts:
            j = imus.index(opts['dead'])
            y[:, 3 * j:3 * j + 3] = np.nan
        t1 = time.perf_counter()
        # surrogate_modes: the alternative surrogate (fitted to the modes), measured beside
        # bem_memory: the bem forecast with the radiation states analysed (measured worse)
        fw.DEFAULT_SURROGATE = {'surrogate_modes': 'modes',
                                'surrogate_band': 'band',
                                'surrogate_bandmass': 'band_mass'}.get(water, 'a_inf')
        fw.Forecast.analyse_memory_default = water == 'bem_memory'
        res = run_estimator(prior, layout, t, y, vehicle=lambda s: (START_X + SPEED * s, SPEED),
                            settings=EstimatorSettings(members=args.members, seed=5,
                                                       mass_prior_kg=PRIOR_T, **fixed),
                            forecast_water=water.split('_')[0])
        fw.DEFAULT_SURROGATE = 'a_inf'
        fw.Forecast.analyse_memory_default = False
        ol_s = ol_surrogate[water.replace('surrogate', '') if 'surrogate' in water else '']
        sc = score(res, truth.result.t, truth.result.disp, layout, true_mass_kg=TRUE_T,
                   entry_time_s=-START_X / SPEED, open_loop_nodes=ol.disp)
        sc_s = score(res, truth.result.t, truth.result.disp, layout, open_loop_nodes=ol_s)
        sc['open_loop_surrogate_rms_unmeasured_m'] = sc_s['open_loop_rms_unmeasured_m']
        sc['forecast_water'] = res.forecast_water
        sc['excluded'] = res.excluded
        sc['data_s'] = float(t[-1])
        sc['estimator_wall_s'] = time.perf_counter() - t1
        sc['wall_per_data_s'] = sc['estimator_wall_s'] / float(t[-1])
        sc['params_final'] = res.params_mean[-1].tolist()
        truth_on = on_time_base(truth.result.t, truth.result.disp, res.t)
        sc['rms_all_m'] = float(np.sqrt(np.mean((res.mean_m - truth_on) ** 2)))
        results[name] = sc
        print(name, json.dumps({k: v for k, v in sc.items() if k != 'measured_nodes'},
                               default=str), flush=True)
    if not args.only:
        out = ROOT / 'docs' / 'estimation_bem_study.json'
        out.write_text(json.dumps({'members': args.members, 'seconds': args.seconds,
                                   'surrogate': fit.summary(), 'surrogate_modes': fit_m.summary(),
                                   'surrogate_band': fit_b.summary(),
                                   'surrogate_band_mass': fit_bm.summary(),
                                   'surrogate_fit_s': fit_s,
                                   'cases': results}, indent=1, default=str) + '\n')
    _table(results)


def _table(results) -> None:
    print('| case / forecast | RMS unmeasured (m) | open loop bem (m) | ratio (goal <= 0.30) '
          '| spread/error (goal 0.7-1.3) | mass final (t) | within 10 % after entry (s, goal '
          '<= 5) | NIS/dof | wall s per s of data |')
    print('|---|---|---|---|---|---|---|---|---|')
    for name, sc in results.items():
        print(f"| {name} | {sc['rms_unmeasured_m']:.4f} | {sc['open_loop_rms_unmeasured_m']:.4f} "
              f"| {sc['unmeasured_ratio_to_open_loop']:.2f} | {sc['spread_to_error']:.2f} | "
              f"{sc['mass_final_kg'] / 1e3:.1f} +- {sc['mass_final_std_kg'] / 1e3:.1f} | "
              f"{sc['mass_within_tol_after_entry_s']:.2f} | {sc['nis_per_dof']:.2f} | "
              f"{sc['wall_per_data_s']:.2f} |")


if __name__ == '__main__':
    main()
