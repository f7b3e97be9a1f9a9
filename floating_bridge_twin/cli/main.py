"""The ``floating-bridge-twin`` command line: one sub-command per job.

``simulate CONFIG.yaml [--speed M_PER_S] [--mass KG] [--duration S] [--csv FILE]``
prints a JSON summary (per node j = 0..N: ``accumulation_m``, ``min_m``, ``max_m``,
plus run metadata) and optionally writes the history as CSV. Errors of the
project (bad configuration, bad input) print one line naming the problem and exit
with status 2; no traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Callable

from floating_bridge_twin.core.errors import BridgeTwinError

__all__ = ['main', 'build_parser', 'register']

_EXTRA: list[Callable[[argparse._SubParsersAction], None]] = []


def register(adder: Callable[[argparse._SubParsersAction], None]) -> None:
    """Let another module add a sub-command (called with the subparsers object)."""
    _EXTRA.append(adder)


def _check_csv_path(csv: str) -> None:
    """Refuse a ``--csv`` that cannot become a file, before the run (InputError)."""
    from pathlib import Path

    from floating_bridge_twin.core.errors import InputError
    p = Path(csv)
    if p.is_dir():
        raise InputError(f'--csv {csv!r} is a directory; give a file, e.g. '
                         f'--csv {str(p / "history.csv")!r}')
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                raise InputError(f'--csv {csv!r}: {str(parent)!r} is a file, not a directory')
            break


#: A progress bar shows for a run still going after this long (s of wall time).
PROGRESS_DELAY_S = 5.0


def _progress_bar(total_s: float, desc: str, stream=None, delay_s: float = PROGRESS_DELAY_S):
    """A context manager giving a tqdm bar over ``total_s`` s of simulated time, drawn on
    ``stream`` (stderr) only if it is a terminal and only once the run has taken
    ``delay_s`` (s, default ``PROGRESS_DELAY_S``); None (no bar) otherwise."""
    import contextlib
    stream = stream or sys.stderr
    if not (hasattr(stream, 'isatty') and stream.isatty()):
        return contextlib.nullcontext(None)
    from tqdm import tqdm
    return tqdm(total=float(total_s), desc=desc, unit='s', file=stream,
                delay=delay_s, mininterval=0.25, dynamic_ncols=True,
                bar_format='{desc} {percentage:3.0f}%|{bar}| {n:.1f}/{total:.1f} s simulated '
                           '[{elapsed}<{remaining}]')


def _cmd_simulate(args) -> int:
    from floating_bridge_twin.core.errors import InputError
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.analysis.simulate import simulate, write_csv
    if args.csv:
        _check_csv_path(args.csv)
    model = BridgeModel.from_yaml(args.config)
    speed = model.vehicle_speed if args.speed is None else args.speed
    if speed == 0.0:
        raise InputError(f'--speed must be > 0 m/s for a crossing, got {speed!r} m/s (the '
                         'vehicle would stand at vehicle.start_x the whole run; a standing '
                         'load is floating_bridge_twin.core.statics.static_equilibrium)')
    if args.dt is not None:
        model = model.replace(dt=args.dt)
    if args.vehicle_model is not None:
        model = model.replace(vehicle_model=args.vehicle_model)
    from floating_bridge_twin.analysis.simulate import default_duration
    total_s = args.duration if args.duration is not None else default_duration(
        model, speed, model.vehicle_start_x)
    with _progress_bar(total_s, 'simulate') as bar:
        res = simulate(model, speed_m_s=args.speed, mass_kg=args.mass,
                       duration_s=args.duration, keep_history=args.csv is not None,
                       progress=bar.update if bar is not None else None,
                       vehicles=_vehicles(args))
    if args.csv:
        try:
            write_csv(res, args.csv)
        except OSError as err:
            raise InputError(f'--csv {args.csv!r}: cannot write the history: '
                             f'{err.strerror or err}') from err
        res.summary['run']['csv'] = str(args.csv)
    res.summary['run']['config'] = str(args.config)
    json.dump(res.summary, sys.stdout, indent=2)
    sys.stdout.write('\n')
    return 0


def _vehicles(args):
    """The convoy of ``--vehicles FILE.yaml`` (a mapping whose ``vehicles`` is the list,
    lead first), or None."""
    if getattr(args, 'vehicles', None) is None:
        return None
    from floating_bridge_twin.core.config import load_yaml_mapping
    from floating_bridge_twin.core.errors import InputError
    data = load_yaml_mapping(args.vehicles)
    if 'vehicles' not in data:
        raise InputError(f'{args.vehicles}: no vehicles list (vehicles: [{{mass: kg, '
                         f'start_x: m}}, ...])')
    return data['vehicles']


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='floating-bridge-twin',
        description='Digital twin of a floating ribbon-pontoon bridge.')
    sub = p.add_subparsers(dest='command', required=True)
    s = sub.add_parser('simulate', help='offline simulation of one crossing, JSON summary')
    s.add_argument('config', help='scenario YAML (see msg_config/reference_50t.yaml)')
    s.add_argument('--speed', type=float, help='vehicle speed, m/s (default: vehicle.speed)')
    s.add_argument('--mass', type=float, help='vehicle mass, kg (default: vehicle.mass)')
    s.add_argument('--duration', type=float,
                   help='simulated time, s (default: crossing time + 5 s)')
    s.add_argument('--csv', help='write the history: t, vehicle_x, node_0..node_N (s, m)')
    s.add_argument('--dt', type=float, help='override solver.dt, s')
    s.add_argument('--vehicle-model', choices=['moving_mass', 'moving_force'],
                   help='override vehicle.model')
    s.add_argument('--vehicles', help='convoy YAML: a list of {mass: kg, start_x: m, '
                   'speed: m/s, footprint: m} under the key vehicles, the lead first')
    s.set_defaults(func=_cmd_simulate)
    sub.add_parser('twin', help='run the ROS 2 twin node: floating-bridge-twin twin '
                                '[--ros-args --params-file msg_config/twin_params.yaml ...]')
    _load_extras()
    for adder in _EXTRA:
        adder(sub)
    return p


def _load_extras() -> None:
    """Import the sub-command modules ``cmd_*.py`` of the package.

    Each such module calls :func:`register` at import with a function that adds its
    sub-parser(s); keeping one module per job keeps this file small.
    """
    import importlib
    import pkgutil
    from pathlib import Path
    # every module, even when one of them was imported (and registered) before: each
    # registers once, at its first import
    for info in sorted(pkgutil.iter_modules([str(Path(__file__).parent)]), key=lambda i: i.name):
        if info.name.startswith('cmd_'):
            importlib.import_module(f'{__package__}.{info.name}')


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv and argv[0] == 'twin':      # ROS arguments pass through untouched
        # usage without ROS, and a clean stop on SIGINT / SIGTERM from here on
        from floating_bridge_twin.ros.launch import twin_main
        return twin_main(['twin'] + argv[1:])
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except BridgeTwinError as err:
        print(f'floating-bridge-twin {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':  # pragma: no cover
    # run the package's module, not this __main__ copy, so cmd_* registrations apply
    from floating_bridge_twin.cli.main import main as _main
    sys.exit(_main())
