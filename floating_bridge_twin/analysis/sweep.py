"""Parameter sweeps over vehicle speed and mass, run in parallel (pure core).

Every grid point is one :func:`simulate.simulate` run (no history) of the same
model, with the vehicle entering at ``vehicle.start_x``, for the time it takes
to reach the far end plus ``tail_s`` (accumulation only counts nodes the vehicle
has not reached, so nothing changes after it has crossed). Points run on a compute
back-end (:mod:`backends`): by default this machine's processes, or the workers of a
Dask cluster; results come back in grid order and are the same, bit for bit, whatever
the back-end and the number of workers (``wall_time_s`` aside).

Outputs: rows (dicts, SI units in the keys), a CSV and a Markdown table; the plot of
the rows is :func:`floating_bridge_twin.viz.sweep_plot.write_plot`.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from floating_bridge_twin.analysis.backends import LocalBackend
from floating_bridge_twin.core.errors import InputError
from floating_bridge_twin.analysis.simulate import simulate

__all__ = ['crossing_duration', 'run_point', 'sweep', 'write_csv', 'write_markdown', 'COLUMNS']

COLUMNS = ('speed_m_s', 'mass_kg', 'node', 'node_accumulation_m', 'max_accumulation_m',
           'max_accumulation_node', 'min_displacement_m', 'max_hinges_at_stops', 'duration_s',
           'wall_time_s')


def crossing_duration(model, speed_m_s: float, tail_s: float = 0.5) -> float:
    """Time (s) for the vehicle to go from start_x to the far end, plus tail_s."""
    return max(model.bridge_length - model.vehicle_start_x, 0.0) / speed_m_s + tail_s


def run_point(model, speed_m_s: float, mass_kg: float, node: int, duration_s: float,
              vehicles=None) -> dict:
    """One grid point: a simulate run and its row. ``vehicles``: a convoy
    (:func:`simulate.parse_vehicles`), every vehicle at the grid's speed, the lead of the
    grid's mass."""
    if vehicles:
        vehicles = [{**v, 'speed': speed_m_s, **({'mass': mass_kg} if i == 0 else {})}
                    for i, v in enumerate(vehicles)]
        duration_s += max(0.0, -min(float(v.get('start_x', 0.0)) for v in vehicles)) \
            / speed_m_s
    r = simulate(model, speed_m_s=speed_m_s, mass_kg=mass_kg, duration_s=duration_s,
                 keep_history=False, vehicles=vehicles or None)
    s = r.summary
    return {'speed_m_s': speed_m_s, 'mass_kg': mass_kg, 'node': node,
            'node_accumulation_m': s['nodes'][node]['accumulation_m'],
            'max_accumulation_m': s['max_accumulation_m'],
            'max_accumulation_node': s['max_accumulation_node'],
            'min_displacement_m': min(n['min_m'] for n in s['nodes']),
            'max_hinges_at_stops': s['run']['max_hinges_at_stops'],
            'duration_s': s['run']['duration_s'], 'wall_time_s': s['run']['wall_time_s']}


def _run(args):
    return run_point(*args)


def _values(values, name: str, unit: str, lo: float, hi: float) -> list[float]:
    out = []
    for v in values:
        try:
            f = float(v)
        except (TypeError, ValueError) as err:
            raise InputError(f'{name}: {v!r} is not a number ({unit})') from err
        if not math.isfinite(f) or not lo < f <= hi:
            raise InputError(f'{name}: {v!r} must be in ({lo:g}, {hi:g}] {unit}')
        out.append(f)
    if not out:
        raise InputError(f'{name}: give at least one value ({unit})')
    return out


def sweep(model, speeds_m_s, masses_kg, *, node: int = 6, tail_s: float = 0.5,
          workers: int | None = None, backend=None, progress: bool | None = None,
          vehicles=None
          ) -> list[dict]:
    """Rows for every (mass, speed) pair, masses outer, speeds inner, in that order
    (``vehicles``: a convoy, see :func:`run_point`).

    ``backend``: a :class:`backends.Backend` to run the points on (the caller closes
    it); default: :class:`backends.LocalBackend` with ``workers`` processes (all cores
    by default). ``progress``: a progress bar on stderr (None: on a terminal)."""
    speeds = _values(speeds_m_s, 'speeds', 'm/s', 0.0, 100.0)
    masses = _values(masses_kg, 'masses', 'kg', 0.0, 1.0e7)
    if isinstance(node, bool) or not isinstance(node, int) or not 0 <= node <= model.pontoons:
        raise InputError(f'node must be an integer in 0..{model.pontoons}, got {node!r}')
    if len(speeds) * len(masses) > 10000:
        raise InputError(f'grid of {len(speeds) * len(masses)} points is too large (max 10000)')
    if vehicles is not None:
        from floating_bridge_twin.analysis.simulate import parse_vehicles
        parse_vehicles(vehicles, model, speeds[0])       # checked once, here
    jobs = [(model, v, m, node, crossing_duration(model, v, tail_s), vehicles)
            for m in masses for v in speeds]
    if backend is not None and workers is not None:
        raise InputError(f'workers: {workers!r} is for the default local back-end; '
                         f'the given {backend.name} back-end has its own workers')
    run = dict(warm_up=model.engine == 'fast', desc='sweep', progress=progress)
    if backend is not None:
        return backend.map(_run, jobs, **run)
    with LocalBackend(workers) as local:
        return local.map(_run, jobs, **run)


def write_csv(rows: list[dict], path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    with p.open('w', newline='') as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for r in rows:
            w.writerow({k: (repr(r[k]) if isinstance(r[k], float) else r[k]) for k in COLUMNS})
    return p


def write_markdown(rows: list[dict], path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    node = rows[0]['node'] if rows else 0
    lines = [f'| mass (t) | speed (m/s) | accumulation at node {node} (m) | '
             'bridge-wide accumulation (m) | at node | lowest displacement (m) | '
             'hinges at stops (max) |', '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f"| {r['mass_kg'] / 1000:g} | {r['speed_m_s']:g} | "
                     f"{r['node_accumulation_m']:.4f} | {r['max_accumulation_m']:.4f} | "
                     f"{r['max_accumulation_node']} | {r['min_displacement_m']:.4f} | "
                     f"{r['max_hinges_at_stops']} |")
    p.write_text('\n'.join(lines) + '\n')
    return p
