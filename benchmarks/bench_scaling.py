"""Cost per step of the fast O(N) engine vs the dense reference, N = 15 .. 3000.

Two scenarios, all forces on (nonlinear buoyancy, added mass, damping, hinge stops):
``50t``: a 50 t point moving mass at 10 m/s, as bench_step.py; ``stops``: a 135 t
load on hinges with 0.002 rad play, parked mid-bridge, where many hinges are at
their stops at once; ``all``: every hinge at a stop in every step (the state is reset
before each step to a zigzag at +-alpha0 with hinge rates pushing into the stops, so
the QP's active set is all N - 1 hinges). Prints microseconds per 1 ms
step, the real-time factor, the reference's cost as a ratio (where affordable) and
the scaling exponent between N = 100 and 3000, all measured in this one run.
The kernels are compiled (or loaded from numba's cache) before timing.

Usage: python benchmarks/bench_scaling.py [--quick]
"""

import argparse
import platform
import time

import numpy as np

from floating_bridge_twin.core.engines import fast as fast_step, warm
from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state

SIZES = (15, 100, 300, 1000, 3000)
# reference steps per timing block, where affordable (its all-stops QP falls back to a
# dense primal active-set method: ~1 s per step at N = 300, ~18 s at N = 1000)
REF_STEPS = {'50t': {15: 400, 100: 100, 300: 20, 1000: 4},
             'stops': {15: 400, 100: 100, 300: 20, 1000: 4},
             'all': {15: 200, 100: 10}}


def scenario(name: str, N: int, engine: str):
    if name == '50t':
        m = BridgeModel(pontoons=N, engine=engine)
        s = equilibrium_state(m, vehicle_x=min(40.0, 0.4 * m.bridge_length), vehicle_speed=10.0)
    elif name == 'stops':
        m = BridgeModel(pontoons=N, engine=engine, vehicle_mass=135000.0, hinge_play=0.002)
        s = equilibrium_state(m, vehicle_x=0.45 * m.bridge_length, vehicle_speed=0.0)
    else:
        m = BridgeModel(pontoons=N, engine=engine)
        s = equilibrium_state(m, vehicle_x=0.45 * m.bridge_length, vehicle_speed=10.0)
        sign = np.where(np.arange(N - 1) % 2 == 0, 1.0, -1.0)
        s.q[2:] = m.hinge_play * sign
        s.dq[2:] = 0.5 * sign
        s.stop_side = sign.astype(np.int8)
    return m, s


class Reset:
    """Puts the 'all' scenario's state back before every step (a few attribute writes)."""

    def __init__(self, s):
        self.base = s.copy()

    def __call__(self, s):
        b = self.base
        s.q, s.dq, s.stop_side = b.q, b.dq, b.stop_side


def time_steps(m, s, steps: int, warm: int, reset=None, blocks: int = 5) -> tuple[float, int]:
    for _ in range(warm):
        if reset:
            reset(s)
        step(m, s)
    best = np.inf
    stops = 0
    for _ in range(blocks):                  # best of 5 blocks: other jobs share the cores
        t0 = time.perf_counter()
        if reset:
            for _ in range(steps):
                reset(s)
                step(m, s)
        else:
            for _ in range(steps):
                step(m, s)
        best = min(best, (time.perf_counter() - t0) / steps)
        stops = max(stops, int(np.count_nonzero(s.stop_side)))
    return best, stops


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--quick', action='store_true', help='fewer steps (a smoke run)')
    args = ap.parse_args()
    f = 0.1 if args.quick else 1.0
    print(f'machine: {platform.machine()} {platform.processor() or ""} python '
          f'{platform.python_version()} numpy {np.__version__}')
    t0 = time.perf_counter()
    warm.warm_up()
    print(f'numba warm-up (compile or cache load): {time.perf_counter() - t0:.2f} s')
    for name in ('50t', 'stops', 'all'):
        print(f'\nscenario {name}')
        print('| N | fast us/step | real-time factor | hinges at stops | QP sweeps/step '
              '| reference us/step | reference / fast |')
        print('|---|---|---|---|---|---|---|')
        fast = {}
        for N in SIZES:
            m, s = scenario(name, N, 'fast')
            steps = max(int(f * 400_000 / N), 20)
            reset = Reset(s) if name == 'all' else None
            sw0 = fast_step.QP_SWEEPS.sum()
            sec, stops = time_steps(m, s, steps, warm=max(steps // 4, 200), reset=reset)
            sweeps = (fast_step.QP_SWEEPS.sum() - sw0) / (5 * steps + max(steps // 4, 200))
            fast[N] = sec
            ref = ''
            ratio = ''
            if N in REF_STEPS[name]:
                mr, sr = scenario(name, N, 'reference')
                k = max(int(REF_STEPS[name][N] * f), 2)
                rsec, _ = time_steps(mr, sr, k, warm=min(k, 50), blocks=3,
                                     reset=Reset(sr) if name == 'all' else None)
                ref = f'{rsec * 1e6:.0f}'
                ratio = f'{rsec / sec:.0f}x'
            print(f'| {N} | {sec * 1e6:.1f} | {1e-3 / sec:.0f} | {stops} | {sweeps:.1f} | {ref} '
                  f'| {ratio} |',
                  flush=True)
        e = np.log(fast[3000] / fast[100]) / np.log(3000 / 100)
        e2 = np.log(fast[3000] / fast[1000]) / np.log(3)
        print(f'scaling exponent N = 100..3000: {e:.2f} (1000..3000: {e2:.2f})')


if __name__ == '__main__':
    main()
