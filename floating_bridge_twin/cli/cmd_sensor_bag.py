"""``floating-bridge-twin make-sensor-bag CONFIG --out BAG``: measurement bags from a ground truth.

Runs the truth crossing (the scenario CONFIG with the ``--truth KEY=VALUE,...``
perturbations, keys the YAML paths of the scenario; the run starts at t = 0 with the
vehicle at ``vehicle.start_x`` and ``vehicle.speed``, as ``simulate``) and samples the
pontoon sensors of the ``sensors`` section of the parameters file (``--params``, default
the bundled ``msg_config/twin_params.yaml``), with the flags overriding it
(:mod:`floating_bridge_twin.analysis.estimation.truth_run`). Writes one MCAP bag with

- ``vehicle/speed`` and ``vehicle/position`` as the bundled vehicle bags have them
  (:func:`floating_bridge_twin.io.vehicle_profiles.sample_sensors` with its defaults:
  50 Hz and 10 Hz, noise 0.02 m/s and 0.05 m) of the truth's constant-speed vehicle, and
  ``vehicle/mass`` only with ``--with-mass`` (the estimator is to find it);
- ``bridge/pontoon_imu`` (and ``bridge/pontoon_gnss`` with GNSS pontoons), log time =
  true sample time + a latency uniform in 1-5 ms, ``header.stamp`` with the jitter;

time base 2025-01-01T00:00:00Z = run t 0 s, and beside it ``<bag stem>_truth.csv``
(``simulate --csv``'s columns, t in s from the start of the run; every solver step, or
``--truth-rate-hz`` rows per second). Prints a JSON summary.
An existing bag is refused without ``--force``. Every argument is checked before the run.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from floating_bridge_twin.cli.main import register

__all__ = ['make_sensor_bag', 'parse_pontoons', 'parse_levels', 'truth_csv_path']

#: --noise / --bias keys -> SensorLayout fields (noise, bias).
_LEVEL_KEYS = {'accel': ('accel_noise_m_s2', 'accel_bias_m_s2'),
               'gyro': ('gyro_noise_rad_s', 'gyro_bias_rad_s'),
               'gnss': ('gnss_noise_m', 'gnss_bias_m')}
#: Latency of the sensor messages (s): log time = sample time + U(lo, hi).
LATENCY_S = (0.001, 0.005)


def parse_pontoons(text: str | None, flag: str) -> tuple[int, ...] | None:
    """``'0,4,7'`` -> (0, 4, 7); '' -> (); None -> None (not given)."""
    from floating_bridge_twin.core.errors import InputError
    if text is None:
        return None
    try:
        return tuple(int(v) for v in text.split(',') if v.strip())
    except ValueError as err:
        raise InputError(f'{flag} must be comma-separated pontoon indices (0-based), e.g. '
                         f'0,4,7, got {text!r}') from err


def parse_levels(text: str | None, flag: str, which: int) -> dict:
    """``'accel=0.02,gyro=0.002,gnss=0.03'`` -> SensorLayout fields (which: 0 noise, 1 bias)."""
    from floating_bridge_twin.core.errors import InputError
    out = {}
    for item in (text or '').split(','):
        if not item.strip():
            continue
        key, sep, value = item.partition('=')
        if not sep or key.strip() not in _LEVEL_KEYS:
            raise InputError(f'{flag} items are accel=M/S2, gyro=RAD/S, gnss=M, got {item!r}')
        try:
            out[_LEVEL_KEYS[key.strip()][which]] = float(value)
        except ValueError as err:
            raise InputError(f'{flag} {key.strip()} must be a number, got {value!r}') from err
    return out


def truth_csv_path(bag: Path) -> Path:
    """``<bag stem>_truth.csv`` beside the bag."""
    return bag.with_name(f'{bag.stem}_truth.csv')


def _truth_every(rate_hz: float | None, dt: float) -> int:
    """Steps between truth CSV rows for ``--truth-rate-hz`` (None: every step)."""
    from floating_bridge_twin.core.errors import InputError
    if rate_hz is None:
        return 1
    k = 1.0 / (rate_hz * dt) if rate_hz > 0 else 0.0
    if not np.isfinite(k) or k < 1.0 - 1e-9 or abs(k - round(k)) > 1e-6 * k:
        raise InputError(f'--truth-rate-hz must divide the step rate 1/solver.dt = '
                         f'{1.0 / dt:g} Hz (e.g. 100), got {rate_hz!r} Hz')
    return int(round(k))


def _vehicle_messages(model, duration_s: float, seed: int, with_mass: bool, t0_ns: int):
    from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION
    from floating_bridge_twin.io.sensor_bag import float64_cdr, position_cdr
    from floating_bridge_twin.io.vehicle_profiles import constant_speed, sample_sensors
    v, x0 = model.vehicle_speed, model.vehicle_start_x
    profile = constant_speed(v, model.vehicle_mass, start_x_m=x0, end_x_m=x0 + v * duration_s,
                             name='truth')
    sens = sample_sensors(profile, t0_ns=t0_ns, seed=seed)
    out = []
    for m in sens.messages():
        if m.topic == TOPIC_MASS and not with_mass:
            continue
        raw = position_cdr(m.stamp_ns, m.value) if m.topic == TOPIC_POSITION else \
            float64_cdr(m.value)
        out.append((m.topic, raw, m.log_ns))
    return out, dict(sens.params)


def _sensor_messages(truth, t0_ns: int, seed: int):
    from floating_bridge_twin.io.contract import TOPIC_GNSS, TOPIC_IMU
    from floating_bridge_twin.io.sensor_bag import gnss_cdr, imu_cdr
    lay, l = truth.layout, truth.model.pontoon_length
    rng = np.random.default_rng(np.random.SeedSequence(int(seed)).spawn(9)[8])
    out = []
    if truth.imu is not None:
        r = truth.imu
        lat = rng.uniform(*LATENCY_S, r.valid.shape)
        av, gv = lay.accel_noise_m_s2 ** 2, lay.gyro_noise_rad_s ** 2
        for i, j in zip(*np.nonzero(r.valid)):
            ax, az, gy = r.value[i, j]
            stamp = t0_ns + int(round(r.stamp_s[i, j] * 1e9))
            out.append((TOPIC_IMU, imu_cdr(stamp, r.pontoons[j], (ax, 0.0, az), (0.0, gy, 0.0),
                                           av, gv),
                        t0_ns + int(round((r.t_s[i] + lat[i, j]) * 1e9))))
    if truth.gnss is not None:
        r = truth.gnss
        lat = rng.uniform(*LATENCY_S, r.valid.shape)
        for i, j in zip(*np.nonzero(r.valid)):
            stamp = t0_ns + int(round(r.stamp_s[i, j] * 1e9))
            out.append((TOPIC_GNSS, gnss_cdr(stamp, (r.pontoons[j] + 0.5) * l, r.value[i, j, 0]),
                        t0_ns + int(round((r.t_s[i] + lat[i, j]) * 1e9))))
    return out


def _portable(model_dict: dict, config) -> dict:
    """``model_dict`` (BridgeModel.to_dict) with ``hydro.database`` relative to the folder of
    ``config``, as the YAML writes it: the bag's metadata then names no path of the machine
    that made it, and the same scenario gives the same bag from any checkout."""
    db = model_dict.get('hydro', {}).get('database')
    if not db:
        return model_dict
    rel = os.path.relpath(db, Path(config).resolve().parent)
    return {**model_dict, 'hydro': {**model_dict['hydro'], 'database': Path(rel).as_posix()}}


def make_sensor_bag(config, out, *, params=None, sensors=None, gnss=None, rate_hz=None,
                    gnss_rate_hz=None, noise=None, bias=None, dropout=None, jitter=None,
                    seed: int = 0, truth: str = '', with_mass: bool = False,
                    duration_s: float | None = None, truth_rate_hz: float | None = None,
                    force: bool = False) -> dict:
    """Make the bag ``out`` and ``<stem>_truth.csv`` (module doc); returns the summary.
    Strings as on the command line (sensors '0,4,7', noise 'accel=0.02,...')."""
    from floating_bridge_twin.analysis.estimation.sensors import SensorLayout, load_sensor_layout
    from floating_bridge_twin.analysis.estimation.truth_run import run_truth, truth_model
    from floating_bridge_twin.analysis.simulate import SimulationResult, write_csv
    from floating_bridge_twin.core.config import config_dir
    from floating_bridge_twin.core.errors import InputError
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.io.sensor_bag import SENSOR_BAG_T0_NS, write_sensor_bag
    bag = Path(out)
    if bag.suffix != '.mcap':
        raise InputError(f'--out {str(out)!r} must be an .mcap file')
    if bag.is_dir():
        raise InputError(f'--out {str(out)!r} is a directory')
    if bag.exists() and not force:
        raise InputError(f'--out {str(out)!r} exists; add --force to replace it')
    params = Path(params) if params is not None else config_dir() / 'twin_params.yaml'
    base = load_sensor_layout(params)
    if base is None and not sensors and not gnss:
        raise InputError(f'no sensors: {str(params)!r} has no sensors section; give '
                         f'--sensors K,... (IMU pontoons) or --gnss K,...')
    over = dict(imu_pontoons=parse_pontoons(sensors, '--sensors'),
                gnss_pontoons=parse_pontoons(gnss, '--gnss'), rate_hz=rate_hz,
                gnss_rate_hz=gnss_rate_hz, dropout_probability=dropout,
                timestamp_jitter_s=jitter, **parse_levels(noise, '--noise', 0),
                **parse_levels(bias, '--bias', 1))
    layout = SensorLayout.from_mapping(base.to_mapping() if base is not None else {},
                                       source=str(params), **over)
    prior = BridgeModel.from_yaml(config)
    model = truth_model(prior, truth or '')
    layout.check_bridge(model.pontoons)
    if not model.vehicle_mass > 0.0:
        raise InputError(f'vehicle.mass must be > 0 kg for a crossing, got '
                         f'{model.vehicle_mass!r} kg')
    if not np.isfinite(seed) or int(seed) != seed or seed < 0:
        raise InputError(f'--seed must be an integer >= 0, got {seed!r}')
    every = _truth_every(truth_rate_hz, model.dt)
    try:
        bag.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InputError(f'--out {str(out)!r}: cannot create its directory '
                         f'({err.strerror or err})') from err
    from floating_bridge_twin.analysis.simulate import default_duration
    from floating_bridge_twin.cli.main import _progress_bar
    total = duration_s if duration_s is not None else default_duration(
        model, model.vehicle_speed, model.vehicle_start_x)
    with _progress_bar(total, 'make-sensor-bag') as bar:
        run = run_truth(model, layout, seed=int(seed), duration_s=duration_s,
                        progress=bar.update if bar is not None else None)
    dur = run.result.t[-1]
    vehicle, vparams = _vehicle_messages(model, dur, int(seed), with_mass, SENSOR_BAG_T0_NS)
    msgs = vehicle + _sensor_messages(run, SENSOR_BAG_T0_NS, int(seed))
    bias_rows = {}
    for name, r in (('imu', run.imu), ('gnss', run.gnss)):
        if r is not None:
            bias_rows[name] = {f'pontoon_{k}': [float(b) for b in r.bias[j]]
                               for j, k in enumerate(r.pontoons)}
    meta = {'config': Path(config).name, 'config_model': _portable(prior.to_dict(), config),
            'truth': truth or '', 'seed': int(seed),
            'with_mass': bool(with_mass), 'sensors': layout.to_mapping(),
            'truth_model': _portable(model.to_dict(), config), 'drawn_biases': bias_rows,
            'vehicle_sensors': vparams, 'latency_s': list(LATENCY_S),
            't0_ns': SENSOR_BAG_T0_NS, 'duration_s': float(dur),
            'truth_csv': truth_csv_path(bag).name}
    counts = write_sensor_bag(bag, msgs, metadata=meta, overwrite=force)
    csv = truth_csv_path(bag)
    res = run.result
    if every > 1:
        res = SimulationResult(res.t[::every], res.vehicle_x[::every], res.disp[::every],
                               res.summary, res.final_state)
    try:
        write_csv(res, csv)
    except OSError as err:
        raise InputError(f'cannot write the truth CSV {str(csv)!r}: {err.strerror or err}'
                         ) from err
    return {'bag': str(bag), 'truth_csv': str(csv), 'counts': counts,
            'size_bytes': bag.stat().st_size, 'duration_s': float(dur),
            'wall_time_s': run.wall_time_s, 'seed': int(seed), 'truth': truth or '',
            'sensors': layout.to_mapping(), 'drawn_biases': bias_rows,
            'vehicle_mass_kg': model.vehicle_mass, 'with_mass': bool(with_mass)}


def _cmd(args) -> int:
    summary = make_sensor_bag(
        args.config, args.out, params=args.params, sensors=args.sensors, gnss=args.gnss,
        rate_hz=args.rate_hz, gnss_rate_hz=args.gnss_rate_hz, noise=args.noise, bias=args.bias,
        dropout=args.dropout, jitter=args.jitter, seed=args.seed, truth=args.truth,
        with_mass=args.with_mass, duration_s=args.duration, truth_rate_hz=args.truth_rate_hz,
        force=args.force)
    json.dump(summary, sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


def _add(sub) -> None:
    p = sub.add_parser('make-sensor-bag', help='run a ground-truth crossing and write a bag of '
                       'pontoon IMU/GNSS and vehicle messages, with <stem>_truth.csv')
    p.add_argument('config', help='scenario YAML (the prior twin; the truth perturbs it)')
    p.add_argument('--out', required=True, metavar='BAG.mcap', help='bag to write')
    p.add_argument('--params', help='parameters file with the sensors section (default: the '
                   'bundled msg_config/twin_params.yaml)')
    p.add_argument('--sensors', metavar='K,K,...', help='IMU pontoons, 0-based (e.g. 0,4,7,10,14)')
    p.add_argument('--gnss', metavar='K,K,...', help="GNSS pontoons ('' = none)")
    p.add_argument('--rate-hz', type=float, help='IMU rate, Hz')
    p.add_argument('--gnss-rate-hz', type=float, help='GNSS rate, Hz')
    p.add_argument('--noise', metavar='accel=M/S2,gyro=RAD/S,gnss=M',
                   help='white-noise standard deviations')
    p.add_argument('--bias', metavar='accel=M/S2,gyro=RAD/S,gnss=M',
                   help='standard deviations of the constant per-sensor biases')
    p.add_argument('--dropout', type=float, metavar='P', help='probability a message is lost')
    p.add_argument('--jitter', type=float, metavar='S', help='header stamp jitter std, s')
    p.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    p.add_argument('--truth', default='', metavar='KEY=VALUE,...',
                   help='truth perturbations, keys the YAML paths (bridge.hinge_play=0.047,'
                        'vehicle.mass=65000)')
    p.add_argument('--with-mass', action='store_true', help='also write vehicle/mass')
    p.add_argument('--duration', type=float, help='run time, s (default: crossing + 5 s)')
    p.add_argument('--truth-rate-hz', type=float, metavar='HZ',
                   help='rows of the truth CSV per s (default: every solver step)')
    p.add_argument('--force', action='store_true', help='replace an existing bag')
    p.set_defaults(func=_cmd)


register(_add)
