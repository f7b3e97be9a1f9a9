#!/usr/bin/env python3
"""Regenerate every number of docs/validation.md.

    .venv/bin/python scripts/validation.py [--out out/validation] [--quick]
        [--backend local|dask] [--address HOST:PORT] [--workers N] [--cache-dir DIR]

Runs the twin (``simulate``, fixed step) on the source's cases and on the variants
that isolate one effect each, in parallel on a compute back-end (``analysis.backends``,
as ``floating-bridge-twin sweep``: local processes by default, or a Dask cluster; the
numbers are the same on every back-end), plus static solves and linear analyses,
and writes ``results.json`` and ``tables.md`` (the Markdown tables of the page, in
its order) to ``--out``. Every run starts from the unloaded equilibrium with the
vehicle entering at x = 0 and lasts until the vehicle reaches the far end plus
0.5 s (``analysis.sweep.crossing_duration``), so the per-node accumulation is complete.
Both water models: the coefficient model of the reference scenario, and ``hydro.model:
bem`` with the shipped deep-water database (``BEM``; viscous ratios kept, and zeroed for
potential flow alone), for Tables 1b, 4b, 8b and 11 (docs/validation.md section 0).
``--quick`` runs only the main tables (a smoke test); ``--depth`` only the water-depth
rows of section 0b (``scripts/validation_depth.py``: the shipped finite-depth databases
and the mesh-check ones, cached per database in ``OUT/depth_runs.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from floating_bridge_twin.analysis.backends import make_backend  # noqa: E402
from floating_bridge_twin.analysis.linear import analyse  # noqa: E402
from floating_bridge_twin.cli.cmd_analysis import PROGRESS, add_backend_arguments  # noqa: E402
from floating_bridge_twin.core.errors import BridgeTwinError  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.analysis.simulate import simulate  # noqa: E402
from floating_bridge_twin.core.statics import static_equilibrium  # noqa: E402
from floating_bridge_twin.analysis.sweep import crossing_duration  # noqa: E402
from floating_bridge_twin.analysis.linear_bem import frequency_dependent  # noqa: E402

sys.path.insert(0, str(ROOT / 'scripts'))

REF50 = ROOT / 'msg_config' / 'reference_50t_coefficients.yaml'
#: the shipped deep-water BEM database (docs/hydro_database.md); the bem runs are the
#: reference scenario with ``hydro: {model: bem, database: hydro/reference_deep.npz}``
BEM_DB = ROOT / 'msg_config' / 'hydro' / 'reference_deep.npz'
BEM = {'hydro_model': 'bem', 'hydro_database': str(BEM_DB)}
#: potential flow alone: radiation damping only, no added viscous damping
BEM_POTENTIAL = {**BEM, 'heave_damping_ratio': 0.0, 'pitch_damping_ratio': 0.0}
SPEEDS = (3.0, 6.0, 9.0, 10.0, 15.0)
SOURCE_NODE6 = {3.0: '0.05', 6.0: '0.10', 9.0: '~0.15 (model test; HMM above it)',
                10.0: '0.12', 15.0: '0.24'}
A0 = 0.01 * math.pi


def base(**changes) -> BridgeModel:
    return BridgeModel.from_yaml(REF50).replace(**changes)


def run(job):
    """One crossing: returns the job's key and its numbers."""
    key, changes, speed, mass, node = job
    m = base(**changes)
    t0 = time.perf_counter()
    r = simulate(m, speed_m_s=speed, mass_kg=mass, duration_s=crossing_duration(m, speed),
                 keep_history=True)
    nd = r.summary['nodes']
    d = r.disp[:, node]
    # node time history before the vehicle reaches it: its oscillation, the largest
    # deviation from its own 1 s running mean (1 s ~ the bridge's longest period)
    before = r.vehicle_x < node * m.pontoon_length
    win = max(int(round(1.0 / m.dt)), 1)
    mean = np.convolve(d, np.ones(win) / win, mode='same')
    core = before.copy()
    core[:win // 2] = False
    return key, {
        'node': node, 'node_accumulation_m': nd[node]['accumulation_m'],
        'node_min_m': nd[node]['min_m'],
        'bridge_accumulation_m': r.summary['max_accumulation_m'],
        'bridge_accumulation_node': r.summary['max_accumulation_node'],
        'lowest_m': min(n['min_m'] for n in nd),
        'max_hinges_at_stops': r.summary['run']['max_hinges_at_stops'],
        'node_oscillation_m': float(np.max(np.abs(d - mean)[core])) if core.any() else 0.0,
        'wall_s': time.perf_counter() - t0,
    }


def quasi_static(job):
    """Largest static uplift of node 6 with the vehicle parked at x (m) behind it."""
    x, changes = job
    m = base(**changes)
    s = static_equilibrium(m, vehicle_x=x)
    z_eq = m.hinge_height - m.draft
    return x, float(s.node_z[6] - z_eq), int(np.count_nonzero(s.side))


def task(job):
    """One job of the study on a back-end's worker: ``('run', job)`` a crossing
    (:func:`run`), ``('static', job)`` a static solve (:func:`quasi_static`)."""
    kind, arg = job
    return run(arg) if kind == 'run' else quasi_static(arg)


def jobs(quick: bool):
    J = []
    for vm in ('moving_force', 'moving_mass'):
        for dm in ('critical_fraction', 'per_unit_mass'):
            for v in SPEEDS:
                J.append((('main', vm, dm, v), {'vehicle_model': vm, 'damping_model': dm},
                          v, 50000.0, 6))
    for name, changes in (('viscous', BEM), ('potential', BEM_POTENTIAL)):
        for v in SPEEDS:
            J.append((('bem', name, v), changes, v, 50000.0, 6))
    if quick:
        return J
    for name, changes in (('viscous', BEM), ('potential', BEM_POTENTIAL)):
        J.append((('bem135', name), changes, 1.87, 135000.0, 3))
    for v in (3.0, 15.0):
        J.append((('bemdt', 0.0005, v), {**BEM, 'dt': 0.0005}, v, 50000.0, 6))
    for v in (9.0, 15.0):
        for ends in ('free', 'pinned'):
            J.append((('bemends', ends, v), {**BEM, 'left_end': ends, 'right_end': ends},
                      v, 50000.0, 6))
    for v in (3.0, 15.0):
        for f in (0.0, 2.0):
            J.append((('bemplay', f, v), {**BEM, 'hinge_play': f * A0}, v, 50000.0, 6))
    for dt in (0.0005, 0.001, 0.002):
        for v in (3.0, 15.0):
            J.append((('dt', dt, v), {'dt': dt}, v, 50000.0, 6))
    for fp in (2.0, 4.0, 8.0):
        for v in SPEEDS:
            J.append((('footprint', fp, v), {'vehicle_footprint': fp}, v, 50000.0, 6))
    for ends in ('free', 'pinned'):
        for v in SPEEDS:
            J.append((('ends', ends, v), {'left_end': ends, 'right_end': ends}, v, 50000.0, 6))
    for vm in ('moving_force', 'moving_mass'):
        for dm in ('critical_fraction', 'per_unit_mass'):
            J.append((('135t', vm, dm), {'vehicle_model': vm, 'damping_model': dm},
                      1.87, 135000.0, 3))
    for f in (None, 0.0, 0.5, 2.0, 4.0):
        for v in (3.0, 9.0, 15.0):
            J.append((('play', f, v), {'hinge_play': None if f is None else f * A0},
                      v, 50000.0, 6))
    for cm in (0.0, 3.6):
        for v in (3.0, 9.0, 15.0):
            J.append((('added_mass', cm, v), {'added_mass_coefficient': cm}, v, 50000.0, 6))
    for mm in (4.0, 9.0):
        for dm in ('critical_fraction', 'per_unit_mass'):
            for v in SPEEDS:
                J.append((('wave', mm, dm, v), {'pontoon_mass': 5440.0 * mm,
                                                'damping_model': dm}, v, 50000.0, 6))
    for mult in (0.25, 0.5):
        for v in SPEEDS:
            J.append((('damp', mult, v), {'heave_damping_ratio': 0.28 * mult,
                                          'pitch_damping_ratio': 0.40 * mult}, v, 50000.0, 6))
    for f, mm in CAL_GRID:
        if (f, mm) in ((1.0, 1.0),):
            continue
        for v in SPEEDS:
            J.append((('cal', f, mm, v), {'hinge_play': f * A0, 'pontoon_mass': 5440.0 * mm,
                                         'damping_model': 'per_unit_mass'}, v, 50000.0, 6))
    return J


#: calibration search: (hinge play multiple, pontoon mass multiple), per-unit-mass damping
CAL_GRID = [(f, mm) for f in (1.0, 2.0, 3.0) for mm in (1.0, 4.0, 9.0)]
SOURCE_VALUES = {3.0: 0.05, 6.0: 0.10, 9.0: 0.15, 10.0: 0.12, 15.0: 0.24}


def calibration_table(R) -> str:
    rows = []
    for f, mm in CAL_GRID:
        if (f, mm) == (1.0, 1.0):
            acc = [R[('main', 'moving_mass', 'per_unit_mass', v)]['node_accumulation_m']
                   for v in SPEEDS]
        else:
            acc = [R[('cal', f, mm, v)]['node_accumulation_m'] for v in SPEEDS]
        rms = math.sqrt(sum((a - SOURCE_VALUES[v]) ** 2 for a, v in zip(acc, SPEEDS)) / len(SPEEDS))
        rows.append((rms, f, mm, acc))
    rows.sort()
    out = ['| play x | pontoon mass x | draft (m) | ' + ' | '.join(f'{v:g} m/s' for v in SPEEDS)
           + ' | rms vs source (m) |', '|---|---|---|' + '---|' * len(SPEEDS) + '---|']
    src = '| source | | | ' + ' | '.join(f'{SOURCE_VALUES[v]:.2f}' for v in SPEEDS) + ' | |'
    out.append(src)
    for rms, f, mm, acc in rows:
        draft = base(pontoon_mass=5440.0 * mm).draft
        out.append(f'| {f:g} | {mm:g} | {draft:.2f} | ' + ' | '.join(f'{a:.3f}' for a in acc)
                   + f' | {rms:.3f} |')
    return '\n'.join(out) + '\n'


def fmt(x, nd=3):
    return '-' if x is None else f'{x:.{nd}f}'


def tables(R, QS, W) -> str:
    out = []
    add = out.append
    add('### Table 1: node 6, 50 t, the source beside the twin (accumulation, m)\n')
    add('| speed (m/s) | source | moving force, critical | moving force, per mass | '
        'moving mass, critical | moving mass, per mass | v / c |')
    add('|---|---|---|---|---|---|---|')
    c = W[('ref',)]['wave_speed_m_s']
    for v in SPEEDS:
        cells = [fmt(R[('main', vm, dm, v)]['node_accumulation_m'])
                 for vm in ('moving_force', 'moving_mass')
                 for dm in ('critical_fraction', 'per_unit_mass')]
        add(f'| {v:g} | {SOURCE_NODE6[v]} | ' + ' | '.join(cells) + f' | {v / c:.2f} |')
    add('\nBridge-wide (largest over nodes, at node) and lowest displacement, moving mass, '
        'critical:\n')
    add('| speed (m/s) | bridge-wide (m) | node | lowest (m) | hinges at stops (max) | '
        'node 6 oscillation before arrival (m) |')
    add('|---|---|---|---|---|---|')
    for v in SPEEDS:
        r = R[('main', 'moving_mass', 'critical_fraction', v)]
        add(f"| {v:g} | {fmt(r['bridge_accumulation_m'])} | {r['bridge_accumulation_node']} | "
            f"{fmt(r['lowest_m'])} | {r['max_hinges_at_stops']} | {fmt(r['node_oscillation_m'])} |")
    add(bem_main_table(R))
    if ('dt', 0.001, 3.0) not in R:
        return '\n'.join(out) + '\n'
    add('\n### Table 2: step convergence (moving mass, critical; node 6, m)\n')
    add('| speed (m/s) | dt 0.5 ms | dt 1 ms | dt 2 ms | |1 ms - 0.5 ms| |')
    add('|---|---|---|---|---|')
    for v in (3.0, 15.0):
        a = [R[('dt', dt, v)]['node_accumulation_m'] for dt in (0.0005, 0.001, 0.002)]
        add(f'| {v:g} | {a[0]:.4f} | {a[1]:.4f} | {a[2]:.4f} | {abs(a[1] - a[0]) * 1000:.2f} mm |')
    add('\n### Table 3: choices the source leaves open (moving mass, critical; node 6, m)\n')
    add('| speed (m/s) | point load | footprint 2 m | 4 m | 8 m | ends free | ends pinned |')
    add('|---|---|---|---|---|---|---|')
    for v in SPEEDS:
        cells = [R[('main', 'moving_mass', 'critical_fraction', v)]['node_accumulation_m']]
        cells += [R[('footprint', fp, v)]['node_accumulation_m'] for fp in (2.0, 4.0, 8.0)]
        cells += [R[('ends', e, v)]['node_accumulation_m'] for e in ('free', 'pinned')]
        add(f'| {v:g} | ' + ' | '.join(fmt(x) for x in cells) + ' |')
    add('\n### Table 4: 135 t at 1.87 m/s, node 3\n')
    add('| vehicle model | damping | accumulation (m) | lowest at node 3 (m) | '
        'oscillation before arrival (m) |')
    add('|---|---|---|---|---|')
    for vm in ('moving_force', 'moving_mass'):
        for dm in ('critical_fraction', 'per_unit_mass'):
            r = R[('135t', vm, dm)]
            add(f"| {vm} | {dm} | {fmt(r['node_accumulation_m'])} | {fmt(r['node_min_m'])} | "
                f"{fmt(r['node_oscillation_m'])} |")
    add('\n### Table 5: what drives the accumulation (moving mass, critical unless noted; '
        'node 6, m)\n')
    add('| variant | 3 m/s | 9 m/s | 15 m/s |')
    add('|---|---|---|---|')
    ref = {v: R[('main', 'moving_mass', 'critical_fraction', v)]['node_accumulation_m']
           for v in SPEEDS}
    add('| reference (play 1.8 deg, c_m 1.8) | ' + ' | '.join(fmt(ref[v]) for v in (3.0, 9.0, 15.0))
        + ' |')
    for f in (0.0, 0.5, 2.0, 4.0, None):
        name = 'no stops (free hinges)' if f is None else f'play x {f:g}'
        add(f'| {name} | ' + ' | '.join(fmt(R[("play", f, v)]["node_accumulation_m"])
                                        for v in (3.0, 9.0, 15.0)) + ' |')
    for cm in (0.0, 3.6):
        add(f'| added mass c_m = {cm:g} | ' + ' | '.join(
            fmt(R[('added_mass', cm, v)]['node_accumulation_m']) for v in (3.0, 9.0, 15.0)) + ' |')
    for mult in (0.25, 0.5):
        add(f'| damping ratios x {mult:g} | ' + ' | '.join(
            fmt(R[('damp', mult, v)]['node_accumulation_m']) for v in (3.0, 9.0, 15.0)) + ' |')
    add('| moving force (no vehicle inertia) | ' + ' | '.join(
        fmt(R[('main', 'moving_force', 'critical_fraction', v)]['node_accumulation_m'])
        for v in (3.0, 9.0, 15.0)) + ' |')
    add('| per-unit-mass damping | ' + ' | '.join(
        fmt(R[('main', 'moving_mass', 'per_unit_mass', v)]['node_accumulation_m'])
        for v in (3.0, 9.0, 15.0)) + ' |')
    add('\n### Table 6: quasi-static uplift of node 6 (static solve, vehicle parked at x)\n')
    add('| x (m) | ' + ' | '.join(f'{x:.1f}' for x, _, _ in QS) + ' |')
    add('|---|' + '---|' * len(QS))
    add('| node 6 (m) | ' + ' | '.join(f'{u:.3f}' for _, u, _ in QS) + ' |')
    add('| hinges at stops | ' + ' | '.join(str(k) for _, _, k in QS) + ' |')
    add(f'\nLargest quasi-static uplift of node 6: {max(u for _, u, _ in QS):.3f} m.')
    add('\n### Table 7: wave speed (linear analysis) and the speed ratio (moving mass; node 6, m)\n')
    add('| pontoon mass | draft (m) | wave speed c (m/s) | damping | ' +
        ' | '.join(f'{v:g} m/s' for v in SPEEDS) + ' |')
    add('|---|---|---|---|' + '---|' * len(SPEEDS))
    for mm in (1.0, 4.0, 9.0):
        w = W[('mass', mm)]
        for dm in ('critical_fraction', 'per_unit_mass'):
            if mm == 1.0:
                acc = [R[('main', 'moving_mass', dm, v)]['node_accumulation_m'] for v in SPEEDS]
            else:
                acc = [R[('wave', mm, dm, v)]['node_accumulation_m'] for v in SPEEDS]
            cells = [f'{a:.3f} ({v / w["wave_speed_m_s"]:.2f})' for a, v in zip(acc, SPEEDS)]
            add(f"| {5440 * mm / 1000:g} t | {w['draft_m']:.3f} | {w['wave_speed_m_s']:.1f} | "
                f"{dm} | " + ' | '.join(cells) + ' |')
    add('\n(each cell: accumulation in m, and in brackets v / c)')
    wr = W[('ref',)]
    add('\n### Table 10: calibration search (moving mass, per-unit-mass damping; node 6, m; '
        'best fit first)\n')
    add(calibration_table(R))
    add('\n### Table 8: linear analysis of the reference bridge\n')
    add(f"- free hinges: longest undamped period {wr['free_hinges']['periods_s'][0]:.3f} s, "
        f"shortest chain period {wr['chain_shortest_s']:.3f} s; band "
        f"{wr['band_rad_s'][0]:.3f} .. {wr['band_rad_s'][1]:.3f} rad/s")
    add(f"- wave speed (least phase speed, eigen-solution) {wr['wave_speed_m_s']:.2f} m/s; "
        f"dispersion formula zone edge {wr['wave_speed_dispersion_m_s']:.2f} m/s")
    add(f"- largest group speed: eigen-solution {wr['max_group_speed_m_s']:.2f} m/s, "
        f"dispersion formula {wr['max_group_speed_dispersion_m_s']:.2f} m/s")
    add(f"- locked hinges (rigid bridge): periods "
        + ', '.join(f'{p:.3f}' for p in wr['locked_hinges']['periods_s']) + ' s')
    add(bem_rest_tables(R, W))
    return '\n'.join(out) + '\n'


def rms_vs_source(acc) -> float:
    """RMS (m) of node-6 accumulations at SPEEDS against SOURCE_VALUES."""
    return math.sqrt(sum((a - SOURCE_VALUES[v]) ** 2 for a, v in zip(acc, SPEEDS)) / len(SPEEDS))


#: the two water models' columns: (label, key of R for speed v)
MODELS = (('coefficients', lambda v: ('main', 'moving_mass', 'critical_fraction', v)),
          ('bem + viscous', lambda v: ('bem', 'viscous', v)),
          ('bem, potential only', lambda v: ('bem', 'potential', v)))


def bem_main_table(R) -> str:
    """Table 1b: node 6 and bridge-wide, both water models against the source."""
    out = ['\n### Table 1b: both water models, node 6 and bridge-wide (50 t, moving mass, '
           'critical; accumulation, m)\n',
           '| speed (m/s) | source | ' + ' | '.join(f'{n}: node 6' for n, _ in MODELS) + ' | '
           + ' | '.join(f'{n}: bridge-wide (node)' for n, _ in MODELS) + ' |',
           '|---|---|' + '---|' * (2 * len(MODELS))]
    for v in SPEEDS:
        rs = [R[k(v)] for _, k in MODELS]
        out.append(f'| {v:g} | {SOURCE_NODE6[v]} | '
                   + ' | '.join(fmt(r['node_accumulation_m']) for r in rs) + ' | '
                   + ' | '.join(f"{fmt(r['bridge_accumulation_m'])} ({r['bridge_accumulation_node']})"
                                for r in rs) + ' |')
    out.append('| RMS vs source (m) | | ' + ' | '.join(
        fmt(rms_vs_source([R[k(v)]['node_accumulation_m'] for v in SPEEDS])) for _, k in MODELS)
        + ' |' + ' |' * len(MODELS))
    out.append('\nLowest displacement anywhere (m) and hinges at stops (max): ' + '; '.join(
        f"{n}: " + ', '.join(f"{v:g} m/s {fmt(R[k(v)]['lowest_m'])} / {R[k(v)]['max_hinges_at_stops']}"
                             for v in SPEEDS) for n, k in MODELS))
    return '\n'.join(out) + '\n'


def bem_rest_tables(R, W) -> str:
    """Tables 4b, 8b and 11: 135 t, the linear analysis and the checks, both models."""
    out = ['\n### Table 4b: 135 t at 1.87 m/s, node 3, both water models (moving mass, '
           'critical)\n',
           '| water model | accumulation (m) | lowest at node 3 (m) | '
           'oscillation before arrival (m) | bridge-wide (m) | at node |',
           '|---|---|---|---|---|---|']
    for name, key in (('coefficients', ('135t', 'moving_mass', 'critical_fraction')),
                      ('bem + viscous', ('bem135', 'viscous')),
                      ('bem, potential only', ('bem135', 'potential'))):
        r = R[key]
        out.append(f"| {name} | {fmt(r['node_accumulation_m'])} | {fmt(r['node_min_m'])} | "
                   f"{fmt(r['node_oscillation_m'])} | {fmt(r['bridge_accumulation_m'])} | "
                   f"{r['bridge_accumulation_node']} |")
    out.append(linear_table(W))
    out += ['\n### Table 11: checks of the bem runs (bem + viscous, 50 t, moving mass; '
            'node 6, m)\n',
            '| variant | 3 m/s | 9 m/s | 15 m/s |', '|---|---|---|---|']
    ref = {v: R[('bem', 'viscous', v)]['node_accumulation_m'] for v in SPEEDS}
    out.append('| reference (dt 1 ms, stiff spring ends, play 1.8 deg) | '
               + ' | '.join(fmt(ref[v], 4) for v in (3.0, 9.0, 15.0)) + ' |')
    g = lambda k: fmt(R[k]['node_accumulation_m'], 4) if k in R else '-'  # noqa: E731
    out.append('| dt 0.5 ms | ' + ' | '.join(g(('bemdt', 0.0005, v)) for v in (3.0, 9.0, 15.0))
               + ' |')
    for e in ('free', 'pinned'):
        out.append(f'| ends {e} | ' + ' | '.join(g(('bemends', e, v)) for v in (3.0, 9.0, 15.0))
                   + ' |')
    for f in (0.0, 2.0):
        out.append(f'| play x {f:g} | ' + ' | '.join(g(('bemplay', f, v))
                                                    for v in (3.0, 9.0, 15.0)) + ' |')
    return '\n'.join(out) + '\n'


def linear_table(W) -> str:
    """Table 8b: the linear analysis under both water models; under bem with A_inf and
    with A(omega), B(omega) at each mode's own frequency (analysis/linear_bem.py)."""
    out = []
    wc, wb, wf = W[('ref',)], W[('bem',)], W[('bem_omega',)]
    out += ['\n### Table 8b: linear analysis, both water models (free hinges unless noted)\n',
            '| quantity | coefficients | bem, A_inf | bem, A(omega) per mode |',
            '|---|---|---|---|']
    pc = wc['free_hinges']['periods_s']
    pb = wb['free_hinges']['periods_s']
    fm = sorted(wf['modes'], key=lambda m: -m['period_s'])
    pf = [m['period_s'] for m in fm]
    out.append(f"| least phase speed, eigen-solution (m/s) | {wc['wave_speed_m_s']:.2f} | "
               f"{wb['wave_speed_m_s']:.2f} | {wf['wave_speed_m_s']:.2f} |")
    out.append(f"| longest undamped period (s) | {pc[0]:.3f} | {pb[0]:.3f} | {pf[0]:.3f} |")
    out.append('| longest damped period (s), its damping ratio (radiation part) | - | - | '
               f"{fm[0]['damped_period_s']:.3f}, {fm[0]['damping_ratio']:.3f} "
               f"({fm[0]['radiation_damping_ratio']:.3f}) |")
    out.append('| damping ratios of the first 8 | - | - | ' + ', '.join(
        f"{m['damping_ratio']:.2f}" for m in fm[:8]) + ' |')
    out.append(f"| shortest chain period (s) | {wc['chain_shortest_s']:.3f} | "
               f"{wb['chain_shortest_s']:.3f} | - |")
    out.append('| first 8 periods (s) | ' + ', '.join(f'{p:.2f}' for p in pc[:8]) + ' | '
               + ', '.join(f'{p:.2f}' for p in pb[:8]) + ' | '
               + ', '.join(f'{p:.2f}' for p in pf[:8]) + ' |')
    out.append(f"| largest group speed, eigen-solution (m/s) | {wc['max_group_speed_m_s']:.2f} | "
               f"{wb['max_group_speed_m_s']:.2f} | - |")
    out.append('| locked hinges (rigid bridge) periods (s) | ' + ', '.join(
        f'{p:.3f}' for p in wc['locked_hinges']['periods_s']) + ' | ' + ', '.join(
        f'{p:.3f}' for p in wb['locked_hinges']['periods_s']) + ' | - |')
    out.append('| v / c at 3, 6, 9, 10, 15 m/s | ' + ', '.join(
        f"{v / wc['wave_speed_m_s']:.2f}" for v in SPEEDS) + ' | ' + ', '.join(
        f"{v / wb['wave_speed_m_s']:.2f}" for v in SPEEDS) + ' | ' + ', '.join(
        f"{v / wf['wave_speed_m_s']:.2f}" for v in SPEEDS) + ' |')
    return '\n'.join(out) + '\n'


def bem_linear() -> dict:
    """The linear analysis of the reference bridge under ``hydro.model: bem`` (A_inf in the
    mass matrix). The dispersion formula of docs/physics.md section 7 is per pontoon (no
    coupling), so the chain's shortest period here is from the eigen-solution: the modes
    below the spectrum's first gap of more than 1.5x (``analysis.linear.analyse``'s rule)."""
    m = base(**BEM)
    w = analyse(m)
    w['draft_m'] = m.draft
    om = np.sort(np.array(w['free_hinges']['periods_s']) ** -1.0 * 2 * math.pi)
    gap = np.flatnonzero(om[1:] / om[:-1] > 1.5)
    top = om[gap[0]] if gap.size else om[-1]
    w['chain_shortest_s'] = float(2 * math.pi / top)
    return w


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('--out', default=str(ROOT / 'out' / 'validation'))
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--depth', action='store_true',
                    help='only the water-depth rows (section 0b, scripts/validation_depth.py), '
                         'written to OUT/depth.md; cached per database')
    add_backend_arguments(ap)
    a = ap.parse_args(argv)
    try:
        with make_backend(a.backend, address=a.address, workers=a.workers,
                          cache_dir=a.cache_dir, timeout_s=a.timeout) as backend:
            if a.depth:
                return depth_only(a, backend)
            return study(a, backend)
    except BridgeTwinError as err:
        print(f'validation: error: {err}', file=sys.stderr)
        return 2


def depth_only(a, backend) -> int:
    """Section 0b alone: the depth rows (scripts/validation_depth.py) to OUT/depth.md."""
    from validation_depth import depth_study
    W = {('ref',): analyse(base()), ('bem',): bem_linear(),
         ('bem_omega',): frequency_dependent(base(**BEM))}
    p = np.array(W[('ref',)]['free_hinges']['periods_s'])
    band = 2 * math.pi / np.array(W[('ref',)]['band_rad_s'])
    W[('ref',)]['chain_shortest_s'] = float(p[p >= band[1] * 0.999].min())
    text = linear_table(W) + depth_study(a, backend, run, base, SPEEDS, rms_vs_source)
    (Path(a.out) / 'depth.md').write_text(text)
    print(text)
    return 0


def study(a, backend) -> int:
    """Every run of the page on ``backend``, then its tables and results.json."""
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    J = jobs(a.quick)
    statics = [] if a.quick else [('static', (x, {})) for x in np.arange(0.0, 40.2, 3.35)]
    done = backend.map(task, [('run', j) for j in J] + statics, warm_up=True,
                       desc='validation', progress=PROGRESS[a.progress])
    R = dict(done[:len(J)])
    QS = done[len(J):]
    W = {}
    for key, changes in ((('ref',), {}), (('mass', 1.0), {}),
                         (('mass', 4.0), {'pontoon_mass': 5440.0 * 4}),
                         (('mass', 9.0), {'pontoon_mass': 5440.0 * 9})):
        m = base(**changes)
        w = analyse(m)
        w['draft_m'] = m.draft
        p = np.array(w['free_hinges']['periods_s'])
        band = 2 * math.pi / np.array(w['band_rad_s'])
        w['chain_shortest_s'] = float(p[p >= band[1] * 0.999].min())
        W[key] = w
    if not a.quick:
        W[('bem',)] = bem_linear()
        W[('bem_omega',)] = frequency_dependent(base(**BEM))
    text = tables(R, QS, W)
    if not a.quick:
        from validation_depth import depth_study
        text += depth_study(a, backend, run, base, SPEEDS, rms_vs_source)
        from floating_bridge_twin.analysis.sweep import sweep, write_markdown
        from floating_bridge_twin.viz.sweep_plot import write_plot
        rows = sweep(base(), (1.87, 3.0, 6.0, 9.0, 10.0, 15.0), (50000.0, 135000.0), node=6,
                     backend=backend, progress=PROGRESS[a.progress])
        write_markdown(rows, out / 'sweep.md')
        write_plot(rows, out / 'sweep.png')
        text += ('\n### Table 9: speed x mass sweep (moving mass, critical; '
                 '`floating-bridge-twin sweep`, plot in sweep.png)\n\n'
                 + (out / 'sweep.md').read_text())
    (out / 'tables.md').write_text(text)
    ser = {'runs': [{'key': list(map(str, k)), **v} for k, v in R.items()],
           'quasi_static': [{'x_m': x, 'node6_m': u, 'hinges_at_stops': k} for x, u, k in QS],
           'wave': {str(k): {kk: vv for kk, vv in w.items() if kk not in ('free_hinges',
                                                                            'locked_hinges')}
                    for k, w in W.items()},
           'backend': backend.name,
           'wall_s': time.perf_counter() - t0}
    (out / 'results.json').write_text(json.dumps(ser, indent=1))
    print(text)
    print(f'{len(J)} runs (+ 12 sweep points unless --quick), {len(QS)} static solves, '
          f'{backend.name} back-end, {time.perf_counter() - t0:.0f} s wall; '
          f'written to {out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
