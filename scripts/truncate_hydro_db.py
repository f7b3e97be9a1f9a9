#!/usr/bin/env python3
"""Cut a hydrodynamic database (the ``hydro`` command's .npz) to its frequencies <= W.

    .venv/bin/python scripts/truncate_hydro_db.py IN.npz OUT.npz --max-omega 4.0

Keeps ``omega``, ``added_mass`` and ``radiation_damping`` at omega <= W (rad/s) and every
other key as it is (``added_mass_inf`` included: in finite depth it is the Ogilvie value
of the full range), and appends ``truncated<=W rad/s`` to ``repair``. Why: on the 1.4 m
panels of the finite-depth databases (docs/hydro_database.md section 8) B above about
4 rad/s is the mesh's (deep water: B77 -69 % at 4 rad/s against the 0.7 m mesh, -95 % at
5 rad/s), and with it no passive state-space realisation exists (core/radiation.py
refuses it); cut at 4 rad/s, with the time domain's w^-2 tail above, it has one.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np


def truncate(src: Path, dst: Path, max_omega_rad_s: float) -> Path:
    """Write ``src`` cut to omega <= max_omega_rad_s (rad/s) as ``dst``; returns dst."""
    d = dict(np.load(src))
    keep = d['omega'] <= max_omega_rad_s + 1e-9
    if keep.sum() < 2:
        raise SystemExit(f'{src}: fewer than 2 frequencies <= {max_omega_rad_s} rad/s')
    for key in ('omega', 'added_mass', 'radiation_damping'):
        d[key] = d[key][keep]
    d['repair'] = np.array(f"{d['repair']}+truncated<={max_omega_rad_s:g}rad/s")
    np.savez_compressed(dst, **d)
    return Path(dst)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    ap.add_argument('src')
    ap.add_argument('dst')
    ap.add_argument('--max-omega', type=float, required=True, metavar='W')
    a = ap.parse_args(argv)
    truncate(Path(a.src), Path(a.dst), a.max_omega)
    return 0


if __name__ == '__main__':
    sys.exit(main())
