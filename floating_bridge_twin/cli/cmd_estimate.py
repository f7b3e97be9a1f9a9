"""``floating-bridge-twin estimate CONFIG BAG --csv OUT``: the ensemble twin on a sensor bag.

Reads the bag's pontoon sensors (:mod:`floating_bridge_twin.io.sensor_input`; the layout is
the bag's ``floating_bridge_twin.sensor_bag`` metadata, else the ``sensors`` section of
``--params``) and vehicle topics (position and speed, dead-reckoned between fixes by
:class:`~floating_bridge_twin.io.bag_input.VehicleTracker`), runs the
:class:`~floating_bridge_twin.analysis.estimation.estimator.TwinEstimator` with ``--members``
members from the scenario CONFIG (the prior twin; its ``vehicle.mass`` is the mass prior,
or the bag's first ``vehicle/mass`` with ``--mass-prior-from-bag``) and writes
``t, node_0..node_N, std_0..std_N, mass_kg, mass_std_kg`` (s, m, m, kg, kg) on the truth
CSV's time base (``--truth``) or at the analysis times. Prints a JSON summary (with
``--truth``: RMS errors at the measured and unmeasured nodes, spread-to-error ratio, mass
convergence, NIS per degree of freedom).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from floating_bridge_twin.cli.main import _check_csv_path, register

__all__ = ['estimate', 'read_truth_csv']


def read_truth_csv(path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (T,) s, vehicle_x (T,) m, nodes (T, N+1) m) of a ``simulate --csv`` file."""
    from floating_bridge_twin.core.errors import InputError
    try:
        data = np.loadtxt(path, delimiter=',', skiprows=1, ndmin=2)
    except (OSError, ValueError) as err:
        raise InputError(f'--truth {str(path)!r}: cannot read it as a simulate --csv file '
                         f'({err})') from err
    if data.shape[1] < 3:
        raise InputError(f'--truth {str(path)!r} has {data.shape[1]} columns; want t, '
                         f'vehicle_x, node_0..node_N')
    return data[:, 0], data[:, 1], data[:, 2:]


def _layout(bag, params):
    from floating_bridge_twin.analysis.estimation.sensors import (SensorLayout,
                                                                   load_sensor_layout)
    from floating_bridge_twin.core.config import config_dir
    from floating_bridge_twin.core.errors import InputError
    from floating_bridge_twin.io.mcap_read import read_metadata
    if params is None:
        meta = read_metadata(bag).get('floating_bridge_twin.sensor_bag', {})
        if 'sensors' in meta:
            return SensorLayout.from_mapping(json.loads(meta['sensors']), source=f'{bag} metadata')
        params = config_dir() / 'twin_params.yaml'
    lay = load_sensor_layout(params)
    if lay is None:
        raise InputError(f'--params {str(params)!r} has no sensors section')
    return lay


def estimate(config, bag, csv, *, members: int = 32, truth=None, seed: int = 0,
             mass_prior_from_bag: bool = False, params=None) -> dict:
    """Run the estimate (module doc); returns the JSON summary."""
    from floating_bridge_twin.analysis.estimation.estimator import EstimatorSettings
    from floating_bridge_twin.analysis.estimation.experiment import (on_time_base,
                                                                     run_estimator, score)
    from floating_bridge_twin.core.errors import InputError
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.io.bag_input import VehicleTracker, read_vehicle_bag
    from floating_bridge_twin.io.sensor_input import read_sensor_bag
    _check_csv_path(csv)
    if isinstance(members, bool) or not isinstance(members, int) or members < 2:
        raise InputError(f'--members must be an integer >= 2, got {members!r}')
    model = BridgeModel.from_yaml(config)
    layout = _layout(bag, params).check_bridge(model.pontoons)
    readings = read_sensor_bag(bag, layout, model.pontoon_length)
    vin = read_vehicle_bag(bag)
    mass0 = model.vehicle_mass
    if mass_prior_from_bag:
        if len(vin.mass) == 0:
            raise InputError(f'--mass-prior-from-bag: {str(bag)!r} has no vehicle/mass message')
        mass0 = float(vin.mass.value[0])
    tracker = VehicleTracker(default_mass_kg=mass0, initial_speed_m_s=model.vehicle_speed)
    events = vin.schedule()
    state = {'i': 0}
    t0 = readings.t0_ns

    def vehicle(t_s: float):
        t_ns = t0 + int(round(t_s * 1e9))
        while state['i'] < len(events) and events[state['i']].t_ns <= t_ns:
            tracker.update(events[state['i']])
            state['i'] += 1
        e = tracker.estimate(t_ns)
        x = e.x_m if e.has_position else model.vehicle_start_x + model.vehicle_speed * t_s
        return float(x), float(e.speed_m_s)

    settings = EstimatorSettings(members=int(members), seed=int(seed), mass_prior_kg=mass0)
    res = run_estimator(model, layout, readings.t_s, readings.y, vehicle=vehicle,
                        settings=settings)
    summary = {'bag': str(bag), 'config': str(config), 'members': int(members),
               'seed': int(seed), 'mass_prior_kg': mass0, 'analyses': int(res.t.size),
               'counts': readings.counts, 'excluded': res.excluded,
               'wall_time_s': res.wall_time_s,
               'data_s': float(res.t[-1]) if res.t.size else 0.0,
               'mass_final_kg': float(res.params_mean[-1, 0]),
               'mass_final_std_kg': float(res.params_std[-1, 0]),
               'hinge_play_final_rad': float(res.params_mean[-1, 1]),
               'damping_scale_final': float(res.params_mean[-1, 2]),
               'added_mass_scale_final': float(res.params_mean[-1, 3]),
               'nis_per_dof': float(np.nansum(res.nis) / max(int(res.dof.sum()), 1))}
    if truth is not None:
        tt, tx, tn = read_truth_csv(truth)
        if tn.shape[1] != model.pontoons + 1:
            raise InputError(f'--truth {str(truth)!r} has {tn.shape[1]} node columns; the '
                             f'bridge has {model.pontoons + 1} nodes')
        entry = float(np.interp(0.0, tx, tt)) if tx[0] < 0 <= tx[-1] else 0.0
        true_mass = _true_mass(bag)
        summary['score'] = score(res, tt, tn, layout, true_mass_kg=true_mass,
                                 entry_time_s=entry)
        t_out = tt
    else:
        t_out = res.t
    cols = np.column_stack([t_out, on_time_base(res.t, res.mean_m, t_out),
                            on_time_base(res.t, res.std_m, t_out),
                            on_time_base(res.t, res.params_mean[:, 0], t_out),
                            on_time_base(res.t, res.params_std[:, 0], t_out)])
    n1 = model.pontoons + 1
    head = ','.join(['t'] + [f'node_{j}' for j in range(n1)] + [f'std_{j}' for j in range(n1)]
                    + ['mass_kg', 'mass_std_kg'])
    try:
        np.savetxt(csv, cols, delimiter=',', header=head, comments='',
                   fmt=['%.6f'] + ['%.9e'] * (2 * n1) + ['%.3f', '%.3f'])
    except OSError as err:
        raise InputError(f'--csv {str(csv)!r}: cannot write it: {err.strerror or err}') from err
    summary['csv'] = str(csv)
    return summary


def _true_mass(bag) -> float | None:
    """The truth's vehicle mass from a make-sensor-bag bag's metadata (None if absent)."""
    from floating_bridge_twin.io.mcap_read import read_metadata
    meta = read_metadata(bag).get('floating_bridge_twin.sensor_bag', {})
    try:
        return float(json.loads(meta['truth_model'])['vehicle']['mass'])
    except (KeyError, ValueError, TypeError):
        return None


def _finite(obj):
    """``obj`` with every non-finite float as None (strict JSON: a mass that never came
    within the tolerance is ``null``, not ``Infinity``)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    return obj


def _cmd(args) -> int:
    summary = estimate(args.config, args.bag, args.csv, members=args.members, truth=args.truth,
                       seed=args.seed, mass_prior_from_bag=args.mass_prior_from_bag,
                       params=args.params)
    json.dump(_finite(summary), sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


def _add(sub) -> None:
    p = sub.add_parser('estimate', help='run the ensemble Kalman twin on a sensor bag; '
                       'CSV of node displacements with their spread and the vehicle mass')
    p.add_argument('config', help='scenario YAML (the prior twin)')
    p.add_argument('bag', help='MCAP bag with bridge/pontoon_imu (and vehicle topics)')
    p.add_argument('--csv', required=True, metavar='OUT.csv', help='estimate to write')
    p.add_argument('--members', type=int, default=32, help='ensemble members (default 32)')
    p.add_argument('--truth', metavar='TRUTH.csv', help='truth history (make-sensor-bag)')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--params', help='parameters file with the sensors section (default: the '
                   "bag's metadata, else the bundled msg_config/twin_params.yaml)")
    p.add_argument('--mass-prior-from-bag', action='store_true',
                   help="mass prior from the bag's vehicle/mass, not the config's vehicle.mass")
    p.set_defaults(func=_cmd)


register(_add)
