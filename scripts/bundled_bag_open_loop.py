#!/usr/bin/env python3
"""The open-loop twin's error on a bundled sensor bag, and an estimate's, from their CSVs.

The prior twin of CONFIG without sensors (its own hinge play and vehicle mass) driven at
the bag's kinematics (``vehicle.speed`` and ``vehicle.start_x`` of the bag's truth, so the
vehicle is where the truth's is) against the bag's truth CSV, on the time base of an
``estimate --csv`` output; RMS (m) at the measured nodes (the two nodes of each sensed
pontoon, as ``experiment.score``) and at the others, for the open loop and for the
estimate (recomputed from its CSV: a check of the command's JSON), and their ratio.

    .venv/bin/python scripts/bundled_bag_open_loop.py CONFIG BAG EST.csv
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from floating_bridge_twin.analysis.estimation.truth_run import truth_model  # noqa: E402
from floating_bridge_twin.analysis.simulate import simulate  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.io.mcap_read import read_metadata  # noqa: E402


def _interp(t_from, y, t_to):
    return np.column_stack([np.interp(t_to, t_from, y[:, j]) for j in range(y.shape[1])])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('config', type=Path)
    ap.add_argument('bag', type=Path)
    ap.add_argument('estimate_csv', type=Path)
    args = ap.parse_args(argv)
    meta = {k: json.loads(v) for k, v in
            read_metadata(args.bag)['floating_bridge_twin.sensor_bag'].items()}
    veh = meta['truth_model']['vehicle']
    prior = truth_model(BridgeModel.from_yaml(args.config),
                        f'vehicle.speed={veh["speed"]!r},vehicle.start_x={veh["start_x"]!r}')
    truth = np.loadtxt(args.bag.parent / meta['truth_csv'], delimiter=',', skiprows=1)
    n1 = truth.shape[1] - 2
    est = np.genfromtxt(args.estimate_csv, delimiter=',', names=True)
    t = est['t']
    mean = np.column_stack([est[f'node_{j}'] for j in range(n1)])
    ol = simulate(prior, duration_s=float(truth[-1, 0]))
    tr = _interp(truth[:, 0], truth[:, 2:], t)
    ol_nodes = _interp(ol.t, ol.disp, t)
    sensed = sorted(set(meta['sensors']['imu_pontoons'] + meta['sensors']['gnss_pontoons']))
    measured = np.zeros(n1, dtype=bool)
    measured[sensed] = True
    measured[[k + 1 for k in sensed]] = True

    def rms(a, cols):
        return float(np.sqrt(np.mean(a[:, cols] ** 2)))

    out = {'config': args.config.name, 'bag': args.bag.name, 'rows': int(t.size),
           'open_loop_mass_kg': prior.vehicle_mass, 'open_loop_hinge_play_rad': prior.hinge_play,
           'open_loop_rms_measured_m': rms(ol_nodes - tr, measured),
           'open_loop_rms_unmeasured_m': rms(ol_nodes - tr, ~measured),
           'estimate_rms_measured_m': rms(mean - tr, measured),
           'estimate_rms_unmeasured_m': rms(mean - tr, ~measured)}
    out['unmeasured_ratio_to_open_loop'] = (out['estimate_rms_unmeasured_m']
                                            / out['open_loop_rms_unmeasured_m'])
    print(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
