"""Sub-commands ``modes`` (linear analysis) and ``sweep`` (speed x mass grid).

``floating-bridge-twin modes CONFIG.yaml [--json] [--speed M_PER_S]``: natural periods (undamped,
descending; damped beside them), mode shapes and deflection-wave speed about the
unloaded equilibrium, hinges free and all locked (see :mod:`linear`); under
``hydro.model: bem`` also the free-hinge periods, damping ratios and wave speed with
A(omega) and B(omega) at each mode's own frequency (:mod:`linear_bem`).

``floating-bridge-twin sweep CONFIG.yaml --speeds 3,6,9 --masses 50000,135000
[--node 6] [--out DIR] [--workers N] [--dt S] [--vehicle-model M]
[--backend local|dask] [--address HOST:PORT] [--timeout S] [--cache-dir DIR]
[--progress auto|on|off]``:
the grid in parallel on a compute back-end (:mod:`analysis.backends`: this machine's
processes, a Dask LocalCluster, or the Dask scheduler at ``--address``), written to
``DIR/sweep.csv``, ``DIR/sweep.md`` and ``DIR/sweep.png``.
"""

from __future__ import annotations

import json
import sys

from floating_bridge_twin.cli.main import register
from floating_bridge_twin.core.errors import InputError


def _model(args):
    from floating_bridge_twin.core.model import BridgeModel
    model = BridgeModel.from_yaml(args.config)
    changes = {}
    if getattr(args, 'dt', None) is not None:
        changes['dt'] = args.dt
    if getattr(args, 'vehicle_model', None) is not None:
        changes['vehicle_model'] = args.vehicle_model
    if getattr(args, 'damping_model', None) is not None:
        changes['damping_model'] = args.damping_model
    return model.replace(**changes) if changes else model


def _cmd_modes(args) -> int:
    from floating_bridge_twin.analysis.linear import analyse
    out = analyse(_model(args))
    out['config'] = str(args.config)
    if args.speed is not None:
        from floating_bridge_twin.analysis.linear import speed_ratio
        out['vehicle_speed_m_s'] = args.speed
        out['speed_ratio'] = speed_ratio(args.speed, out['wave_speed_m_s'])
        if 'frequency_dependent' in out:
            fd = out['frequency_dependent']
            fd['speed_ratio'] = speed_ratio(args.speed, fd['wave_speed_m_s'])
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write('\n')
        return 0
    w = sys.stdout.write
    for key, title in (('free_hinges', 'hinges free'), ('locked_hinges', 'hinges locked')):
        d = out[key]
        w(f'{title}: {len(d["periods_s"])} modes\n')
        w('  undamped periods (s): ' + ' '.join(f'{p:.4f}' for p in d['periods_s']) + '\n')
        w('  damped periods (s):   ' + ' '.join(f'{p:.4f}' for p in d['damped_periods_s'])
          + '\n  damping ratios:       ' + ' '.join(f'{z:.3f}' for z in d['damping_ratios'])
          + '\n')
    lo, hi = out['band_rad_s']
    if out['hydro_model'] == 'bem':
        # the dispersion formula of section 7 is per pontoon, without the water's coupling
        w(f'wave speed (least phase speed of the modes, A_inf): {out["wave_speed_m_s"]:.2f} m/s '
          f'(largest group speed {out["max_group_speed_m_s"]:.2f} m/s; the per-pontoon '
          'dispersion formula of docs/physics.md section 7 has no coupling through the '
          'water and is not given under bem)\n')
    else:
        w(f'free-hinge band (docs/physics.md section 7): {lo:.3f} .. {hi:.3f} rad/s\n')
        w(f'wave speed (least phase speed of the modes): {out["wave_speed_m_s"]:.2f} m/s '
          f'(dispersion formula at the zone edge: {out["wave_speed_dispersion_m_s"]:.2f} m/s; '
          f'largest group speed {out["max_group_speed_m_s"]:.2f} m/s, formula '
          f'{out["max_group_speed_dispersion_m_s"]:.2f} m/s)\n')
    fd = out.get('frequency_dependent')
    if fd is not None:
        w(f'hydro.model bem: the periods above carry A_inf; with A(omega) and B(omega) at each '
          f'mode\'s own frequency ({fd["source"]}):\n')
        ms = sorted(fd['modes'], key=lambda m: -m['period_s'])
        w('  undamped periods (s): ' + ' '.join(f'{m["period_s"]:.4f}' for m in ms) + '\n')
        w('  damped periods (s):   ' + ' '.join(
            '-' if m['damped_period_s'] is None else f'{m["damped_period_s"]:.4f}' for m in ms)
          + '\n  damping ratios:       ' + ' '.join(f'{m["damping_ratio"]:.3f}' for m in ms)
          + '\n  of them radiation:    '
          + ' '.join(f'{m["radiation_damping_ratio"]:.3f}' for m in ms) + '\n')
        w(f'  wave speed (least phase speed): {fd["wave_speed_m_s"]:.2f} m/s\n')
        if args.speed is not None:
            w(f'  vehicle speed {args.speed:g} m/s / this wave speed = {fd["speed_ratio"]:.2f}\n')
    if args.speed is not None:
        w(f'vehicle speed {args.speed:g} m/s / wave speed = {out["speed_ratio"]:.2f}\n')
    return 0


def _floats(text: str, name: str) -> list[float]:
    try:
        return [float(t) for t in text.replace(' ', '').split(',') if t]
    except ValueError as err:
        raise InputError(f'--{name}: expected comma-separated numbers, got {text!r}') from err


def _cmd_sweep(args) -> int:
    from pathlib import Path

    from floating_bridge_twin.analysis.backends import make_backend
    from floating_bridge_twin.analysis.sweep import sweep, write_csv, write_markdown
    from floating_bridge_twin.viz.sweep_plot import write_plot
    model = _model(args)
    from floating_bridge_twin.cli.main import _vehicles
    speeds, masses = _floats(args.speeds, 'speeds'), _floats(args.masses, 'masses')
    with make_backend(args.backend, address=args.address, workers=args.workers,
                      cache_dir=args.cache_dir, timeout_s=args.timeout) as backend:
        rows = sweep(model, speeds, masses, node=args.node, backend=backend,
                     progress=PROGRESS[args.progress], vehicles=_vehicles(args))
    out = Path(args.out)
    paths = [write_csv(rows, out / 'sweep.csv'), write_markdown(rows, out / 'sweep.md'),
             write_plot(rows, out / 'sweep.png')]
    json.dump({'rows': rows, 'files': [str(p) for p in paths], 'config': str(args.config)},
              sys.stdout, indent=1)
    sys.stdout.write('\n')
    return 0


#: ``--progress`` -> the ``progress`` argument of the back-ends (None: on a terminal).
PROGRESS = {'auto': None, 'on': True, 'off': False}


def add_backend_arguments(parser) -> None:
    """``--backend``, ``--address``, ``--timeout``, ``--workers``, ``--cache-dir`` and
    ``--progress`` of
    :func:`analysis.backends.make_backend` (also used by scripts/validation.py)."""
    parser.add_argument('--backend', choices=['local', 'dask'], default='local',
                        help='where the runs go: local processes (default) or Dask')
    parser.add_argument('--address', metavar='HOST:PORT',
                        help='with --backend dask: attach to this running Dask scheduler '
                             '(default: start a LocalCluster here)')
    parser.add_argument('--workers', type=int,
                        help='local processes, or LocalCluster workers (default: all cores)')
    parser.add_argument('--timeout', type=float, default=30.0, metavar='S',
                        help='with --address: seconds to wait for the scheduler and a '
                             'worker (default 30)')
    parser.add_argument('--cache-dir', metavar='DIR',
                        help="the workers' numba cache directory (NUMBA_CACHE_DIR), shared "
                             'by the workers that see it (default: numba\'s own)')
    parser.add_argument('--progress', choices=sorted(PROGRESS), default='auto',
                        help='progress bar on stderr (auto: on a terminal)')


def _add(sub) -> None:
    m = sub.add_parser('modes', help='natural periods, mode shapes and wave speed')
    m.add_argument('config', help='scenario YAML')
    m.add_argument('--json', action='store_true', help='print JSON')
    m.add_argument('--speed', type=float, help='vehicle speed, m/s: also print its ratio to '
                   'the wave speed')
    m.add_argument('--damping-model', choices=['critical_fraction', 'per_unit_mass'],
                   help='override hydro.damping_model')
    m.set_defaults(func=_cmd_modes)
    s = sub.add_parser('sweep', help='accumulation over a speed x mass grid, in parallel '
                                     '(local processes or a Dask cluster)')
    s.add_argument('config', help='scenario YAML')
    s.add_argument('--speeds', required=True, help='comma-separated speeds, m/s')
    s.add_argument('--masses', required=True, help='comma-separated vehicle masses, kg')
    s.add_argument('--node', type=int, default=6, help='node whose accumulation is tabled')
    s.add_argument('--out', default='out/sweep', help='output directory')
    add_backend_arguments(s)
    s.add_argument('--dt', type=float, help='override solver.dt, s')
    s.add_argument('--vehicle-model', choices=['moving_mass', 'moving_force'],
                   help='override vehicle.model')
    s.add_argument('--damping-model', choices=['critical_fraction', 'per_unit_mass'],
                   help='override hydro.damping_model')
    s.add_argument('--vehicles', help='convoy YAML (as simulate --vehicles): every vehicle '
                   'at the grid speed, the lead of the grid mass')
    s.set_defaults(func=_cmd_sweep)


register(_add)
