"""The sim-time twin fed by ``play --rate R``: does its timer keep every period?

Runs the ``twin`` console script (``use_sim_time:=true``, recording on, the shipped
``twin_params.yaml``) and ``play BAG --rate R`` (``/clock`` at 100 Hz of wall time) as
separate processes on a random ROS domain with localhost discovery, as
``test/test_colcon.py`` does with the colcon-installed pair, for ``--seconds`` of wall
time after the first pose; then reads the twin's recording back and prints, over the
poses it published: the median interval (ms of sim time), the share of intervals of one
period (10 ms) and of two or more (a skipped period), the step of the ``/clock`` values
``play`` published (median and p90, ms of sim time; heard by this process), and the
twin's last health report (tick time p50 / p99 / max, mean core step, ticks).
``--inline`` runs the twin with ``advice_process:=false`` (the speed advice and the static
table in its ticks: what a sim-time twin did before the advice process was used under
sim time too). Cases alternate run by run, so both see the same load.

Usage: python benchmarks/bench_simtime.py [--bag bags/crossing_50t_15ms.mcap]
       [--rate 0.5] [--seconds 14] [--runs 1] [--cases process,inline]
"""

import argparse
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


def listen_clock(domain: int, seconds: float) -> list:
    """Every /clock value (ns) published in the next ``seconds`` of wall time, as this
    process receives them (reliable, deep queue: the values, not their arrival, count)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    out = []
    try:
        node = rclpy.create_node('clock_listener', context=ctx)
        node.create_subscription(
            Clock, '/clock', lambda m: out.append(m.clock.sec * 10**9 + m.clock.nanosec), 1000)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            ex.spin_once(timeout_sec=0.05)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        if ctx.ok():
            rclpy.shutdown(context=ctx)
    return out


def one_run(bag: Path, rate: float, seconds: float, tmp: Path, inline: bool) -> dict:
    from rosbags.highlevel import AnyReader
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(1, 101)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    rec = tmp / f'twin_{time.monotonic_ns()}.mcap'
    twin = subprocess.Popen(
        [str(BIN / 'twin'), '--ros-args', '--params-file',
         str(ROOT / 'msg_config' / 'twin_params.yaml'), '-p', 'use_sim_time:=true',
         '-p', f'record_path:={rec}', '-p', f'advice_process:={str(not inline).lower()}'],
        env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    play = None
    try:
        t_end = time.monotonic() + 120.0
        while time.monotonic() < t_end:           # the twin warms its core up first
            line = twin.stdout.readline()
            if not line or 'twin 0' in line or 'pontoons, dt' in line:
                break
        play = subprocess.Popen([str(BIN / 'play'), str(bag), '--rate', str(rate)], env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        clocks = listen_clock(int(env['ROS_DOMAIN_ID']), seconds)
    finally:
        for p in (twin, play):
            if p is not None and p.poll() is None:
                p.send_signal(signal.SIGINT)
        out = twin.communicate(timeout=30)[0]
        if play is not None:
            play.communicate(timeout=30)
    t_poses, health = [], {}
    with AnyReader([rec]) as reader:
        for conn, t, raw in reader.messages():
            if conn.topic == '/bridge/pontoon_poses':
                t_poses.append(t)
            elif conn.topic == '/diagnostics':
                msg = reader.deserialize(raw, conn.msgtype)
                for s in msg.status:
                    if s.name.endswith('node health'):
                        health = {kv.key: kv.value for kv in s.values}
    d = [(b - a) * 1e-6 for a, b in zip(t_poses, t_poses[1:])]
    c = [(b - a) * 1e-6 for a, b in zip(clocks, clocks[1:])]
    return dict(clock_median_ms=statistics.median(c) if c else float('nan'),
                clock_p90_ms=float(np.percentile(c, 90)) if c else float('nan'),poses=len(t_poses), median_ms=statistics.median(d) if d else float('nan'),
                one=sum(1 for x in d if x < 15.0) / max(len(d), 1),
                skipped=sum(1 for x in d if x >= 15.0) / max(len(d), 1),
                health=health, out=out)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--bag', default=str(ROOT / 'bags' / 'crossing_50t_15ms.mcap'))
    ap.add_argument('--rate', type=float, default=0.5)
    ap.add_argument('--seconds', type=float, default=14.0)
    ap.add_argument('--runs', type=int, default=1)
    ap.add_argument('--cases', default='process,inline')
    args = ap.parse_args()
    print(f'bag {Path(args.bag).name}, rate {args.rate:g}, {args.seconds:g} s of wall time, '
          f'load average {os.getloadavg()[0]:.2f}')
    print('| run | advice | poses | median interval ms | one period | skipped | /clock step median / '
          'p90 ms | tick p50 / p99 / max us | core us/step | ticks |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as d:
        for i in range(args.runs):
            for case in args.cases.split(','):
                r = one_run(Path(args.bag), args.rate, args.seconds, Path(d), case == 'inline')
                h = r['health']
                print(f"| {i} | {case} | {r['poses']} | {r['median_ms']:.1f} | {r['one']:.0%} | "
                      f"{r['skipped']:.0%} | {r['clock_median_ms']:.1f} / "
                      f"{r['clock_p90_ms']:.1f} | {h.get('tick_time_p50_us', '?')} / "
                      f"{h.get('tick_time_p99_us', '?')} / {h.get('tick_time_max_us', '?')} | "
                      f"{h.get('step_time_us', '?')} | {h.get('ticks', '?')} |", flush=True)

if __name__ == '__main__':
    main()
