"""Cost of the ensemble twin under bem water per second of data, by forecast water (issue 14
item 7 under issue 12's water; docs/estimation.md, "Under bem water").

N = 15 pontoons (msg_config/reference_50t.yaml, the default, deep-water database, solver.dt = 1 ms),
5 IMUs at 100 Hz (pontoons 0, 4, 7, 10, 14), a bem truth crossing's readings (vehicle on
from 1 s) assimilated every 5th reading by the TwinEstimator with each forecast water:
``bem`` (the bem ensemble kernel, one radiation state per member) and ``surrogate`` (the
coefficient kernel on the A_inf-diagonal surrogate); the wall time is split into the
forecast and the analysis. Also the bare member-step cost of the two kernels (500 steps of
M members, no analysis) beside the coefficient ensemble's on the coefficient scenario.
Prints the ratios measured in one run; results with the machine in benchmarks/README.md.

    nice -n 10 .venv/bin/python benchmarks/bench_estimator_bem.py [--members 32] [--seconds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings, TwinEstimator
from floating_bridge_twin.analysis.estimation.experiment import readings_table
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines import warm
from floating_bridge_twin.core.engines.ensemble import member_params, step_ensemble
from floating_bridge_twin.core.engines.ensemble_bem import (bem_member_params, radiation_states,
                                                            step_bem_ensemble)
from floating_bridge_twin.core.ensemble import EnsembleState
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state


def member_step_us(model, M: int, steps: int = 500) -> float:
    """us per member-step of the model's ensemble kernel (bem or coefficients), M members
    with a damping spread, a 50 t vehicle on the bridge, after 100 untimed steps."""
    s0 = equilibrium_state(model, vehicle_x=20.0, vehicle_speed=6.0)
    ens = EnsembleState.from_states([s0] * M, model)
    ds = np.linspace(0.5, 2.0, M)
    if model.hydro_model == 'bem':
        par, z = bem_member_params(model, M, damping_scale=ds), radiation_states(model, M)

        def one():
            step_bem_ensemble(model, ens, z, par=par)
    else:
        par = member_params(model, M, damping_scale=ds)

        def one():
            step_ensemble(model, ens, par=par)
    for _ in range(100):
        one()
    t0 = time.perf_counter()
    for _ in range(steps):
        one()
    return 1e6 * (time.perf_counter() - t0) / (steps * M)


def run(model, layout, t, y, water: str, members: int, every: int) -> dict:
    warm = TwinEstimator(model, layout, EstimatorSettings(members=members),
                         forecast_water=water, realtime=False)
    warm.forecast_to(0.02)
    warm.assimilate(y[1])
    est = TwinEstimator(model, layout, EstimatorSettings(members=members, mass_prior_kg=50000.0,
                                                         analysis_every=every),
                        forecast_water=water, realtime=False)
    fc = an = 0.0
    t_all = time.perf_counter()
    for k in range(t.size):
        t0 = time.perf_counter()
        est.forecast_to(float(t[k]), vehicle_x_m=-6.0 + 6.0 * est.t, vehicle_speed_m_s=6.0)
        t1 = time.perf_counter()
        if k % every == 0:
            est.assimilate(y[k])
        est.posterior()
        fc += t1 - t0
        an += time.perf_counter() - t1
    wall = time.perf_counter() - t_all
    data_s = float(t[-1])
    n_an = (t.size + every - 1) // every
    return {'forecast_water': est.forecast_water, 'wall_per_data_s': wall / data_s,
            'forecast_per_data_s': fc / data_s, 'analysis_per_data_s': an / data_s,
            'analysis_ms_each': 1e3 * an / n_an,
            'forecast_us_per_member_step': 1e6 * fc / (members * round(data_s / model.dt))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--seconds', type=float, default=3.0, help='data seconds (vehicle on at 1 s)')
    ap.add_argument('--every', type=int, default=EstimatorSettings().analysis_every)
    args = ap.parse_args()
    warm.warm_up(bem=True)
    model = BridgeModel.from_yaml(config_dir() / 'reference_50t.yaml').replace(
        vehicle_speed=6.0, vehicle_start_x=-6.0)
    coef = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    load0 = os.getloadavg()[0]
    out = {'members': args.members, 'pontoons': model.pontoons, 'dt_s': model.dt,
           'member_step_us': {'coefficients': member_step_us(coef, args.members),
                              'bem': member_step_us(model, args.members)}}
    out['member_step_ratio_bem_to_coefficients'] = (out['member_step_us']['bem']
                                                    / out['member_step_us']['coefficients'])
    layout = SensorLayout(imu_pontoons=(0, 4, 7, 10, 14), rate_hz=100.0)
    truth = run_truth(model.replace(vehicle_mass=65000.0), layout, seed=1,
                      duration_s=args.seconds)
    t, y = readings_table(layout, truth.imu)
    for water in ('bem', 'surrogate'):
        out[water] = run(model, layout, t, y, water, args.members, args.every)
    out['wall_ratio_bem_to_surrogate'] = (out['bem']['wall_per_data_s']
                                          / out['surrogate']['wall_per_data_s'])
    out['load_average_1min'] = [load0, os.getloadavg()[0]]
    out['cpus'] = os.cpu_count()
    print(json.dumps(out, indent=1))


if __name__ == '__main__':
    main()
