"""The water-depth rows of docs/validation.md section 0b (``scripts/validation.py --depth``).

For each BEM database of :data:`DEPTH_DBS` that exists: the linear analysis with
A(omega), B(omega) at each mode's own frequency (analysis/linear_bem.py, from the
database itself); each database's heave added mass and damping of the middle pontoon at
1 and 2 rad/s; and, where the time domain can realise the database (a passive
state-space fit, core/radiation.py; otherwise the loader's refusal is recorded), the
reference scenario under ``hydro.model: bem`` with it (viscous ratios kept): node 6 at
the source's five speeds, the bridge-wide largest, and 135 t at 1.87 m/s node 3 (the
runs of Table 1b/4b).
Runs are cached in ``OUT/depth_runs.json`` under the database's name, size and mtime, so
a database made later adds its rows without redoing the others.

The mesh rows: ``deep, 1.4 m`` against the shipped ``deep, 0.7 m`` is the coarse-mesh
error of the 1.4 m databases (same water, only the panels differ); ``10 m, 1.0 m``
against ``10 m, 1.4 m`` the same check in finite depth.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
HYDRO = ROOT / 'msg_config' / 'hydro'
MESH = ROOT / 'out' / 'depth'

#: (label, depth m, panel m, top frequency rad/s, database path, made from): the
#: finite-depth ones ship (1.4 m panels, cut to 4 rad/s by scripts/truncate_hydro_db.py);
#: the mesh checks are cut from the hydro command's output in out/depth/ when present.
DEPTH_DBS = (
    ('deep', math.inf, 0.7, 6.0, HYDRO / 'reference_deep.npz', None),
    ('deep', math.inf, 1.4, 4.0, MESH / 'reference_deep_1m4_w4.npz',
     MESH / 'reference_deep_1m4.npz'),
    ('20 m', 20.0, 1.4, 4.0, HYDRO / 'reference_20m.npz', MESH / 'reference_20m_1m4.npz'),
    ('10 m', 10.0, 1.4, 4.0, HYDRO / 'reference_10m.npz', MESH / 'reference_10m_1m4.npz'),
    ('10 m', 10.0, 1.0, 4.0, MESH / 'reference_10m_w4.npz', MESH / 'reference_10m.npz'),
    ('5 m', 5.0, 1.4, 4.0, HYDRO / 'reference_5m.npz', MESH / 'reference_5m_1m4.npz'),
)
#: how to make a missing one (the hydro command, then the cut; ~7 to 10 min each at
#: 1.4 m on the loaded 2-core machine, 24 min at 1.0 m)
RECIPE = ('floating-bridge-twin hydro msg_config/reference_50t.yaml --depth {depth} '
          '--omega 0.1:6.0:0.1 --panel-size {panel} --out {src}; '
          'python scripts/truncate_hydro_db.py {src} {path} --max-omega 4')


def _available():
    """DEPTH_DBS whose file exists, cutting the mesh checks from their source if needed."""
    from truncate_hydro_db import truncate
    out = []
    for label, depth, panel, top, path, src in DEPTH_DBS:
        if not path.exists() and src is not None and src.exists() and path.parent == MESH:
            truncate(src, path, top)
        if path.exists():
            out.append((label, depth, panel, top, path))
    return out


def _key(path: Path) -> str:
    st = os.stat(path)
    return f'{path.name}:{st.st_size}:{st.st_mtime_ns}'


def depth_jobs(speeds):
    """(key, changes, speed, mass, node) jobs of validation.run for each existing database."""
    J = []
    for label, depth, panel, _top, path in _available():
        ch = {'hydro_model': 'bem', 'hydro_database': str(path)}
        tag = (label, panel)
        for v in speeds:
            J.append((('depth', tag, v), ch, v, 50000.0, 6))
        J.append((('depth135', tag), ch, 1.87, 135000.0, 3))
    return J


def water_numbers(path: Path) -> dict:
    """Middle pontoon (k = 7) heave A and B at 1 and 2 rad/s, and the realisation's fit."""
    from floating_bridge_twin.core.hydro_db import load_database
    db = load_database(path)
    k = db.n_pontoons // 2
    out = {}
    for w in (1.0, 2.0):
        i = int(np.argmin(np.abs(db.omega - w)))
        out[f'A77_{w:g}'] = float(db.added_mass[i, 2 * k, 2 * k])
        out[f'B77_{w:g}'] = float(db.radiation_damping[i, 2 * k, 2 * k])
        out[f'Asum_{w:g}'] = float(db.added_mass[i, ::2, ::2].sum())
    out['A77_inf'] = float(db.added_mass_inf[2 * k, 2 * k])
    out['Bsum_0.1'] = float(db.radiation_damping[0, ::2, ::2].sum())
    out['repair'] = db.repair
    return out


def depth_study(a, backend, run, base, speeds, rms_vs_source) -> str:
    """Run (or take from the cache) the depth rows; return the Markdown of section 0b."""
    from floating_bridge_twin.analysis.linear_bem import frequency_dependent
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    cache_path = out / 'depth_runs.json'
    cache = json.loads(cache_path.read_text()) if cache_path.exists() else {}
    todo, rows = [], {}
    for label, depth, panel, top, path in _available():
        key = _key(path)
        if key in cache:
            rows[(label, panel)] = cache[key]
        else:
            todo.append((label, depth, panel, top, path, key))
    for label, depth, panel, top, path, key in todo:
        from floating_bridge_twin.core.errors import BridgeTwinError
        from floating_bridge_twin.core.hydro_db import load_database
        db = load_database(path)
        fd = frequency_dependent(base(), database=db)    # no time-domain realisation needed
        rec = {'wave_speed_m_s': fd['wave_speed_m_s'], 'longest_period_s': fd['periods_s'][0],
               'longest_damping_ratio': max(fd['modes'], key=lambda r: r['period_s'])[
                   'damping_ratio'], 'water': water_numbers(path), 'top_rad_s': top}
        try:
            m = base(hydro_model='bem', hydro_database=str(path))
        except BridgeTwinError as err:      # the loader refuses a non-passive realisation
            rec['refused'] = str(err)
        else:
            jobs = [j for j in depth_jobs(speeds) if j[0][1] == (label, panel)]
            done = dict(backend.map(run, jobs, warm_up=True, desc=f'depth {label} {panel}'))
            rec.update({
                'node6_m': [done[('depth', (label, panel), v)]['node_accumulation_m']
                            for v in speeds],
                'bridge_m': [done[('depth', (label, panel), v)]['bridge_accumulation_m']
                             for v in speeds],
                'bridge_node': [done[('depth', (label, panel), v)]['bridge_accumulation_node']
                                for v in speeds],
                'r135': done[('depth135', (label, panel))],
                'fit_states': int(m.radiation.n_states),
                'passivity': float(m.radiation.passivity)})
        cache[key] = rec
        rows[(label, panel)] = rec
        cache_path.write_text(json.dumps(cache, indent=1))
    order = [(lab, p) for lab, _d, p, _t, _path in _available()]
    rows = {k: rows[k] for k in order if k in rows}      # the order of DEPTH_DBS
    return depth_tables(rows, speeds, rms_vs_source)


def depth_tables(rows, speeds, rms_vs_source) -> str:
    f3 = lambda x: f'{x:.3f}'     # noqa: E731
    out = ['\n### Table 12: water depth (bem + viscous, 50 t, moving mass, critical; '
           'accumulation, m)\n',
           '| water | panels (m), top rad/s | ' + ' | '.join(f'node 6 at {v:g} m/s' for v in speeds)
           + ' | RMS vs source (m) | bridge-wide at ' + ', '.join(f'{v:g}' for v in speeds)
           + ' m/s (node) | 135 t, 1.87 m/s, node 3 | wave speed, A(omega) (m/s) | '
           'longest period (s), damping ratio |',
           '|---|---|' + '---|' * len(speeds) + '---|---|---|---|---|']
    for (label, panel), r in rows.items():
        lin = (f"{r['wave_speed_m_s']:.2f} | {r['longest_period_s']:.3f}, "
               f"{r['longest_damping_ratio']:.3f} |")
        pl = f"{panel:g}, {r['top_rad_s']:g}"
        if 'refused' in r:
            out.append(f'| {label} | {pl} | ' + ' | '.join('refused' for _ in speeds)
                       + ' | - | - | - | ' + lin)
            continue
        out.append(f'| {label} | {pl} | ' + ' | '.join(f3(x) for x in r['node6_m'])
                   + f" | {f3(rms_vs_source(r['node6_m']))} | "
                   + ', '.join(f'{f3(x)} ({n})' for x, n in zip(r['bridge_m'], r['bridge_node']))
                   + f" | {f3(r['r135']['node_accumulation_m'])} | " + lin)
    refused = [(lab, p, r['refused']) for (lab, p), r in rows.items() if 'refused' in r]
    if refused:
        out.append('\n"refused": the time domain cannot use the database (the loader\'s '
                   'message): ' + '; '.join(f'{lab} at {p:g} m: {msg}' for lab, p, msg in refused))
    out += ['\n### Table 13: the databases (middle pontoon k = 7, heave; whole-bridge heave '
            'added mass = sum of the heave block)\n',
            '| water | panels (m) | A77 at 1 rad/s (kg) | A77 at 2 rad/s (kg) | A77 inf (kg) | '
            'B77 at 1 rad/s (N s/m) | B77 at 2 rad/s (N s/m) | whole bridge A at 1 rad/s (kg) | '
            'whole bridge B at 0.1 rad/s (N s/m) | realisation: states, passivity |',
            '|---|---|---|---|---|---|---|---|---|---|']
    for (label, panel), r in rows.items():
        w = r['water']
        fit = ('none passive' if 'refused' in r
               else f"{r['fit_states']}, {r['passivity']:.1e}")
        out.append(f"| {label} | {panel:g} | {w['A77_1']:,.0f} | {w['A77_2']:,.0f} | "
                   f"{w['A77_inf']:,.0f} | {w['B77_1']:,.0f} | {w['B77_2']:,.0f} | "
                   f"{w['Asum_1']:.3g} | {w['Bsum_0.1']:.3g} | {fit} |")
    missing = [(lab, d, p, path, src) for lab, d, p, _t, path, src in DEPTH_DBS
               if (lab, p) not in rows]
    if missing:
        out.append('\nNot computed here: ' + '; '.join(
            f'{lab} at {p:g} m (`' + RECIPE.format(
                depth='inf' if math.isinf(d) else f'{d:g}', panel=p,
                src=(src or path).relative_to(ROOT), path=path.relative_to(ROOT)) + '`)'
            for lab, d, p, path, src in missing))
    return '\n'.join(out) + '\n'
