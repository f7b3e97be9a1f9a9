"""Twin experiments of the ensemble twin (docs/estimation.md): regenerates every figure and
number of that document, seeded.

The reference bridge (msg_config/reference_50t.yaml: 15 pontoons, solver.dt = 1 ms) with
the vehicle at 6 m/s entering at t = 1 s (start_x = -6 m); IMUs on pontoons 0, 4, 7, 10,
14 at 100 Hz (noise 0.02 m/s^2, 0.002 rad/s, stamp jitter 0.5 ms); 32 members; 8 s of
data. The prior twin is the scenario with a 50 t vehicle; the truths:

- ``model_error+20`` / ``model_error-20``: hinge play x 1.5, both damping ratios x 2, both
  added-mass coefficients x 1.2 / x 0.8, vehicle 65 t (the prior 30 % off); the filter
  estimates the mass, the play, a damping scale and an added-mass scale;
- ``model_error+20_mass_only``: the ``model_error+20`` truth, the filter estimating the
  mass only (play, damping and added mass held at the prior's);
- ``mass_only``: the prior model but a 65 t vehicle; the filter estimates the mass only;
- ``mass_only_dead``: as ``mass_only`` with the IMU of pontoon 7 silent from the start;
- ``mass_only_dropout``: as ``mass_only`` with 10 % of the IMU messages lost;
- ``model_error+20_dead`` / ``_dropout``: the model-error truth with pontoon 7's IMU silent /
  10 % of the IMU messages lost;
- ``model_error+-20_seed1/2``: the model-error cases with other filter seeds (5 elsewhere).

Writes docs/figures/estimation_mass.png, docs/figures/estimation_rms.png and
docs/estimation_study.json, and prints the table of docs/estimation.md.

    nice -n 10 .venv/bin/python scripts/estimation_study.py [--members 32] [--seconds 8]

(~8 min under load ~7.) Trials (docs/estimation.md "Calibrating the spread"): ``--only
a,b`` runs those cases, ``--set KEY=VALUE`` (repeatable; ``filter.KEY`` for the LETKF's
settings) changes an EstimatorSettings field for every case, ``--json OUT`` writes the
results there; with --only or --set the docs' JSON and figures are left alone.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.analysis.estimation.estimator import PARAMETERS, EstimatorSettings
from floating_bridge_twin.analysis.estimation.experiment import (on_time_base, readings_table,
                                                                 run_estimator, score)
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parents[1]
#: The prior twin's scenario: a coefficient-water config (the ensemble kernel refuses bem
#: water). The one place the study names it.
PRIOR_CONFIG = 'reference_50t_coefficients.yaml'
FIXED = dict(play_prior_rel=0.0, play_walk=0.0, damping_prior_rel=0.0, damping_walk=0.0,
             added_mass_prior_rel=0.0, added_mass_walk=0.0)
SPEED, START_X, PRIOR_T, TRUE_T = 6.0, -6.0, 50000.0, 65000.0


def cases(prior):
    def model_error(am):
        return prior.replace(hinge_play=prior.hinge_play * 1.5,
                             heave_damping_ratio=prior.heave_damping_ratio * 2,
                             pitch_damping_ratio=prior.pitch_damping_ratio * 2,
                             added_mass_coefficient=prior.added_mass_coefficient * am,
                             added_pitch_inertia_coefficient=prior.added_pitch_inertia_coefficient
                             * am, vehicle_mass=TRUE_T)
    mass = prior.replace(vehicle_mass=TRUE_T)
    return [('model_error+20', model_error(1.2), {}, {}),
            ('model_error-20', model_error(0.8), {}, {}),
            ('model_error+20_mass_only', model_error(1.2), FIXED, {}),
            ('mass_only', mass, FIXED, {}),
            ('mass_only_dead', mass, FIXED, {'dead': 7}),
            ('mass_only_dropout', mass, FIXED, {'dropout': 0.1}),
            ('model_error+20_dead', model_error(1.2), {}, {'dead': 7}),
            ('model_error+20_dropout', model_error(1.2), {}, {'dropout': 0.1}),
            # the same truths, other seeds of the filter's random streams (initial members,
            # random walks): how much the model-error results depend on the draw
            ('model_error+20_seed1', model_error(1.2), {}, {'seed': 1}),
            ('model_error+20_seed2', model_error(1.2), {}, {'seed': 2}),
            ('model_error-20_seed1', model_error(0.8), {}, {'seed': 1}),
            ('model_error-20_seed2', model_error(0.8), {}, {'seed': 2})]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--only', help='run only these cases (comma-separated names); the '
                    'docs JSON and figures are then not written')
    ap.add_argument('--set', action='append', default=[], metavar='KEY=VALUE',
                    help='an EstimatorSettings field (filter.<field> for FilterSettings) '
                    'for every case, e.g. --set param_spread_floor=0.1 (trials)')
    ap.add_argument('--json', help='also write the results to this JSON file')
    args = ap.parse_args()
    only = set(args.only.split(',')) if args.only else None
    overrides, filt = _overrides(args.set)
    prior = BridgeModel.from_yaml(config_dir() / PRIOR_CONFIG).replace(
        vehicle_speed=SPEED, vehicle_start_x=START_X, vehicle_mass=PRIOR_T)
    imus = (0, 4, 7, 10, 14)
    ol = simulate(prior, duration_s=args.seconds)
    results, tracks = {}, {}
    for name, truth_model, fixed, opts in cases(prior):
        if only is not None and name not in only:
            continue
        layout = SensorLayout(imu_pontoons=imus, timestamp_jitter_s=0.0005,
                              dropout_probability=opts.get('dropout', 0.0))
        t0 = time.perf_counter()
        truth = run_truth(truth_model, layout, seed=11, duration_s=args.seconds)
        t, y = readings_table(layout, truth.imu)
        if 'dead' in opts:
            j = imus.index(opts['dead'])
            y[:, 3 * j:3 * j + 3] = np.nan
        res = run_estimator(prior, layout, t, y, vehicle=lambda s: (START_X + SPEED * s, SPEED),
                            settings=EstimatorSettings(members=args.members,
                                                       seed=opts.get('seed', 5),
                                                       mass_prior_kg=PRIOR_T,
                                                       **{**overrides, **fixed}, **filt))
        sc = score(res, truth.result.t, truth.result.disp, layout, true_mass_kg=TRUE_T,
                   entry_time_s=-START_X / SPEED, open_loop_nodes=ol.disp)
        sc['excluded'] = res.excluded
        sc['obs_std_final'] = res.obs_std_final
        sc['obs_std_diagnosed'] = res.obs_std_diagnosed
        sc['params_final'] = dict(zip(PARAMETERS, res.params_mean[-1].tolist()))
        sc['params_final_std'] = dict(zip(PARAMETERS, res.params_std[-1].tolist()))
        sc['data_s'] = float(t[-1])
        sc['case_wall_s'] = time.perf_counter() - t0
        results[name] = sc
        print(name, json.dumps({k: v for k, v in sc.items() if k != 'measured_nodes'}),
              flush=True)
        truth_on = on_time_base(truth.result.t, truth.result.disp, res.t)
        ol_on = on_time_base(truth.result.t, ol.disp, res.t)
        if 'seed' in opts:
            continue                        # in the table and the JSON, not the figures
        tracks[name] = (res.t, res.params_mean[:, 0], res.params_std[:, 0],
                        np.sqrt(np.mean((res.mean_m - truth_on) ** 2, axis=1)),
                        np.sqrt(np.mean((ol_on - truth_on) ** 2, axis=1)),
                        np.sqrt(np.mean(res.std_m ** 2, axis=1)))
    out = ROOT / 'docs' / 'estimation_study.json'
    if args.json:
        Path(args.json).write_text(json.dumps({'members': args.members, 'set': args.set,
                                               'cases': results}, indent=1, default=str))
    if not args.only and not args.set:
        out.write_text(json.dumps({'members': args.members, 'seconds': args.seconds,
                                   'cases': results}, indent=1, default=str) + '\n')
        _figures(tracks)
    _table(results)


def _overrides(items):
    """``--set`` items -> (EstimatorSettings keywords, {'filter': FilterSettings} or {})."""
    import dataclasses

    import yaml

    from floating_bridge_twin.analysis.estimation.enkf import FilterSettings
    est, filt = {}, {}
    for item in items:
        key, sep, value = item.partition('=')
        if not sep:
            raise SystemExit(f'--set {item!r}: want KEY=VALUE')
        (filt if key.startswith('filter.') else est)[key.removeprefix('filter.')] = \
            yaml.safe_load(value)
    if not filt:
        return est, {}
    base = EstimatorSettings().filter
    return est, {'filter': dataclasses.replace(base, **filt)}


def _figures(tracks) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    figdir = ROOT / 'docs' / 'figures'
    figdir.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (t, m, s, *_rest) in tracks.items():
        ax.plot(t, m / 1e3, label=name)
        ax.fill_between(t, (m - s) / 1e3, (m + s) / 1e3, alpha=0.15)
    ax.axhline(TRUE_T / 1e3, color='k', ls='--', lw=1, label='truth 65 t')
    ax.axhspan(0.9 * TRUE_T / 1e3, 1.1 * TRUE_T / 1e3, color='k', alpha=0.07)
    ax.axvline(-START_X / SPEED, color='grey', lw=1)
    ax.set_xlabel('t (s); the vehicle enters at 1 s')
    ax.set_ylabel('vehicle mass estimate (t), mean +- std')
    ax.set_ylim(0, 120)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(figdir / 'estimation_mass.png', dpi=110)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for name, (t, _m, _s, e, o, sp) in tracks.items():
        line, = ax.semilogy(t, e, label=f'{name}: error')
        ax.semilogy(t, sp, ls=':', color=line.get_color(), label=f'{name}: spread')
    first = next(iter(tracks.values()))
    ax.semilogy(first[0], first[4], 'k--', label='open loop (model_error+20)')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('RMS over nodes (m)')
    ax.set_ylim(1e-4, 2.0)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(figdir / 'estimation_rms.png', dpi=110)


def _table(results) -> None:
    print('| case | RMS unmeasured (m) | open loop (m) | ratio (goal <= 0.30) | spread/error '
          '(goal 0.7-1.3) | mass final (t) | within 10 % after entry (s, goal <= 5) | '
          'NIS/dof |')
    print('|---|---|---|---|---|---|---|---|')
    for name, sc in results.items():
        print(f"| {name} | {sc['rms_unmeasured_m']:.4f} | {sc['open_loop_rms_unmeasured_m']:.4f} "
              f"| {sc['unmeasured_ratio_to_open_loop']:.2f} | {sc['spread_to_error']:.2f} | "
              f"{sc['mass_final_kg'] / 1e3:.1f} +- {sc['mass_final_std_kg'] / 1e3:.1f} | "
              f"{sc['mass_within_tol_after_entry_s']:.2f} | {sc['nis_per_dof']:.2f} |")


if __name__ == '__main__':
    main()
