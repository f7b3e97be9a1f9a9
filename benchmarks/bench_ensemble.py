"""Ensemble stepping (issue 15, item 2): member-steps per second against M, one core.

The reference bridge (N = 15 pontoons, 50 t moving mass), every member a state from the
same 1 s crossing perturbed slightly (so the hinge stops engage as in a real crossing),
members with per-member parameters (mass, play, damping, added mass scattered by a few
per cent, as an estimator's ensemble). Measured within this one run, best of --repeat:

- the bare compiled ``step_kernel`` (the Python call into it included; vehicle table
  built once);
- a single ``fast.step`` (the engine's Python wrapper: checks, table, commit);
- ``step_ensemble`` at M = 1, 4, 16, 64, 256: wall time per call / M = cost per
  member-step, and member-steps per second.

Usage: python benchmarks/bench_ensemble.py [--repeat K] [--steps S] [--members 1,4,...]
"""

import argparse
import os
import platform
import time

import numpy as np

from floating_bridge_twin.analysis.simulate import simulate
from floating_bridge_twin.core.engines import fast, warm
from floating_bridge_twin.core.engines.ensemble import (EnsembleState, member_params,
                                                        step_ensemble)
from floating_bridge_twin.core.engines.fast_step_kernel import step_kernel
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.vehicle import vehicle_table

REF = 'msg_config/reference_50t_coefficients.yaml'   # the ensemble kernel: coefficient water


def best(fn, repeat):
    """(best wall s, best CPU s of this process) over ``repeat`` runs of fn: on a loaded
    machine the CPU time is the cost on one core, the wall time includes waiting."""
    wall, cpu = [], []
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        cpu.append(time.process_time() - c0)
        wall.append(time.perf_counter() - t0)
    return min(wall), min(cpu)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--repeat', type=int, default=5)
    ap.add_argument('--steps', type=int, default=200, help='steps per timed run')
    ap.add_argument('--members', default='1,4,16,64,256')
    a = ap.parse_args()
    print(f'machine: {platform.machine()} {platform.processor() or ""} '
          f'python {platform.python_version()} numpy {np.__version__}; load average '
          f'{os.getloadavg()[0]:.2f}')
    warm.warm_up()
    m = BridgeModel.from_yaml(REF)
    st = simulate(m, speed_m_s=15.0, duration_s=1.0, keep_history=False).final_state
    S = a.steps

    par1 = fast.params(m)
    veh = vehicle_table(m, st)
    n, h = m.n_coordinates, m.pontoons - 1

    def bare():
        q, dq, warm = st.q.copy(), st.dq.copy(), st.stop_side.copy()
        qo, dqo, so, io = np.empty(n), np.empty(n), np.empty(h, np.int8), np.empty(h)
        for _ in range(S):
            step_kernel(par1, q, dq, warm, veh, m.dt, qo, dqo, so, io, fast.QP_SWEEPS)
            q, qo = qo, q
            dq, dqo = dqo, dq
            warm, so = so, warm

    def single():
        s = st.copy()
        for _ in range(S):
            fast.step(m, s)
    w_bare, c_bare = (x / S * 1e6 for x in best(bare, a.repeat))
    w_single, c_single = (x / S * 1e6 for x in best(single, a.repeat))
    print(f'N = {m.pontoons}, {S} steps per run, best of {a.repeat}; us are CPU us of this '
          f'process (wall us in brackets)')
    print(f'bare step_kernel : {c_bare:7.2f} us per step ({w_bare:.2f})')
    print(f'single fast.step : {c_single:7.2f} us per step ({w_single:.2f}), '
          f'{c_single / c_bare:.2f}x the bare kernel')
    rng = np.random.default_rng(1)
    print(f'{"M":>5}  {"us / member-step":>17}  {"(wall)":>8}  {"member-steps/s":>15}  '
          f'{"x bare":>7}  {"x fast.step":>11}')
    for M in [int(x) for x in a.members.split(',')]:
        states = []
        for _ in range(M):
            s = st.copy()
            s.q = s.q + 1e-4 * rng.standard_normal(n)
            s.vehicle_x += rng.uniform(-2.0, 2.0)
            states.append(s)
        par = member_params(m, M, pontoon_mass_scale=rng.uniform(0.97, 1.03, M),
                            hinge_play_m=m.hinge_play * rng.uniform(0.9, 1.1, M),
                            damping_scale=rng.uniform(0.9, 1.1, M),
                            added_mass_scale=rng.uniform(0.9, 1.1, M))
        ens0 = EnsembleState.from_states(states, m)

        def run():
            ens = ens0.copy()
            for _ in range(S):
                step_ensemble(m, ens, par=par)
        w, us = (x / (S * M) * 1e6 for x in best(run, a.repeat))
        print(f'{M:>5}  {us:17.2f}  {w:8.2f}  {1e6 / us:15.0f}  {us / c_bare:7.2f}  '
              f'{us / c_single:11.2f}')


if __name__ == '__main__':
    main()
