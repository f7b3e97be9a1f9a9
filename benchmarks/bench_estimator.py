"""Cost of the ensemble twin per second of data against real time (issue 14, item 7).

N = 15 pontoons (msg_config/reference_50t_coefficients.yaml: the ensemble kernel takes the
coefficient water only; solver.dt = 1 ms), 32 members, 5 IMUs at
100 Hz (pontoons 0, 4, 7, 10, 14): a truth crossing's readings are assimilated by the
TwinEstimator and the wall time is split into the forecast (step_ensemble, 10 steps of
1 ms per analysis), the analysis (LETKF and the coordinate maps) and the rest. Prints the
wall time per second of data (< 1: faster than real time) in one run; results with the
machine in benchmarks/README.md.

    nice -n 10 .venv/bin/python benchmarks/bench_estimator.py [--members 32] [--seconds 4]
"""

from __future__ import annotations

import argparse
import json
import os
import time

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings, TwinEstimator
from floating_bridge_twin.analysis.estimation.experiment import readings_table
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines.ensemble import warm_up
from floating_bridge_twin.core.model import BridgeModel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--seconds', type=float, default=4.0, help='data seconds (vehicle on at 1 s)')
    ap.add_argument('--every', type=int, default=EstimatorSettings().analysis_every,
                    help='analyse every so many readings (default: the estimator\'s)')
    args = ap.parse_args()
    model = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        vehicle_speed=6.0, vehicle_start_x=-6.0)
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
    timers = {'forecast_s': 0.0, 'analysis_s': 0.0}
    t_all = time.perf_counter()
    for k in range(t.size):
        t0 = time.perf_counter()
        est.forecast_to(float(t[k]), vehicle_x_m=-6.0 + 6.0 * est.t, vehicle_speed_m_s=6.0)
        t1 = time.perf_counter()
        if k % args.every == 0:
            est.assimilate(y[k])
        est.posterior()
        timers['forecast_s'] += t1 - t0
        timers['analysis_s'] += time.perf_counter() - t1
    wall = time.perf_counter() - t_all
    data_s = float(t[-1])
    n_an = (t.size + args.every - 1) // args.every
    out = {'members': args.members, 'analysis_every': args.every, 'analyses_done': n_an, 'pontoons': model.pontoons, 'imus': 5, 'rate_hz': 100.0,
           'dt_s': model.dt, 'data_s': data_s, 'analyses': int(t.size), 'wall_s': wall,
           'wall_per_data_s': wall / data_s,
           'forecast_per_data_s': timers['forecast_s'] / data_s,
           'analysis_per_data_s': timers['analysis_s'] / data_s,
           'analysis_ms_each': 1e3 * timers['analysis_s'] / n_an,
           'forecast_us_per_member_step': 1e6 * timers['forecast_s'] / (
               args.members * round(data_s / model.dt)),
           'load_average_1min': os.getloadavg()[0], 'cpus': os.cpu_count()}
    print(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
