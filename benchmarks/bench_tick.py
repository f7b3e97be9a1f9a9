"""Where a tick of the twin goes, without ROS: the Python around the core step, per part.

Runs :class:`~floating_bridge_twin.runtime.twin.Twin` (the node's runtime, no rclpy) on
the wall clock at 100 Hz for ``--ticks`` ticks (10 core steps of 1 ms per tick; the
clock is advanced one period per tick, the ticks run back to back), with a 50 t
vehicle at 10 m/s whose speed, position and mass come every 10 ticks (as
``bench_node.py`` feeds the node), the advice in its child process (``--inline``:
time-sliced in the tick), optionally a convoy (``--convoy K``: K vehicles 30.5 m apart
on ``vehicles``). Each part is timed by a wrapper in CPU time of this thread
(time.thread_time, ~0.5 us per call: on a loaded machine wall time counts the other
processes' slices) and printed as the mean per tick (per step for the step loop's parts), after the first
``--skip`` ticks (the first-step compile and the advice worker's start are not in it);
the node's message conversions (``ros/convert.py``) are timed on the same outputs.

Usage: python benchmarks/bench_tick.py [--pontoons 15] [--ticks 1500] [--skip 100]
       [--inline] [--convoy K]
"""

import argparse
import os
import sys
import time
from collections import defaultdict

import numpy as np

from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.io.contract import TOPIC_MASS, TOPIC_POSITION, TOPIC_SPEED
from floating_bridge_twin.runtime import twin as twin_mod
from floating_bridge_twin.runtime.twin import Twin

T = defaultdict(float)      # part -> total s (after the skipped ticks)
C = defaultdict(int)        # part -> calls
ON = [False]


def timed(name, fn):
    def wrapper(*a, **k):
        if not ON[0]:
            return fn(*a, **k)
        t0 = time.thread_time()
        try:
            return fn(*a, **k)
        finally:
            T[name] += time.thread_time() - t0
            C[name] += 1
    return wrapper


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--pontoons', type=int, default=15)
    ap.add_argument('--ticks', type=int, default=1500)
    ap.add_argument('--skip', type=int, default=100)
    ap.add_argument('--inline', action='store_true')
    ap.add_argument('--convoy', type=int, default=0)
    args = ap.parse_args()
    model = BridgeModel(pontoons=args.pontoons, engine='fast', vehicle_speed=10.0)
    params = dict(rate_hz=100.0, markers_hz=10.0, vehicle_mass=50_000.0,
                  warn_accumulation_m=0.05, error_accumulation_m=0.15, lookahead_m=30.0,
                  stale_after_s=1.0)
    twin_mod.step = timed('core step (engines.step)', twin_mod.step)
    rt = Twin(model, params, log=lambda lvl, txt: None)
    rt.start(advice_process=not args.inline)
    for obj, names in ((rt.tracker, ['estimate']), (rt.impacts, ['before', 'after']),
                       (rt.detector, ['update']), (rt.advisor, ['advised_speed']),
                       (rt, ['_outputs', '_classify', '_build_static', '_apply_convoy',
                             'health'])):
        for n in names:
            setattr(obj, n, timed(f'{type(obj).__name__}.{n}', getattr(obj, n)))
    from floating_bridge_twin.ros import convert as rc
    conv = {'pontoon_poses_cdr': lambda o, now: rc.pontoon_poses_cdr(model, o.q, now, o.kin),
            'displacements_cdr': lambda o, now: rc.displacements_cdr(model, o.q),
            'markers_cdr': lambda o, now: rc.markers_cdr(model, o.q, o.vehicle_x_m,
                                                         o.has_vehicle, now,
                                                         o.assessment.level, o.kin),
            'wave_warning_msg': lambda o, now: rc.wave_warning_msg(
                o.assessment, now, advised_speed_m_s=None, extra=o.warning.extra)}
    period_ns = 10_000_000
    now = 1_000_000_000
    ticks = []
    t_run = 0.0
    for i in range(args.ticks):
        if i == args.skip:
            ON[0] = True
            steps0, step_s0 = rt.state.steps, rt.stats._step_us_sum
            t_run = time.perf_counter()
        t_s = (now - 1_000_000_000) * 1e-9
        if i % 10 == 0:
            x = 10.0 * t_s - 5.0
            rt.on_input(TOPIC_SPEED, now, 10.0, now)
            rt.on_input(TOPIC_POSITION, now, x, now)
            rt.on_input(TOPIC_MASS, now, 50_000.0, now)
            if args.convoy:
                rows = [[k, x - 30.5 * (k + 1), 10.0, 50_000.0] for k in range(args.convoy)]
                rt.on_vehicles(now, np.ravel(rows))
        t0 = time.thread_time()
        res = rt.tick(now)
        if res is not None and res.outputs is not None:
            o = res.outputs
            for name, fn in conv.items():
                if name == 'markers_cdr' and not o.markers:
                    continue
                if name == 'wave_warning_msg' and o.warning is None:
                    continue
                timed(name, fn)(o, now)
            rt.end_tick(res, now)
        if ON[0]:
            ticks.append(time.thread_time() - t0)
        now += period_ns
    t_run = time.perf_counter() - t_run
    n = len(ticks)
    steps = rt.state.steps - steps0
    loop_us = (rt.stats._step_us_sum - step_s0) / max(steps, 1)
    rt.close()
    print(f'N = {args.pontoons}, {n} ticks after {args.skip} skipped, {steps} steps, '
          f'advice {"inline" if args.inline else "process"}, convoy {args.convoy}, '
          f'load average {os.getloadavg()[0]:.2f}, python {sys.version.split()[0]}')
    tk = np.array(ticks) * 1e6
    print(f'tick CPU (twin + conversions) mean {tk.mean():.0f} us, p50 {np.median(tk):.0f}, '
          f'p99 {np.percentile(tk, 99):.0f}, max {tk.max():.0f}; wall {t_run:.2f} s')
    print(f'step loop per step, wall (TickStats, the "core us/step" of diagnostics): '
          f'{loop_us:.1f} us')
    print('| part | calls | us per call | us per tick |')
    print('|---|---|---|---|')
    for name in sorted(T, key=lambda k: -T[k]):
        print(f'| {name} | {C[name]} | {T[name] / C[name] * 1e6:.1f} | '
              f'{T[name] / n * 1e6:.1f} |')


if __name__ == '__main__':
    main()
