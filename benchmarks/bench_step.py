"""Microseconds per fixed step and real-time factor of the core, N = 15, 100, 1000.

A 50 t moving mass at 10 m/s on the bridge (hinges at their stops near it), all
forces included. Prints one table; ratios are taken within this single run.
Usage: python benchmarks/bench_step.py [--steps K]
"""

import argparse
import platform
import time

import numpy as np

from floating_bridge_twin.core.engines import step
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state


def bench(n_pontoons: int, steps: int) -> float:
    m = BridgeModel(pontoons=n_pontoons)
    s = equilibrium_state(m, vehicle_x=min(40.0, 0.4 * m.bridge_length), vehicle_speed=10.0)
    for _ in range(max(3, steps // 10)):      # warm up: hinges reach their stops
        step(m, s)
    t0 = time.perf_counter()
    for _ in range(steps):
        step(m, s)
    return (time.perf_counter() - t0) / steps


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--steps', type=int, default=2000)
    args = ap.parse_args()
    print(f'machine: {platform.machine()} {platform.processor() or ""} python {platform.python_version()} '
          f'numpy {np.__version__}')
    rows = []
    for N, k in ((15, args.steps), (100, max(args.steps // 10, 20)), (1000, max(args.steps // 200, 5))):
        sec = bench(N, k)
        rows.append((N, sec))
    base = rows[0][1]
    print('| N | us per 1 ms step | real-time factor | cost vs N=15 |')
    print('|---|---|---|---|')
    for N, sec in rows:
        print(f'| {N} | {sec * 1e6:.0f} | {1e-3 / sec:.2f} | {sec / base:.1f}x |')
    (n1, s1), (n2, s2) = rows[1], rows[2]
    print(f'scaling exponent N=100..1000: {np.log(s2 / s1) / np.log(n2 / n1):.2f}')


if __name__ == '__main__':
    main()
