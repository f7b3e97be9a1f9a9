"""``floating-bridge-twin hydro CONFIG --out DB.npz``: the BEM hydrodynamic database.

Runs Capytaine on the configured bridge's wetted hull (one mesh, generalised heave
and pitch modes of every pontoon; :mod:`floating_bridge_twin.analysis.bem`) and
writes the ``.npz`` of the database contract. Options: ``--depth H|inf`` (m, default
inf), ``--omega START:STOP:STEP`` (rad/s, inclusive of STOP, default 0.1:6:0.1),
``--panel-size M`` (m, default 0.7), ``--overwrite``. Progress: a tqdm bar per
frequency on a terminal, else nothing until the one-line JSON summary on stdout.
Bad input (unreadable config, bad range, existing output) is a one-line error, exit 2.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from floating_bridge_twin.cli.main import register
from floating_bridge_twin.core.errors import ConfigError

__all__ = ['parse_omega', 'parse_depth']

DEFAULT_OMEGA = '0.1:6.0:0.1'
DEFAULT_PANEL_M = 0.7


def parse_omega(text: str) -> np.ndarray:
    """``START:STOP:STEP`` (rad/s) -> the frequencies START, START+STEP, ..., <= STOP."""
    parts = text.split(':')
    try:
        start, stop, step = (float(p) for p in parts)
    except ValueError as err:
        raise ConfigError(f'--omega {text!r}: expected START:STOP:STEP in rad/s, '
                          f'e.g. {DEFAULT_OMEGA}') from err
    if not all(math.isfinite(v) for v in (start, stop, step)) or start <= 0 or step <= 0 \
            or stop <= start:
        raise ConfigError(f'--omega {text!r}: need 0 < START < STOP and STEP > 0 (rad/s)')
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > 2000:
        raise ConfigError(f'--omega {text!r}: {n} frequencies, more than 2000')
    return np.round(start + step * np.arange(n), 12)


def parse_depth(text: str) -> float:
    """``inf`` or a depth in m (> 0)."""
    if text.strip().lower() in ('inf', 'infinite', 'deep'):
        return math.inf
    try:
        h = float(text)
    except ValueError as err:
        raise ConfigError(f'--depth {text!r}: expected a water depth in m or inf') from err
    if not (math.isfinite(h) and h > 0):
        raise ConfigError(f'--depth {text!r} m: expected a finite depth > 0 or inf')
    return h


def _progress_bar(n_freq: int):
    if not sys.stderr.isatty():
        return None, None
    from tqdm import tqdm
    bar = tqdm(total=n_freq, unit='freq', desc='BEM', file=sys.stderr)

    def update(i, n, w, seconds):
        bar.set_postfix_str(f'omega={w:.3g} rad/s, {seconds:.1f} s')
        bar.update(1)
    return bar, update


def _cmd_hydro(args) -> int:
    from floating_bridge_twin.core.model import BridgeModel
    out = Path(args.out)
    if out.suffix != '.npz':
        raise ConfigError(f'--out {out}: expected a .npz file name')
    if out.exists() and not args.overwrite:
        raise ConfigError(f'--out {out}: exists; pass --overwrite to replace it')
    if not out.parent.is_dir():
        raise ConfigError(f'--out {out}: folder {out.parent} does not exist')
    omega = parse_omega(args.omega)
    depth = parse_depth(args.depth)
    try:
        panel = float(args.panel_size)
    except ValueError as err:
        raise ConfigError(f'--panel-size {args.panel_size!r}: expected a length in m') from err
    model = BridgeModel.from_yaml(args.config)
    from floating_bridge_twin.analysis.bem.database import write_database
    from floating_bridge_twin.analysis.bem.generate import database_fields
    bar, update = _progress_bar(omega.size)
    try:
        fields, report = database_fields(model, omega=omega, depth_m=depth, panel_size_m=panel,
                                         progress=update)
    finally:
        if bar is not None:
            bar.close()
    write_database(out, **fields)
    summary = {'out': str(out), 'n_pontoons': fields['n_pontoons'], 'n_frequencies': omega.size,
               'omega_rad_s': [float(omega[0]), float(omega[-1])],
               'depth_m': None if math.isinf(depth) else depth, **report}
    json.dump(summary, sys.stdout)
    sys.stdout.write('\n')
    return 0


def _add(sub) -> None:
    h = sub.add_parser('hydro', help='BEM (Capytaine) added mass and radiation damping of the '
                                     'bridge hull, written as a .npz database')
    h.add_argument('config', help='scenario YAML (see msg_config/reference_50t.yaml)')
    h.add_argument('--out', required=True, metavar='DB.npz', help='database file to write')
    h.add_argument('--depth', default='inf', metavar='H|inf',
                   help='water depth, m, or inf for deep water (default inf)')
    h.add_argument('--omega', default=DEFAULT_OMEGA, metavar='START:STOP:STEP',
                   help=f'frequencies, rad/s, STOP included (default {DEFAULT_OMEGA})')
    h.add_argument('--panel-size', default=str(DEFAULT_PANEL_M), metavar='M',
                   help=f'target panel edge, m (default {DEFAULT_PANEL_M})')
    h.add_argument('--overwrite', action='store_true', help='replace an existing --out file')
    h.set_defaults(func=_cmd_hydro)


register(_add)
