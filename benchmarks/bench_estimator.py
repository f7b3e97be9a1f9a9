"""Cost of the ensemble twin per second of data against real time (issue 14, item 7).

N = 15 pontoons, 32 members, 5 IMUs at 100 Hz (pontoons 0, 4, 7, 10, 14), solver.dt = 1 ms:
a truth crossing's readings (the vehicle on from 1 s; the truth is the configured model
with a 65 t vehicle) are assimilated by the TwinEstimator, analyses at every 5th reading
(20 Hz), as the node's child process (`runtime/assimilation_worker.py`) does. ``--config``
picks the scenario: `msg_config/reference_50t_coefficients.yaml` (the default; the
members step the configured coefficient model) or `msg_config/reference_50t.yaml` (the bem
default; the members step its coefficient surrogate, `forecast_water.py`, as in the node).

Prints, in one run, the wall and the CPU time (``time.process_time``, this process) per
second of data (< 1: faster than real time; real time = 1 / that), split into the forecast
(step_ensemble), the analysis (everything in ``assimilate``) and, inside the analysis, the
LETKF (``enkf.analyse``), the members' engine-parameter refresh and the projection of
members past their hinge stops (with how many members were projected). CPU seconds are
the measure on a shared machine: the wall time there depends on the others' load.
Results with the machine in benchmarks/README.md. ``--child`` also runs the node's child path
(:func:`child_path`) on the same readings.

    nice -n 10 .venv/bin/python benchmarks/bench_estimator.py [--config YAML] [--members 32]
        [--seconds 4] [--every 5] [--child]
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.analysis.estimation import estimator as estimator_module
from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings, TwinEstimator
from floating_bridge_twin.analysis.estimation.experiment import readings_table
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines.ensemble import warm_up
from floating_bridge_twin.core.model import BridgeModel


class Stage:
    """Wall and CPU seconds (and calls) spent inside a wrapped callable."""

    def __init__(self):
        self.wall = self.cpu = 0.0
        self.calls = self.rows = 0

    def wrap(self, fn):
        def timed(*a, **kw):
            w0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*a, **kw)
            finally:
                self.wall += time.perf_counter() - w0
                self.cpu += time.process_time() - c0
                self.calls += 1
                self.rows += (a[0].shape[0] if np.ndim(a[0]) == 2 else 1) if a else 0
        return timed


def child_path(model, layout, t, y, members: int, every: int = 5) -> dict:
    """CPU seconds per second of data of the node's child process's own path
    (``assimilation_worker.apply_batch`` on a ``SensorAssimilator``, the snapshots
    included), fed as the node feeds it at 100 Hz: every 10 ms the IMU messages stamped in
    that interval, the vehicle's sample and the clock time to advance to; analyses every
    ``every`` readings (what the node's catch-up does behind a backlog, runtime/assimilation.py
    CatchUp)."""
    from floating_bridge_twin.runtime.assimilation import SensorAssimilator
    from floating_bridge_twin.runtime.assimilation_worker import (Batch, VehicleHistory,
                                                                  apply_batch)
    settings = EstimatorSettings(members=members, mass_prior_kg=50000.0, analysis_every=every)
    sa = SensorAssimilator(model, layout, settings, vehicle_x_m=-6.0, vehicle_speed_m_s=6.0)
    history = VehicleHistory()
    pontoons = layout.imu_pontoons
    c0 = time.process_time()
    k, snaps = 0, 0
    for i in range(1, int(round(float(t[-1]) / 0.01)) + 1):
        now = 0.01 * i
        msgs = []
        while k < t.size and t[k] <= now + 1e-9:
            msgs += [('imu', float(t[k]), p, float(y[k, 3 * j]), float(y[k, 3 * j + 1]),
                      float(y[k, 3 * j + 2])) for j, p in enumerate(pontoons)]
            k += 1
        snap, _ = apply_batch(sa, history, Batch(msgs, [(now, -6.0 + 6.0 * now, 6.0)], now,
                                                 0.05, 30.0, -6.0 + 6.0 * now))
        snaps += snap is not None
    cpu = time.process_time() - c0
    return {'child_cpu_per_data_s': cpu / float(t[-1]), 'child_snapshots': snaps,
            'child_analyses': sa.est.nis.count}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--config', type=Path,
                    default=config_dir() / 'reference_50t_coefficients.yaml')
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--seconds', type=float, default=4.0, help='data seconds (vehicle on at 1 s)')
    ap.add_argument('--child', action='store_true',
                    help="also time the node's child path (apply_batch, snapshots included)")
    ap.add_argument('--every', type=int, default=EstimatorSettings().analysis_every,
                    help='analyse every so many readings (default: the estimator\'s)')
    args = ap.parse_args()
    model = BridgeModel.from_yaml(args.config).replace(vehicle_speed=6.0, vehicle_start_x=-6.0)
    layout = SensorLayout(imu_pontoons=(0, 4, 7, 10, 14), rate_hz=100.0)
    warm_up()
    truth = run_truth(model.replace(vehicle_mass=65000.0), layout, seed=1,
                      duration_s=args.seconds)
    t, y = readings_table(layout, truth.imu)
    # untimed: the estimator's own kernel signatures compile (or load from numba's cache)
    warm = TwinEstimator(model, layout, EstimatorSettings(members=args.members))
    warm.forecast_to(0.02)
    warm.assimilate(y[1])
    est = TwinEstimator(model, layout, EstimatorSettings(members=args.members,
                                                         mass_prior_kg=50000.0,
                                                         analysis_every=args.every))
    stages = {k: Stage() for k in ('forecast', 'analysis', 'letkf', 'param_refresh',
                                   'projection', 'posterior')}
    est._refresh_params = stages['param_refresh'].wrap(est._refresh_params)
    # the projection: all members at once (_project_rows), before one by one
    name = '_project_rows' if hasattr(est, '_project_rows') else '_project_heights'
    setattr(est, name, stages['projection'].wrap(getattr(est, name)))
    letkf = estimator_module.analyse
    estimator_module.analyse = stages['letkf'].wrap(letkf)
    forecast = stages['forecast'].wrap(est.forecast_to)
    assimilate = stages['analysis'].wrap(est.assimilate)
    posterior = stages['posterior'].wrap(est.posterior)
    try:
        w_all, c_all = time.perf_counter(), time.process_time()
        for k in range(t.size):
            forecast(float(t[k]), vehicle_x_m=-6.0 + 6.0 * est.t, vehicle_speed_m_s=6.0)
            if k % args.every == 0:
                assimilate(y[k])
            posterior()
        wall, cpu = time.perf_counter() - w_all, time.process_time() - c_all
    finally:
        estimator_module.analyse = letkf
    data_s = float(t[-1])
    n_an = stages['analysis'].calls
    out = {'config': args.config.name, 'forecast_water': est.forecast_water.split(' (')[0],
           'members': args.members, 'analysis_every': args.every, 'analyses': n_an,
           'pontoons': model.pontoons, 'imus': 5, 'rate_hz': 100.0, 'dt_s': model.dt,
           'data_s': data_s, 'wall_s': wall, 'cpu_s': cpu,
           'wall_per_data_s': wall / data_s, 'cpu_per_data_s': cpu / data_s,
           'realtime_factor_cpu': data_s / cpu,
           'cpu_per_data_s_by_stage': {k: v.cpu / data_s for k, v in stages.items()},
           'analysis_cpu_ms_each': 1e3 * stages['analysis'].cpu / max(n_an, 1),
           'letkf_cpu_ms_each': 1e3 * stages['letkf'].cpu / max(n_an, 1),
           'param_refresh_cpu_ms_each': 1e3 * stages['param_refresh'].cpu
           / max(stages['param_refresh'].calls, 1),
           'members_projected_per_analysis': stages['projection'].rows / max(n_an, 1),
           'forecast_cpu_us_per_member_step': 1e6 * stages['forecast'].cpu / (
               args.members * round(data_s / model.dt)),
           'mass_end_kg': float(est.posterior().params_mean[0]),
           'load_average_1min': os.getloadavg()[0], 'cpus': os.cpu_count()}
    if args.child:
        out.update(child_path(model, layout, t, y, args.members, args.every))
    print(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
