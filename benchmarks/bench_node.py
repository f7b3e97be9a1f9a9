"""The twin node live, fast vs reference engine: step cost, tick time, overruns, CPU,
and the machine's own stalls in the same run.

Runs ``TwinNode`` in this process (real rclpy, private context, random domain, wall
clock) at ``rate_hz`` 100 (10 core steps of 1 ms per tick) for a few seconds per
case, with a 50 t vehicle fed at 10 Hz on vehicle/speed and vehicle/position.
Prints the node's own diagnostics (mean core step time, tick time p50/p99/max,
overruns, dropped steps, late ticks, largest lag of simulated time behind the clock)
and the process CPU used per second of wall time.

**Stall probe.** For the duration of each case one separate, nearly idle process per
CPU (``STALL_PROBE``, pinned to that CPU, ~1 % of a core each) sleeps 1 ms in a loop
and records every wake-up that comes more than 2 ms late (CLOCK_MONOTONIC, shared with
this process). A freshly woken sleeper preempts a busy task within about a millisecond
(CFS wake-up preemption), so a wake-up late by more than 5 ms is the machine stalling
that CPU (host preemption of the vCPU; this VM reports no steal time), not the twin.
Each row prints how many wake-ups (both probes together) were late by > 5 ms and
> 10 ms and the largest, and how many of the node's overrun ticks overlap a probe stall
of > 5 ms on either CPU (``overruns in stalls``), so every ratio comes from one run.
A case ``engine:N:inline`` runs the node with ``advice_process`` false (the speed advice
time-sliced in the tick); otherwise the advice runs in the node's child process, whose
CPU is not in the "CPU s per s" column (this process only); "advices" counts the advice
computations finished in the run.
A case ``bem:15`` runs the shipped reference bridge under ``hydro.model: bem``
(msg_config/reference_50t.yaml, fast engine).
Usage: python benchmarks/bench_node.py [--seconds S] [--cases fast:15,bem:15,fast:1000:inline,...]
       [--no-record] [--switch-interval S]
"""

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
import yaml  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.io.contract import FRAME_ID, TOPIC_SPEED  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402
from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402

INPUT_QOS = topic_qos(TOPIC_SPEED)

#: The stall probe (run with ``python -c``): sleep 1 ms, note every wake-up more than
#: 2 ms late as (expected wake-up ns, lateness ns) on CLOCK_MONOTONIC; on SIGTERM print
#: them as JSON with the number of wake-ups. Nearly idle, so its lateness is the machine's.
STALL_PROBE = r"""
import json, os, signal, sys, time
if len(sys.argv) > 1:
    os.sched_setaffinity(0, {int(sys.argv[1])})
stop = []
signal.signal(signal.SIGTERM, lambda *a: stop.append(1))
late, n, mono, sleep = [], 0, time.monotonic_ns, time.sleep
print('ready', flush=True)
while not stop:
    t = mono()
    sleep(0.001)
    d = mono() - t - 1_000_000
    n += 1
    if d > 2_000_000:
        late.append((t + 1_000_000, d))
json.dump({'wakeups': n, 'late': late}, sys.stdout)
"""


def start_probes() -> list:
    """One probe pinned to each CPU this process may use: a preempted vCPU stalls only
    what runs on it (and, through the GIL, a thread waiting for one that runs there)."""
    procs = [subprocess.Popen([sys.executable, '-c', STALL_PROBE, str(cpu)],
                              stdout=subprocess.PIPE, text=True)
             for cpu in sorted(os.sched_getaffinity(0))]
    for p in procs:
        p.stdout.readline()                 # 'ready': the probe is sleeping
    return procs


def stop_probes(procs: list) -> dict:
    """Wake-ups and late wake-ups of all probes together."""
    out = {'wakeups': 0, 'late': []}
    for p in procs:
        p.send_signal(signal.SIGTERM)
    for p in procs:
        r = json.loads(p.communicate(timeout=10)[0])
        out['wakeups'] += r['wakeups']
        out['late'] += r['late']
    return out


def stall_overlap(late_ticks: np.ndarray, stalls: list, min_stall_ns: int) -> int:
    """How many ticks (rows: start ns, wall ns, monotonic) overlap a probe stall longer
    than min_stall_ns (the stalled interval is [expected wake-up, actual wake-up])."""
    st = np.array([(t0, t0 + d) for t0, d in stalls if d > min_stall_ns], dtype=np.int64)
    if len(late_ticks) == 0 or len(st) == 0:
        return 0
    a0, a1 = late_ticks[:, 0], late_ticks[:, 0] + late_ticks[:, 1]
    hit = (a0[:, None] < st[None, :, 1]) & (st[None, :, 0] < a1[:, None])
    return int(hit.any(axis=1).sum())

# Above 60 pontoons the node takes the wave speed from the dispersion formula, so long
# bridges start at once; the reference engine is left out above N = 100 (it cannot keep up).
CASES = (('fast', 15), ('reference', 15), ('fast', 100), ('reference', 100), ('fast', 1000))


def run(engine: str, N: int, seconds: float, tmp: Path, record: bool = True,
        advice_process: bool = True) -> dict:
    if engine == 'bem':             # the shipped reference bridge under hydro.model: bem
        if N != 15:
            raise SystemExit('bem: only N = 15 (the shipped database)')
        cfg = Path(__file__).resolve().parents[1] / 'msg_config' / 'reference_50t.yaml'
    else:
        cfg = tmp / f'bridge_{engine}_{N}.yaml'
        model = BridgeModel(pontoons=N, engine=engine, vehicle_speed=10.0)
        cfg.write_text(yaml.safe_dump(model.to_dict()))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    twin = feeder = None
    probes = []
    try:
        t_init = time.perf_counter()
        twin = TwinNode(context=ctx, parameter_overrides=[
            Parameter('config', value=str(cfg)), Parameter('rate_hz', value=100.0),
            Parameter('advice_process', value=advice_process)]
            + ([Parameter('record_path',
                          value=str(tmp / f'rec_{engine}_{N}_{int(advice_process)}.mcap'))]
               if record else []))
        t_init = time.perf_counter() - t_init
        feeder = rclpy.create_node('bench_feeder', context=ctx)
        ex.add_node(twin)
        ex.add_node(feeder)
        p_speed = feeder.create_publisher(Float64, 'vehicle/speed', INPUT_QOS)
        p_pos = feeder.create_publisher(PointStamped, 'vehicle/position', INPUT_QOS)
        p_mass = feeder.create_publisher(Float64, 'vehicle/mass', INPUT_QOS)
        clock = feeder.get_clock()
        probes = start_probes()
        t0 = time.monotonic()
        nxt = t0
        cpu0 = time.process_time()
        while (now := time.monotonic()) - t0 < seconds:
            if now >= nxt:
                msg = PointStamped()
                msg.header.stamp = clock.now().to_msg()
                msg.header.frame_id = FRAME_ID
                msg.point.x = 10.0 * (now - t0) - 5.0
                p_speed.publish(Float64(data=10.0))
                p_pos.publish(msg)
                p_mass.publish(Float64(data=50000.0))
                nxt += 0.1
            ex.spin_once(timeout_sec=0.005)
        cpu = (time.process_time() - cpu0) / (time.monotonic() - t0)
        probe_out = stop_probes(probes)
        stalls = probe_out['late']
        late_ms = np.array([d for _, d in stalls], dtype=float) * 1e-6
        rt = twin.runtime
        p = rt.stats.percentiles_us()
        overrun_ticks = rt.stats.overrun_ticks_ns()
        return dict(init_s=t_init, step_us=rt.mean_step_us, tick_max_us=rt.stats.tick_us_max,
                    overruns=rt.stats.overruns, dropped=rt.dropped_steps, ticks=rt.ticks,
                    cpu=cpu, p50=p.get(50, float('nan')), p99=p.get(99, float('nan')),
                    late_ticks=rt.stats.late_ticks, max_lag_ms=rt.stats.max_lag_ms,
                    stalls5=int((late_ms > 5).sum()), stalls10=int((late_ms > 10).sum()),
                    stall_max_ms=float(late_ms.max()) if len(late_ms) else 0.0,
                    probe_wakeups=probe_out['wakeups'], overruns_logged=len(overrun_ticks),
                    overruns_in_stalls=stall_overlap(overrun_ticks, stalls, 5_000_000),
                    advices=rt.advisor.completed)
    finally:
        for p in probes:
            if p.poll() is None:
                p.kill()
                p.wait()
        for node in (twin, feeder):
            if node is not None:
                node.destroy_node()
        ex.shutdown(timeout_sec=1.0)
        if ctx.ok():
            rclpy.shutdown(context=ctx)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--cases', default=None,
                    help="comma list of engine:N, e.g. 'fast:15,fast:1000' (default: all)")
    ap.add_argument('--no-record', action='store_true', help='run without MCAP recording')
    ap.add_argument('--switch-interval', type=float, default=None,
                    help="sys.setswitchinterval for the run (s; default: Python's 5 ms)")
    args = ap.parse_args()
    if args.switch_interval:
        sys.setswitchinterval(args.switch_interval)
    cases = [(e, n, True) for e, n in CASES] if not args.cases else [
        (c.split(':')[0], int(c.split(':')[1]), not c.endswith(':inline'))
        for c in args.cases.split(',')]
    print(f'recording: {"off" if args.no_record else "on"}; {args.seconds:g} s per case; '
          f'switch interval {sys.getswitchinterval() * 1e3:g} ms; '
          f'load average {os.getloadavg()[0]:.2f}')
    print('| engine | N | advice | start-up s | core us/step | tick p50 / p99 / max ms | ticks '
          '| overruns (in stalls) | dropped steps | late ticks | max lag ms '
          '| probe stalls > 5 / > 10 ms, max ms | advices | CPU s per s |')
    print('|---|---|---|---|---|---|---|---|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as d:
        for engine, N, proc in cases:
            r = run(engine, N, args.seconds, Path(d), record=not args.no_record,
                    advice_process=proc)
            print(f"| {engine} | {N} | {'process' if proc else 'inline'} | "
                  f"{r['init_s']:.2f} | {r['step_us']:.1f} | "
                  f"{r['p50'] / 1e3:.2f} / {r['p99'] / 1e3:.2f} / {r['tick_max_us'] / 1e3:.1f} | "
                  f"{r['ticks']} | {r['overruns']} ({r['overruns_in_stalls']} of "
                  f"{r['overruns_logged']} logged) | {r['dropped']} | {r['late_ticks']} | "
                  f"{r['max_lag_ms']:.1f} | {r['stalls5']} / {r['stalls10']}, "
                  f"{r['stall_max_ms']:.1f} | {r['advices']} | {r['cpu']:.2f} |", flush=True)


if __name__ == '__main__':
    main()
