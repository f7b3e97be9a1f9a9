"""The twin's fast engine vs MuJoCo on the same bridge, N = 15, 100, 300, 1000.

Same chain, coordinates, masses, buoyancy and damping (benchmarks/mujoco_model.py);
the vehicle is a 50 t moving force at 10 m/s in both (MuJoCo has no moving mass
on a deck). Measured in this one run, best of 5 blocks each:

- ``twin``: ``core.engines.step`` with the fast engine (everything: forces, O(N)
  articulated-body solve, Moreau-Jean hinge QP);
- ``mj dense``: ``mj_step`` alone, dense Jacobian (``jacobian="dense"``), loads
  left as the last ones written (the engine's own cost);
- ``mj dense + loads``: the full equivalent model, ``mj_step`` plus the buoyancy,
  damping and vehicle loads computed with numpy and written to ``xfrc_applied``;
- ``mj sparse``: ``mj_step`` alone with the sparse Jacobian, for reference.

Before timing, a check run without added mass (where the MuJoCo model is the twin's
model exactly) prints the largest difference of node heights over 2 s.
Usage: python benchmarks/bench_mujoco.py [--quick]
"""

import argparse
import platform
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from mujoco_model import MujocoBridge  # noqa: E402

from floating_bridge_twin.core.engines import warm  # noqa: E402
from floating_bridge_twin.core.engines import step  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.core.state import equilibrium_state, node_displacements  # noqa: E402

SIZES = (15, 100, 300, 1000)


def bridge(N: int, **kw) -> BridgeModel:
    return BridgeModel(pontoons=N, vehicle_model='moving_force', vehicle_speed=10.0, **kw)


def best_of(fn, steps: int, blocks: int = 5) -> float:
    best = np.inf
    for _ in range(blocks):
        t0 = time.perf_counter()
        fn(steps)
        best = min(best, (time.perf_counter() - t0) / steps)
    return best


def check_same_model() -> float:
    """Max |node height difference| (m) twin vs MuJoCo over 2 s, no added mass, no stops."""
    m = bridge(15, added_mass_coefficient=0.0, hinge_play=None, buoyancy='linear')
    s = equilibrium_state(m, vehicle_x=0.0)
    s.q[0] += 0.1
    s.q[1] = 0.01
    mb = MujocoBridge(m)
    mb.d.qpos[:] = s.q
    mb.vehicle_mass, mb.vehicle_speed, mb.vehicle_x = m.vehicle_mass, 10.0, 0.0
    worst = 0.0
    for _ in range(2000):
        step(m, s)
        mb.step(m.dt)
        worst = max(worst, float(np.max(np.abs(node_displacements(m, s.q)
                                               - node_displacements(m, np.array(mb.d.qpos))))))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--quick', action='store_true')
    args = ap.parse_args()
    f = 0.1 if args.quick else 1.0
    print(f'machine: {platform.machine()} python {platform.python_version()} numpy '
          f'{np.__version__} mujoco {mujoco.__version__}')
    warm.warm_up()
    print(f'same-model check (no added mass, moving force, 2 s): max node height '
          f'difference twin - MuJoCo = {check_same_model():.2e} m')
    print('| N | twin us/step | mj dense us/step | mj dense + loads us/step | mj sparse us/step '
          '| dense / twin | dense + loads / twin |')
    print('|---|---|---|---|---|---|---|')
    for N in SIZES:
        m = bridge(N)
        x0 = min(40.0, 0.4 * m.bridge_length)
        s = equilibrium_state(m, vehicle_x=x0)
        steps = max(int(f * 200_000 / N), 20)
        for _ in range(200):
            step(m, s)

        def twin(k, m=m, s=s):
            for _ in range(k):
                step(m, s)

        t_twin = best_of(twin, steps)
        res = {}
        for dense in (True, False):
            mb = MujocoBridge(m, dense=dense)
            mb.vehicle_mass, mb.vehicle_speed, mb.vehicle_x = m.vehicle_mass, 10.0, x0
            for _ in range(200):
                mb.step(m.dt)
            mj_m, mj_d = mb.m, mb.d
            k_mj = max(int(steps * (0.1 if N >= 300 else 1.0)), 10)

            def bare(k, mj_m=mj_m, mj_d=mj_d):
                for _ in range(k):
                    mujoco.mj_step(mj_m, mj_d)

            res[dense, 'bare'] = best_of(bare, k_mj)
            if dense:
                def full(k, mb=mb):
                    for _ in range(k):
                        mb.step(m.dt)
                res[dense, 'full'] = best_of(full, k_mj)
        d, dl, sp = res[True, 'bare'], res[True, 'full'], res[False, 'bare']
        print(f'| {N} | {t_twin * 1e6:.1f} | {d * 1e6:.1f} | {dl * 1e6:.1f} | {sp * 1e6:.1f} '
              f'| {d / t_twin:.1f}x | {dl / t_twin:.1f}x |', flush=True)


if __name__ == '__main__':
    main()
