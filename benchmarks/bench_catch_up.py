"""The node's child process on a machine slower than its data, with and without catch-up
(issue 14, items 4 and 7; runtime/assimilation.py ``CatchUp``).

N = 15 pontoons, 32 members, 5 IMUs at 100 Hz (pontoons 0, 4, 7, 10, 14), the coefficient
scenario, a truth crossing with a 65 t vehicle against a 50 t prior (as
``bench_estimator.py``). The child's request loop is emulated on an emulated clock: a
request carries every reading stamped up to its clock time and is run through
``assimilation_worker.apply_batch`` (the child's own code); it "takes" ``--slow`` times the
CPU seconds it took here, rounded up to the node's 10 ms tick, and the next request is
handed over at that tick, as ``SensorFusion._exchange`` does. ``--slow`` 2 emulates a
machine (or a load) that gives the child half the CPU this process had.

Prints, for each slowdown and catch-up off / on (medians of ``--repeat`` interleaved runs,
and each run): the CPU s per s of data, the analyses
and those the catch-up left out, the posterior's lag behind the clock (the largest, and
the share of the run's clock time it was within ``MAX_POSTERIOR_LAG_S``, when the node
publishes it), the intervals the catch-up used, and the RMS error (m) of the published
mean's node displacements against the truth at the posterior's time (all nodes, from
the vehicle's entry on). Results with the machine in benchmarks/README.md.

    nice -n 10 .venv/bin/python benchmarks/bench_catch_up.py [--seconds 10]
        [--slow 1.5,2,2.5] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from collections import Counter

import numpy as np

from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
from floating_bridge_twin.analysis.estimation.experiment import readings_table
from floating_bridge_twin.analysis.estimation.sensors import SensorLayout
from floating_bridge_twin.analysis.estimation.truth_run import run_truth
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines.ensemble import warm_up
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.runtime.assimilation import SensorAssimilator
from floating_bridge_twin.runtime.assimilation_worker import Batch, VehicleHistory, apply_batch
from floating_bridge_twin.runtime.sensor_fusion import MAX_POSTERIOR_LAG_S

TICK_S = 0.01


def emulate(model, layout, t, y, truth, slow: float, catch_up: bool, members: int) -> dict:
    """One emulated run (module doc)."""
    sa = SensorAssimilator(model, layout, EstimatorSettings(members=members,
                                                            mass_prior_kg=50000.0),
                           vehicle_x_m=-6.0, vehicle_speed_m_s=6.0, catch_up=catch_up)
    hist = VehicleHistory()
    pontoons = layout.imu_pontoons
    end = float(t[-1])
    clock, k, cpu_all = TICK_S, 0, 0.0
    snap, within, lag_max, every, errs = None, 0.0, 0.0, Counter(), []
    entry = 6.0 / 6.0                    # the vehicle's front reaches the deck at ~1 s
    while sa.est.t < float(t[-1]) - 1e-6:         # until the last reading is analysed
        msgs = []
        while k < t.size and t[k] <= clock + 1e-9:
            msgs += [('imu', float(t[k]), p, float(y[k, 3 * j]), float(y[k, 3 * j + 1]),
                      float(y[k, 3 * j + 2])) for j, p in enumerate(pontoons)
                     if np.isfinite(y[k, 3 * j])]
            k += 1
        now = min(clock, end + 0.02)             # no empty sample times past the data
        x = -6.0 + 6.0 * now
        c0 = time.process_time()
        new, _ = apply_batch(sa, hist, Batch(msgs, [(now, x, 6.0)], now, 0.05, 30.0, x))
        cpu = time.process_time() - c0
        cpu_all += cpu
        busy = max(math.ceil(slow * cpu / TICK_S - 1e-9), 1) * TICK_S
        # until the reply (clock + busy) the previous posterior is the published one
        if snap is not None:
            lo, hi = clock - snap.t, clock + busy - snap.t
            lag_max = max(lag_max, hi)
            within += min(max(MAX_POSTERIOR_LAG_S - lo, 0.0), hi - lo)
        if new is not None:
            snap = new
            every[snap.analysis_every] += 1
            i = int(round(snap.t / model.dt))
            if snap.t >= entry and i < truth.result.disp.shape[0]:
                errs.append(float(np.sqrt(np.mean((snap.mean_m - truth.result.disp[i]) ** 2))))
        clock = round(clock + busy, 9)
    return {'slow': slow, 'catch_up': catch_up,
            'cpu_per_data_s': cpu_all / end, 'emulated_per_data_s': slow * cpu_all / end,
            'analyses': sa.est.nis.count, 'thinned': sa.thinned,
            'lag_max_s': lag_max, 'share_published': within / max(clock - TICK_S, 1e-9),
            'requests_by_every': dict(sorted(every.items())),
            'rms_published_m': float(np.sqrt(np.mean(np.square(errs)))) if errs else math.nan,
            'mass_end_kg': float(snap.mass_kg) if snap is not None else math.nan}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seconds', type=float, default=10.0, help='data seconds')
    ap.add_argument('--slow', default='1.5,2,2.5', help='slowdowns (comma-separated)')
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--repeat', type=int, default=3, help='runs of each case (medians)')
    args = ap.parse_args()
    model = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        vehicle_speed=6.0, vehicle_start_x=-6.0)
    layout = SensorLayout(imu_pontoons=(0, 4, 7, 10, 14), rate_hz=100.0)
    warm_up()
    truth = run_truth(model.replace(vehicle_mass=65000.0), layout, seed=1,
                      duration_s=args.seconds)
    t, y = readings_table(layout, truth.imu)
    # untimed: the kernels and the snapshot's paths load
    emulate(model, layout, t[:20], y[:20], truth, 1.0, True, args.members)
    # interleaved repeats: the CPU time of one run varies by +-10 % with the others' load
    rows = [emulate(model, layout, t, y, truth, float(s), c, args.members)
            for _ in range(args.repeat) for s in args.slow.split(',') for c in (False, True)]
    median = {}
    for r in rows:
        median.setdefault(f"slow {r['slow']:g}, catch_up {r['catch_up']}", []).append(r)
    keys = ('emulated_per_data_s', 'lag_max_s', 'share_published', 'thinned',
            'rms_published_m', 'mass_end_kg')
    median = {name: {k: float(np.median([r[k] for r in rs])) for k in keys}
              for name, rs in median.items()}
    print(json.dumps({'data_s': float(t[-1]), 'members': args.members, 'repeat': args.repeat,
                      'median': median, 'rows': rows,
                      'load_average_1min': os.getloadavg()[0], 'cpus': os.cpu_count()},
                     indent=1))


if __name__ == '__main__':
    main()
