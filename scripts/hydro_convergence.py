"""Mesh convergence of the bridge hull's BEM database (reference bridge, deep water).

For each target panel edge (m) and frequency (rad/s), solves the 2N radiation problems
of msg_config/reference_50t.yaml's hull and prints, for the middle pontoon k = N // 2:
the heave added mass A(h_k, h_k) (kg), the nearest-neighbour coupling A(h_k, h_k+1)
(kg), the heave damping B(h_k, h_k) (N s/m) and the pitch added inertia A(p_k, p_k)
(kg m^2), with the seconds per frequency; then the change of each from one mesh to the
next finer, in %. Usage: python scripts/hydro_convergence.py [--panels 1.0,0.7,0.5]
[--omega 1.0,2.5,4.0]
"""

import argparse
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.analysis.bem.generate import GRAVITY_M_S2, hull_spec
from floating_bridge_twin.analysis.bem.solve import solve_hull
from floating_bridge_twin.core.model import BridgeModel

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--panels', default='1.0,0.7,0.5', help='panel edges, m, comma-separated')
    p.add_argument('--omega', default='1.0,2.5,4.0', help='frequencies, rad/s, comma-separated')
    p.add_argument('--config', default=str(ROOT / 'msg_config' / 'reference_50t.yaml'))
    args = p.parse_args()
    model = BridgeModel.from_yaml(args.config)
    omega = np.array([float(v) for v in args.omega.split(',')])
    k = model.pontoons // 2
    h, h1, pk = 2 * k, 2 * k + 2, 2 * k + 1
    rows = {}
    for size in (float(v) for v in args.panels.split(',')):
        spec = hull_spec(model, size)
        t0 = time.perf_counter()
        raw = solve_hull(spec, omega, rho=model.water_density, g=GRAVITY_M_S2,
                         infinite_frequency=False)
        dt = (time.perf_counter() - t0) / omega.size
        a, b = raw.added_mass, raw.radiation_damping
        q = np.stack([a[:, h, h], 0.5 * (a[:, h, h1] + a[:, h1, h]), b[:, h, h], a[:, pk, pk]], 1)
        rows[size] = q
        print(f'panel {size} m: {raw.n_panels} panels, {dt:.1f} s per frequency')
        for w, (ahh, ann, bhh, app) in zip(omega, q):
            print(f'  omega {w:4.2f}: A_hh {ahh:11.4g} kg  A_h,h+1 {ann:11.4g} kg  '
                  f'B_hh {bhh:11.4g} N s/m  A_pp {app:11.4g} kg m^2')
    sizes = list(rows)
    for s0, s1 in zip(sizes, sizes[1:]):
        ch = 100 * (rows[s1] / rows[s0] - 1)
        print(f'change {s0} -> {s1} m (%): ' + '; '.join(
            f'omega {w:.2f}: A_hh {c[0]:+.2f}, A_h,h+1 {c[1]:+.2f}, B_hh {c[2]:+.2f}, '
            f'A_pp {c[3]:+.2f}' for w, c in zip(omega, ch)))


if __name__ == '__main__':
    main()
