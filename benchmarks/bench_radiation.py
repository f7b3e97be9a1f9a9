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

Then the parts of one bem step at N = 15, each timed alone (:func:`profile_bem_kernel`),
and the error of the coupling range R on the database's own bridge
(:func:`truncation_table`).

Usage: python benchmarks/bench_radiation.py [--db PATH] [--range R] [--long-range R] [--quick]
       [--no-extras]
"""

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from floating_bridge_twin.core import radiation as rd
from floating_bridge_twin.core.engines import fast, warm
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


def truncation_table(db, ranges):
    """Error of the coupling range R on the database's own bridge (N0 pontoons): the
    realisation with every block beyond distance R dropped against the full one and against
    the database, B(w) at the database's frequencies (of max |B|), and A_inf's dropped part
    (of max |A_inf|); the least eigenvalue of the truncated A_inf (must stay > 0)."""
    full = rd.build_radiation(db, db.n_pontoons)
    N0, R0 = full.n_pontoons, full.coupling_range
    B_full = rd.realised_frequency_response(full.poles, full.dense_residues(), db.omega)[1]
    Bmax = np.abs(db.radiation_damping).max()
    dist = np.abs(np.subtract.outer(np.arange(2 * N0) // 2, np.arange(2 * N0) // 2))
    print('R | B error vs full realisation | B error vs database | A_inf dropped | '
          'least eig A_inf kg')
    for R in ranges:
        blocks = full.blocks.copy()
        blocks[:, :R0 - R] = 0.0
        blocks[:, R0 + R + 1:] = 0.0
        tr = rd.Radiation(N0, R0, full.poles, blocks, full.A_inf, full.fit_error)
        B = rd.realised_frequency_response(tr.poles, tr.dense_residues(), db.omega)[1]
        A = np.where(dist <= R, db.added_mass_inf, 0.0)
        print(f'{R} | {np.abs(B - B_full).max() / Bmax:.4f} | '
              f'{np.abs(B - db.radiation_damping).max() / Bmax:.4f} | '
              f'{np.abs(A - db.added_mass_inf).max() / np.abs(db.added_mass_inf).max():.4f} | '
              f'{np.linalg.eigvalsh(A)[0]:.4g}')


def profile_bem_kernel(dbp, N, reps):
    """The parts of one :func:`fast_bem.bem_kernel` step at N pontoons, each timed alone
    (us per call, the compiled functions called from Python with the step's own inputs;
    a call costs ~1 us of dispatch, so the parts add up to a little more than the step)."""
    from floating_bridge_twin.core.engines import fast_dense
    from floating_bridge_twin.core.engines.fast_loads import loads
    from floating_bridge_twin.core.vehicle import vehicle_table
    m = BridgeModel(pontoons=N, hydro_model='bem', hydro_database=str(dbp), vehicle_footprint=9.0)
    s = equilibrium_state(m, vehicle_x=min(40.0, 0.4 * m.bridge_length), vehicle_speed=10.0)
    for _ in range(50):
        fast.step(m, s)
    rng = np.random.default_rng(1)
    s.q[2:] = rng.uniform(-1, 1, N - 1) * m.hinge_play      # hinges at their stops: the QP runs
    par = fast.params(m)
    rad = m.radiation
    dt = m.dt
    n, mm = N + 1, 2 * N
    th, om, nx, nz = np.empty(N), np.empty(N), np.empty(n), np.empty(n)
    vnx, vnz, anx, anz = (np.empty(n) for _ in range(4))
    Il, S, tau, imp = np.empty((n, 6)), np.empty((n, 3)), np.empty(n), np.empty(n)
    veh = vehicle_table(m, s)
    w3a, w3b = np.empty((N, 3)), np.empty((N, 3))
    parts = {}
    parts['loads (O(N) forces, link inertias)'] = per_call(lambda: loads(
        par, s.q, s.dq, veh, dt, True, th, om, nx, nz, Il, S, tau, imp, vnx, vnz, anx, anz,
        w3a, w3b), reps)
    Mq = np.empty((n, n))
    parts['dense_mass'] = per_call(lambda: fast_bem.dense_mass(Il, S, Mq), reps)
    G, gd = np.empty((mm, n)), np.empty(mm)
    zeta = m.draft - m.hinge_height
    parts['dof_jacobian'] = per_call(lambda: fast_bem.dof_jacobian(par, zeta, th, om, nx, nz, anz,
                                                                   G, gd), reps)
    e, g, h, D0, band = rad.discrete(dt)
    W, row = fast_bem.band_weights(rad, dt)
    z = (rng.standard_normal((mm, rad.n_states)) + 1j * rng.standard_normal((mm, rad.n_states)))
    zf, F, z_out = fast_bem.state_floats(z), np.empty(mm), np.empty_like(z)
    parts['memory_force'] = per_call(lambda: fast_bem.memory_force(W, row, rad.coupling_range,
                                                                   zf, F), reps)
    u = G @ s.dq
    parts['advance (radiation state)'] = per_call(lambda: fast_bem.advance(z, e, g, u, z_out), reps)
    A_eff = rad.A_inf + D0
    parts['G^T A_eff G (numpy)'] = per_call(lambda: G.T @ (A_eff @ G), reps)
    Mq = Mq + G.T @ (A_eff @ G)
    L = np.empty((n, n))
    parts['cholesky'] = per_call(lambda: fast_dense.cholesky(Mq, L), reps)
    vf = s.dq + 0.5
    out = np.empty(n), np.empty(N - 1, np.int8), np.empty(N - 1)
    warm = np.zeros(N - 1, np.int8)
    parts['project_dense (hinges at stops)'] = per_call(lambda: fast_dense.project_dense(
        L, vf, s.q[2:], m.hinge_play, dt, warm, 1e-12, out[0], out[1], out[2]), reps)
    parts['whole fast.step (bem), stepping on'] = per_call(lambda: fast.step(m, s), reps)
    print(f'profile of the bem step at N = {N} (us per call):')
    for k, v in parts.items():
        print(f'  {k} | {v:.1f}')


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument('--db', default=None)
    ap.add_argument('--range', type=int, default=None)
    ap.add_argument('--long-range', type=int, default=None,
                    help='coupling range of the bridges longer than the database (default --range)')
    ap.add_argument('--quick', action='store_true')
    ap.add_argument('--no-extras', action='store_true',
                    help='skip the profile of the bem step and the coupling-range table')
    a = ap.parse_args(argv)
    tmp = tempfile.mkdtemp()
    if a.db:
        dbp = Path(a.db)
    elif SHIPPED.exists():
        dbp = SHIPPED
    else:
        dbp = Path(tmp) / 'known15.npz'
        np.savez(dbp, **rd.known_system_database(15))
    warm.warm_up()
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
        if N > db.n_pontoons and a.long_range is not None:
            R = a.long_range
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
                            coupling_range=R)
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
    if not a.no_extras:
        profile_bem_kernel(dbp, 15, reps)
        truncation_table(db, [1, 2, 3, 4, 6, 8, 10, 12, db.n_pontoons - 1])


if __name__ == '__main__':
    main()
