"""Cost of the radiation memory force (hydro.model: bem) per 1 ms step, N = 15, 100, 1000.

For each N, all measured in this one run (ratios are what matter on a shared machine):

- ``coef``: the coefficient model's fast step (50 t moving mass at 10 m/s), us;
- ``mem``: the memory force of the kept path (state space): the explicit step-mean force
  from the banded pontoon blocks (:func:`fast_bem.memory_force`) and the state update
  (:func:`fast_bem.advance`), us, and its ratio to ``coef``;
- ``conv``: the direct convolution it replaces (:func:`radiation.convolve`, the kernel's
  25 s at 1 ms: 25 000 lags), us, at N = 15 only (its cost grows as N R and the history);
- ``bem``: the whole fast-engine step under bem (dense-mass path), us, and its ratio.

The database is ``--db`` (default: the shipped reference one if present, else a
15-pontoon known system); N = 100 and 1000 extend it along the chain with the coupling
range ``--range`` (default: all 14 distances of a 15-pontoon database).

Usage: python benchmarks/bench_radiation.py [--db PATH] [--range R] [--quick]
"""

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast
from floating_bridge_twin.core.engines import fast_bem
from floating_bridge_twin.core.hydro_db import load_database
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / 'msg_config' / 'hydro' / 'reference_deep.npz'


def per_call(fn, reps):
    fn()
    t0 = time.perf_counter()
    for _ in range(reps):
        fn()
    return (time.perf_counter() - t0) / reps * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--db', default=None)
    ap.add_argument('--range', type=int, default=None)
    ap.add_argument('--quick', action='store_true')
    a = ap.parse_args(argv)
    tmp = tempfile.mkdtemp()
    if a.db:
        dbp = Path(a.db)
    elif SHIPPED.exists():
        dbp = SHIPPED
    else:
        dbp = Path(tmp) / 'known15.npz'
        np.savez(dbp, **rd.known_system_database(15))
    fast.warm_up()
    db = load_database(dbp)
    dt = 1e-3
    print(f'database {dbp.name}: {db.n_pontoons} pontoons; machine {platform.machine()}, '
          f'{os.cpu_count()} cores, {platform.processor() or "?"}, Python '
          f'{platform.python_version()}, numpy {np.__version__}')
    print('N | R | states r | coef step us | memory force us | mem/coef | bem step us | '
          'bem/coef | convolution us')
    reps = 200 if a.quick else 1000
    for N in (15, 100, 1000):
        coef = BridgeModel(pontoons=N)
        s = equilibrium_state(coef, vehicle_x=min(40.0, 0.4 * coef.bridge_length),
                              vehicle_speed=10.0)
        base = s.copy()

        def coef_step():
            fast.step(coef, s)

        t_coef = per_call(coef_step, reps)
        R = a.range if a.range is not None else db.n_pontoons - 1
        rad = rd.build_radiation(db, N, R)
        e, g, h, D0, band = rad.discrete(dt)
        rng = np.random.default_rng(0)
        z = (rng.standard_normal((2 * N, rad.n_states))
             + 1j * rng.standard_normal((2 * N, rad.n_states))) * 1e-3
        u = rng.standard_normal(2 * N) * 1e-2
        F = np.empty(2 * N)
        z_out = np.empty_like(z)
        W, row = fast_bem.band_weights(rad, dt)
        zf = fast_bem.state_floats(z)

        def mem():
            fast_bem.memory_force(W, row, R, zf, F)
            fast_bem.advance(z, e, g, u, z_out)

        t_mem = per_call(mem, reps * 5)
        t_bem = float('nan')
        if N <= 100:
            m = BridgeModel(pontoons=N, hydro_model='bem', hydro_database=str(dbp),
                            coupling_range=a.range)
            sb = equilibrium_state(m, vehicle_x=min(40.0, 0.4 * m.bridge_length),
                                   vehicle_speed=10.0)

            def bem_step():
                fast.step(m, sb)

            t_bem = per_call(bem_step, reps if N == 15 else reps // 5)
        t_conv = float('nan')
        if N == 15:
            tk = np.arange(0.0, 25.0 + dt / 2, dt)
            K = rd.retardation_kernels(db.omega, db.radiation_damping, tk[::50])
            Kf = np.stack([np.interp(tk, tk[::50], K[:, i, j]) for i in range(2 * N)
                           for j in range(2 * N)], axis=1).reshape(-1, 2 * N, 2 * N)
            W = rd.convolution_weights(Kf, dt)
            hist = rng.standard_normal((W.shape[0], 2 * N))
            t_conv = per_call(lambda: rd.convolve(W, hist, dt), 20)
        print(f'{N} | {R} | {rad.n_states} | {t_coef:.1f} | {t_mem:.1f} | {t_mem / t_coef:.3f} | '
              f'{t_bem:.1f} | {t_bem / t_coef:.2f} | {t_conv:.0f}')
        del base


if __name__ == '__main__':
    main()
