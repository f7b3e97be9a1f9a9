"""Sub-command ``advise``: the advised speed and the column spacing table, offline.

``floating-bridge-twin advise CONFIG.yaml --mass KG [--vehicles N] [--spacing M]
[--spacings M,M,..] [--floor M_PER_S] [--top M_PER_S] [--tol M_PER_S] [--dt S] [--json]``: builds the static table of
the mass (:mod:`floating_bridge_twin.analysis.static_table`), finds the highest speed
whose whole full-step crossing stays in the normal crossing class
(:func:`floating_bridge_twin.analysis.crossing_run.advise_speed`) and, at that speed,
runs a column of N vehicles (default 4) at each spacing of the table (the doctrine's
30.5 and 45.7 m among them, plus ``--spacing``), printing each run's class and the
smallest spacing that keeps the column normal. The classes use the scenario's own
thresholds (its ``crossing:`` section, ``model.crossing_limits``), printed with the advice.
"""

from __future__ import annotations

import json
import math
import sys

from floating_bridge_twin.cli.main import register
from floating_bridge_twin.core.errors import InputError


def _cmd_advise(args) -> int:
    from floating_bridge_twin.analysis.crossing_run import (SPACINGS_M, advise_speed,
                                                            spacing_table)
    from floating_bridge_twin.analysis.static_table import StaticTable
    from floating_bridge_twin.core.model import BridgeModel
    model = BridgeModel.from_yaml(args.config)
    if args.dt is not None:
        model = model.replace(dt=args.dt)
    if not (math.isfinite(args.mass) and 0.0 < args.mass <= 1.0e7):
        raise InputError(f'--mass must be in (0, 1e7] kg, got {args.mass!r}')
    base = SPACINGS_M if args.spacings is None else _floats(args.spacings)
    spacings = sorted(set(base) | ({args.spacing} if args.spacing is not None else set()))
    bad = [s for s in spacings if not (math.isfinite(s) and s > 0)]
    if bad:
        raise InputError(f'spacings must be finite and > 0 m, got {bad[0]!r}')
    table = StaticTable.for_model(model, [args.mass])
    adv = advise_speed(model, table, args.mass, floor_m_s=args.floor, top_m_s=args.top,
                       tol_m_s=args.tol)
    sp = spacing_table(model, table, adv['advised_speed_m_s'], args.mass, args.vehicles,
                       spacings)
    out = {'config': str(args.config), 'mass_kg': args.mass,
           'advised_speed_m_s': adv['advised_speed_m_s'], 'advice_feasible': adv['feasible'],
           'reason': adv['reason'], 'vehicles': args.vehicles,
           'min_spacing_m': sp['min_spacing_m'], 'spacing_table': sp['rows'],
           'class_limits': model.crossing_limits.to_config()}
    if args.json:
        json.dump(out, sys.stdout, indent=1)
        sys.stdout.write('\n')
        return 0
    w = sys.stdout.write
    w(f'advised speed: {adv["advised_speed_m_s"]:.2f} m/s for {args.mass / 1000:g} t '
      f'(feasible: {str(adv["feasible"]).lower()}; {adv["reason"]})\n')
    ex = model.crossing_limits.excess_ahead_m
    w(f'thresholds (the scenario\'s crossing section): dynamic excess ahead caution / risk / '
      f'halt {ex[0] * 100:g} / {ex[1] * 100:g} / {ex[2] * 100:g} cm\n')
    w(f'column of {args.vehicles} at {adv["advised_speed_m_s"]:.2f} m/s:\n')
    w('| spacing (m) | class | excess ahead (cm) | freeboard (m) | grade (%) |\n'
      '|---|---|---|---|---|\n')
    for r in sp['rows']:
        w(f'| {r["spacing_m"]:g} | {r["crossing_class"]} | '
          f'{r["max_excess_ahead_m"] * 100:.1f} | {r["min_freeboard_m"]:.2f} | '
          f'{r["max_grade_percent"]:.1f} |\n')
    ms = sp['min_spacing_m']
    w('minimum spacing: ' + (f'{ms:g} m\n' if math.isfinite(ms) else
                             'none of these keeps the column normal\n'))
    return 0


def _floats(text: str) -> list[float]:
    try:
        return [float(t) for t in text.replace(' ', '').split(',') if t]
    except ValueError as err:
        raise InputError(f'--spacings: expected comma-separated numbers (m), got '
                         f'{text!r}') from err


def _add(sub) -> None:
    a = sub.add_parser('advise', help='advised speed and column spacing table (offline)')
    a.add_argument('config', help='scenario YAML')
    a.add_argument('--mass', type=float, required=True, help='vehicle mass, kg')
    a.add_argument('--vehicles', type=int, default=4, help='vehicles in the column (default 4)')
    a.add_argument('--spacing', type=float, help='also try this spacing, m (front to front)')
    a.add_argument('--floor', type=float, default=1.0, help='lowest speed advised, m/s')
    a.add_argument('--top', type=float, default=15.0, help='highest speed tried, m/s')
    a.add_argument('--tol', type=float, default=0.25, help='speed tolerance, m/s')
    a.add_argument('--spacings', help='comma-separated spacings of the table, m '
                   '(default 7.6,15.25,22.9,30.5,45.7,61,91.5)')
    a.add_argument('--dt', type=float, help='override solver.dt, s')
    a.add_argument('--json', action='store_true', help='print JSON')
    a.set_defaults(func=_cmd_advise)


register(_add)
