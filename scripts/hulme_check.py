"""Capytaine on a floating hemisphere against Hulme (1982), Table 1 (heave), at 3 meshes.

Prints, per mesh (panels of the wetted half-sphere) and K R, Capytaine's mu and lambda
(Hulme's scaling, see floating_bridge_twin.analysis.bem.hemisphere) and the relative
error in %. The rows are those of the table with K R <= 1.5: without a lid, the
hemisphere's first irregular frequency (near K R = 2.5) already spoils lambda at
K R = 2 (-4 % at 900 panels). Usage: python scripts/hulme_check.py [--fine]
"""

import argparse
import time

import numpy as np

from floating_bridge_twin.analysis.bem.hemisphere import HULME_HEAVE, hemisphere_heave


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--fine', action='store_true', help='add the 40 x 80 mesh (1600 panels)')
    args = p.parse_args()
    rows = HULME_HEAVE[HULME_HEAVE[:, 0] <= 1.5]
    meshes = [(12, 24), (20, 40), (30, 60)] + ([(40, 80)] if args.fine else [])
    for res in meshes:
        t0 = time.perf_counter()
        mu, lam, n = hemisphere_heave(rows[:, 0], resolution=res)
        dt = time.perf_counter() - t0
        e_mu = 100 * (mu / rows[:, 1] - 1)
        e_lam = 100 * (lam / rows[:, 2] - 1)
        print(f'mesh {res}: {n} panels, {dt:.1f} s; max |error| mu {np.abs(e_mu).max():.2f} %, '
              f'lambda {np.abs(e_lam).max():.2f} %')
        for kr, m, em, l, el in zip(rows[:, 0], mu, e_mu, lam, e_lam):
            print(f'  KR {kr:5.2f}  mu {m:.4f} ({em:+.2f} %)  lambda {l:.4f} ({el:+.2f} %)')


if __name__ == '__main__':
    main()
