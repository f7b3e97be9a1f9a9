"""The dynamic excess ahead along whole 50 t crossings, for docs/validation.md section 0c.

For the reference bridge under the bem water (the reference pontoons of
msg_config/reference_50t.yaml with the shipped deep-water database, 15 bays) and the
slow-wave coefficient bridge of test/test_crossing.py (the same pontoons under the
coefficient water with added heave mass 10 m and added pitch inertia 20 I; 8 and 15 bays), at each speed: a
full-step crossing at the 4 ms step (analysis/crossing_run.column_state and the core step),
the dynamic excess ahead (analysis/crossing.assess, static table) every
10 steps (the default eighth-pontoon static table: a quarter-pontoon one adds up to
1.2 cm of interpolation error at 1 m/s), and from it the largest excess, where, the largest from x = 10 m to 20 m before
the far end (after the entry transient), its ratio to the 1 m/s crossing's (for the
15-bay slow-wave bridge, run at 3 m/s only, to its own largest), and its growth
along the crossing (largest over the second half minus over the first, from 10 m).
Writes out/crossing_excess/tables.md and profiles.json (x m, excess m per run); ~12 min of
CPU under load (the bem runs and table dominate).

    .venv/bin/python scripts/crossing_excess.py
"""

import json
from pathlib import Path

import numpy as np

from floating_bridge_twin.analysis.crossing import assess
from floating_bridge_twin.analysis.crossing_run import column_state
from floating_bridge_twin.analysis.static_table import StaticTable
from floating_bridge_twin.core.config import config_dir
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.model import BridgeModel

MASS = 50000.0
#: static-table grid (positions per pontoon): the default eighth
PER_PONTOON = 8
OUT = Path('out/crossing_excess')


def profile(m, table, v, every=10):
    """(x m, excess ahead m) every ``every`` steps while the vehicle is on the bridge."""
    st = column_state(m, v, [MASS], float('nan'))
    out, i = [], 0
    while st.vehicle_x <= m.bridge_length:
        step(m, st, m.dt)
        i += 1
        if i % every or not 0.0 <= st.vehicle_x <= m.bridge_length:
            continue
        qs = assess(m, table, st.q, st.stop_side, st.vehicle_x, MASS, 30.0)
        out.append((float(st.vehicle_x), float(qs.excess_ahead_m)))
    return np.array(out)


def bridges():
    # the reference pontoons under each water: the default (bem, its own class limits) and
    # its coefficient copy (the default limits)
    bem = BridgeModel.from_yaml(config_dir() / 'reference_50t.yaml').replace(dt=0.004)
    yield 'bem reference, 15 bays', bem, (1, 2, 3, 4, 5, 6, 9)
    coef = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    for n, speeds in ((8, (1, 2, 3, 4, 5, 6)), (15, (3,))):
        slow = coef.replace(pontoons=n, dt=0.004, added_mass_coefficient=10.0,
                            added_pitch_inertia_coefficient=20.0)
        yield f'slow wave, {n} bays', slow, speeds


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    rows, prof = [], {}
    for name, m, speeds in bridges():
        table = StaticTable.for_model(m, [MASS], per_pontoon=PER_PONTOON)
        L, e1 = m.bridge_length, None
        for v in speeds:
            a = profile(m, table, float(v))
            x, e = a[:, 0], a[:, 1]
            mid = (x >= 10.0) & (x <= L - 20.0)
            early, late = mid & (x < L / 2), mid & (x >= L / 2)
            e1 = e.max() if e1 is None else e1
            rows.append((name, v, e.max(), x[e.argmax()], e[mid].max(), e.max() / e1,
                         e[late].max() - e[early].max()))
            prof[f'{name}, {v} m/s'] = a.tolist()
            print(*(f'{c:.4g}' if isinstance(c, float) else c for c in rows[-1]), flush=True)
    lines = ['| bridge | speed (m/s) | largest (cm) | at x (m) | from 10 m (cm) | '
             'ratio to 1 m/s | growth along (cm) |', '|---|---|---|---|---|---|---|']
    lines += [f'| {n} | {v} | {a * 100:.1f} | {x:.1f} | {b * 100:.1f} | {r:.2f} | '
              f'{g * 100:+.1f} |' for n, v, a, x, b, r, g in rows]
    (OUT / 'tables.md').write_text('\n'.join(lines) + '\n')
    (OUT / 'profiles.json').write_text(json.dumps(prof))
    print('\n'.join(lines))


if __name__ == '__main__':
    main()
