"""A sweep of 64 crossings on the local back-end against a 2-worker Dask LocalCluster.

The reference bridge (15 pontoons, dt 1 ms, fast engine), 8 speeds (3 to 15 m/s) x
8 masses (20 to 135 t), each point a full crossing plus 0.5 s (``analysis.sweep``).
Measured within this one run, in this order:

- with ``--serial``: the 64 crossings in this process (the work itself, a baseline);
- ``local``: ``sweep(workers=2)``, two forked processes (pool start and warm-up included);
- ``dask``: the start of a ``distributed.LocalCluster`` of two worker processes, then
  the same sweep on it (the workers' warm-up included: the first sweep of a cluster),
  then a second sweep on the warm cluster.

Prints the wall times, the ratios dask / local, and whether every back-end gave the
same rows bit for bit (``wall_time_s`` aside).

Usage: python benchmarks/bench_sweep_backends.py [--workers 2] [--serial] [--quick]
"""

import argparse
import os
import platform
import time

import numpy as np

from floating_bridge_twin.analysis.backends import LocalBackend, make_backend
from floating_bridge_twin.analysis.sweep import sweep
from floating_bridge_twin.core.model import BridgeModel

REF = 'msg_config/reference_50t_coefficients.yaml'
SPEEDS = [float(v) for v in np.linspace(3.0, 15.0, 8)]
MASSES = [float(m) for m in np.linspace(20000.0, 135000.0, 8)]


def physics(rows):
    return [{k: v for k, v in r.items() if k != 'wall_time_s'} for r in rows]


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--workers', type=int, default=2)
    ap.add_argument('--quick', action='store_true', help='a 3-pontoon bridge at dt 10 ms '
                    '(checks the script, measures nothing)')
    ap.add_argument('--serial', action='store_true', help='also time the crossings in '
                    'this process, one after the other')
    a = ap.parse_args()
    n = a.workers
    load = os.getloadavg()
    print(f'machine: {platform.machine()} {platform.processor() or ""}, {os.cpu_count()} cores, '
          f'python {platform.python_version()} numpy {np.__version__}, '
          f'load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}')
    m = BridgeModel.from_yaml(REF)
    if a.quick:
        m = m.replace(pontoons=3, dt=0.01)
    node = min(6, m.pontoons)
    grid = dict(node=node, progress=False)
    t_serial, serial = (timed(lambda: LocalBackend(1).map(
        _point, [(m, v, mm, node) for mm in MASSES for v in SPEEDS])) if a.serial else (None, None))
    t_local, local = timed(lambda: sweep(m, SPEEDS, MASSES, workers=n, **grid))
    t_start, backend = timed(lambda: make_backend('dask', workers=n))
    with backend:
        t_dask1, dask1 = timed(lambda: sweep(m, SPEEDS, MASSES, backend=backend, **grid))
        t_dask2, dask2 = timed(lambda: sweep(m, SPEEDS, MASSES, backend=backend, **grid))
    same = physics(local) == physics(dask1) == physics(dask2)
    same_serial = serial is not None and physics(serial) == physics(local)
    steps = sum(round(r['duration_s'] / m.dt) for r in local)
    print(f'{len(local)} crossings, {steps} steps in all, {n} workers')
    if serial is not None:
        print(f'serial (this process)         {t_serial:7.2f} s')
    print(f'local  (sweep, {n} processes)  {t_local:7.2f} s' + (
        '' if serial is None else f'   speed-up vs serial {t_serial / t_local:.2f}'))
    print(f'dask   cluster start          {t_start:7.2f} s')
    print(f'dask   first sweep (warm-up)  {t_dask1:7.2f} s   / local {t_dask1 / t_local:.2f}')
    print(f'dask   second sweep           {t_dask2:7.2f} s   / local {t_dask2 / t_local:.2f}')
    print(f'dask   start + first sweep    {t_start + t_dask1:7.2f} s   / local '
          f'{(t_start + t_dask1) / t_local:.2f}')
    print(f'same rows bit for bit: local = dask {same}' +
          ('' if serial is None else f'; serial = local {same_serial}'))
    load = os.getloadavg()
    print(f'load average at the end {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}')


def _point(task):
    """One crossing in this process, as the sweep runs it (serial baseline)."""
    from floating_bridge_twin.analysis.sweep import crossing_duration, run_point
    model, v, mass, node = task
    return run_point(model, v, mass, node, crossing_duration(model, v))


if __name__ == '__main__':
    main()
