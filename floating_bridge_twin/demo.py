"""``make demo``: the source's reference cases, simulated offline, with plots and a summary.

Runs the 50 t load at 3, 6, 9, 10 and 15 m/s (node 6) and the 135 t load at
1.87 m/s (node 3) in parallel on the machine's cores, then writes
``summary.json``, ``summary.md`` and ``node_histories.png`` to the output folder.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from .config import config_dir
from .model import BridgeModel
from .simulate import simulate

CASES = [('reference_50t.yaml', s, 6) for s in (3.0, 6.0, 9.0, 10.0, 15.0)] + [
    ('reference_135t.yaml', 1.87, 3)]


def _run(case):
    name, speed, node = case
    model = BridgeModel.from_yaml(config_dir() / name)
    res = simulate(model, speed_m_s=speed)
    step = max(1, int(round(0.01 / model.dt)))
    return {'config': name, 'speed_m_s': speed, 'node': node,
            'mass_kg': model.vehicle_mass, 'bridge_length_m': model.bridge_length,
            't': res.t[::step].tolist(), 'x': res.vehicle_x[::step].tolist(),
            'disp': res.disp[::step, node].tolist(), 'summary': res.summary}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument('--out', default='out/demo', help='output folder')
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    workers = max(1, min(len(CASES), os.cpu_count() or 1))
    with ProcessPoolExecutor(workers) as pool:
        runs = list(pool.map(_run, CASES))
    rows = []
    for r in runs:
        s = r['summary']
        rows.append({'case': f"{r['mass_kg'] / 1000:g} t at {r['speed_m_s']:g} m/s",
                     'node': r['node'],
                     'accumulation_m': s['nodes'][r['node']]['accumulation_m'],
                     'min_m': s['nodes'][r['node']]['min_m'],
                     'bridge_max_accumulation_m': s['max_accumulation_m'],
                     'real_time_factor': s['run']['real_time_factor']})
    (out / 'summary.json').write_text(json.dumps({'cases': rows, 'runs': [r['summary'] for r in runs]},
                                                 indent=2))
    lines = ['| case | node | accumulation (m) | min (m) | bridge max accumulation (m) | real-time factor |',
             '|---|---|---|---|---|---|']
    lines += [f"| {r['case']} | {r['node']} | {r['accumulation_m']:.3f} | {r['min_m']:.3f} | "
              f"{r['bridge_max_accumulation_m']:.3f} | {r['real_time_factor']:.2f} |" for r in rows]
    (out / 'summary.md').write_text('\n'.join(lines) + '\n')

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    for r in runs:
        xl = np.array(r['x']) / r['bridge_length_m']
        ax = axes[0] if r['mass_kg'] < 100000 else axes[1]
        ax.plot(xl, r['disp'], label=f"{r['speed_m_s']:g} m/s")
    for ax, node, title in ((axes[0], 6, '50 t load, node 6'), (axes[1], 3, '135 t load, node 3')):
        ax.axvline(node * 6.7 / 100.5, color='k', lw=0.6, ls=':')
        ax.set_xlabel('vehicle position x / L_bridge (1)')
        ax.set_ylabel(f'node {node} displacement (m)')
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(out / 'node_histories.png', dpi=110)
    print('\n'.join(lines))
    print(f'wrote {out / "summary.json"}, {out / "summary.md"}, {out / "node_histories.png"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
