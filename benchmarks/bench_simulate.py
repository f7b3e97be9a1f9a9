"""End-to-end ``simulate`` against the bare kernel step, with MuJoCo in the same run
(issue 15, item 1), N = 15 and N = 1000.

The bridge of bench_mujoco.py (a 50 t moving force at 10 m/s, all other forces on:
nonlinear buoyancy, added mass, damping, hinge stops), the vehicle starting at
min(40 m, 0.4 L) on the deck. Per step, best of the blocks, the blocks interleaved
(each method once per round, so the machine's load hits them alike):

- ``kernel``: ``fast_step_kernel.step_kernel`` called from Python on preallocated
  arrays (the compiled step alone: no state, no vehicle update, no outputs);
- ``step()``: ``core.engines.step(model, state)`` in a Python loop (what bench_step
  and bench_scaling time: the kernel plus its Python wrapper and ``commit``);
- ``simulate``: ``analysis.simulate.simulate`` end to end (state set-up, the
  compiled crossing loop of ``core/engines/fast_crossing.py``: steps, node
  displacements, accumulation tracker, history; the summary), wall time / steps;
  with the history kept and without (``keep_history=False``, as sweeps run);
- ``simulate, Python loop``: the same with ``compiled=False`` (the loop before
  issue 15: step(), node_displacements, AccumulationTracker.update per step);
- MuJoCo (benchmarks/mujoco_model.py): ``mj_step`` alone, dense Jacobian, and
  ``mj_step`` plus the loads computed in numpy (the equivalent full model).

Usage: python benchmarks/bench_simulate.py [--quick]
"""

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mujoco_model import MujocoBridge  # noqa: E402

from floating_bridge_twin.analysis.simulate import simulate  # noqa: E402
from floating_bridge_twin.core.engines import fast, step, warm  # noqa: E402
from floating_bridge_twin.core.engines.fast_step_kernel import step_kernel  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.core.state import equilibrium_state  # noqa: E402
from floating_bridge_twin.core.vehicle import vehicle_table  # noqa: E402

#: N -> (simulated seconds per simulate block, steps per step()/kernel block, MuJoCo steps)
SIZES = {15: (4.0, 4000, 4000), 1000: (1.0, 1000, 10)}


def bridge(N: int) -> BridgeModel:
    return BridgeModel(pontoons=N, vehicle_model='moving_force', vehicle_speed=10.0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--quick', action='store_true', help='2 rounds, a tenth of the steps')
    args = ap.parse_args()
    f = 0.1 if args.quick else 1.0
    rounds = 2 if args.quick else 5
    print(f'machine: {platform.machine()} python {platform.python_version()} numpy '
          f'{np.__version__} mujoco {mujoco.__version__}; load average at start '
          f'{os.getloadavg()[0]:.2f}')
    warm.warm_up()
    rows = []
    for N, (sim_s, k_step, k_mj) in SIZES.items():
        m = bridge(N)
        x0 = min(40.0, 0.4 * m.bridge_length)
        sim_s = max(sim_s * f, 0.05)
        k_step = max(int(k_step * f), 20)
        k_mj = max(int(k_mj * f), 5)
        s = equilibrium_state(m, vehicle_x=x0)
        for _ in range(200):
            step(m, s)
        base = s.copy()
        # the bare kernel on preallocated arrays (ping-pong buffers)
        par = fast.params(m)
        veh = vehicle_table(m, s)
        n, h = m.n_coordinates, m.n_coordinates - 2
        bufs = [(base.q.copy(), base.dq.copy(), base.stop_side.copy(), np.empty(h)),
                (np.empty(n), np.empty(n), np.empty(h, dtype=np.int8), np.empty(h))]

        def kernel(k):
            a, b = bufs
            for _ in range(k):
                step_kernel(par, a[0], a[1], a[2], veh, m.dt, b[0], b[1], b[2], b[3],
                            fast.QP_SWEEPS)
                a, b = b, a

        def py_step(k):
            st = base.copy()
            for _ in range(k):
                step(m, st)

        def sim(keep_history, compiled=None):
            def run(_k):
                simulate(m, start_x_m=x0, duration_s=sim_s, keep_history=keep_history,
                         compiled=compiled)
            return run

        n_sim = int(round(sim_s / m.dt))
        mb = MujocoBridge(m, dense=True)
        mb.vehicle_mass, mb.vehicle_speed, mb.vehicle_x = m.vehicle_mass, 10.0, x0
        for _ in range(20):
            mb.step(m.dt)

        def mj_bare(k):
            for _ in range(k):
                mujoco.mj_step(mb.m, mb.d)

        def mj_full(k):
            for _ in range(k):
                mb.step(m.dt)

        methods = {'kernel': (kernel, k_step), 'step()': (py_step, k_step),
                   'simulate': (sim(True), n_sim), 'simulate, no history': (sim(False), n_sim),
                   'simulate, Python loop': (sim(True, False), n_sim),
                   'MuJoCo mj_step (dense)': (mj_bare, k_mj),
                   'MuJoCo mj_step + loads': (mj_full, k_mj)}
        best = {name: np.inf for name in methods}
        for _ in range(rounds):
            for name, (fn, k) in methods.items():
                t0 = time.perf_counter()
                fn(k)
                best[name] = min(best[name], (time.perf_counter() - t0) / k)
        rows.append((N, best))
        print(f'N = {N}: done (load average {os.getloadavg()[0]:.2f})', flush=True)
    print('| N | what | us/step | / kernel | / step() | / simulate |')
    print('|---|---|---|---|---|---|')
    for N, best in rows:
        kern, stp, sim_us = best['kernel'], best['step()'], best['simulate']
        for name, sec in best.items():
            print(f'| {N} | {name} | {sec * 1e6:.1f} | {sec / kern:.2f} | {sec / stp:.2f} | '
                  f'{sec / sim_us:.2f} |')
    print(f'load average at the end {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
