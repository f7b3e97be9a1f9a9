"""Load: vehicle inputs at 1 kHz into the twin at 100 Hz, recording on, for 60 s.

    .venv/bin/python benchmarks/bench_load.py [--duration 60] [--rate 1000] [--keep]

Three processes on a random ROS_DOMAIN_ID with localhost discovery:

1. the twin (``floating-bridge-twin twin``, wall clock, ``rate_hz`` 100, recording to
   a temporary MCAP with ``record_path``);
2. a publisher (this file with ``--publisher``) sending ``vehicle/position``
   (PointStamped, stamp = send time, a vehicle at 1.5 m/s) and ``vehicle/speed`` at
   ``--rate`` Hz each and ``vehicle/mass`` at 10 Hz, reliable, keep-last ``--depth``
   (also the twin's ``input_depth``), counting what it sent;
3. this process, a monitor subscribed to ``bridge/pontoon_poses`` (latency of the
   output: receive time - header.stamp) that samples the twin's resident memory
   (VmRSS from /proc) every second.

At the end the twin gets SIGINT (it finishes its recording) and the recording is read
back: per input topic, published vs recorded (reliable keep-last QoS promises no loss
while the node's backlog stays under the depth; the lost messages are located by their
index, from point.x); input latency (the recorded log time, i.e. the node's
receive time, minus the position's stamp); output latency; ticks, overruns and the
longest tick from the twin's last diagnostics; and RSS.  Latency and RSS are printed
per tenth of the run, so growth shows as a trend; the ratios last/first tenth are from
this one run.  It is a benchmark, not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SPEED_M_S = 1.5


def _publisher(duration_s: float, rate_hz: float, depth: int, out: Path) -> None:
    import rclpy
    from geometry_msgs.msg import PointStamped
    from std_msgs.msg import Float64

    from floating_bridge_twin.io.contract import TOPIC_SPEED
    from floating_bridge_twin.ros.qos import topic_qos
    rclpy.init()
    node = rclpy.create_node('load_publisher')
    qos = topic_qos(TOPIC_SPEED, depth)
    p_pos = node.create_publisher(PointStamped, 'vehicle/position', qos)
    p_speed = node.create_publisher(Float64, 'vehicle/speed', qos)
    p_mass = node.create_publisher(Float64, 'vehicle/mass', qos)
    end = time.monotonic() + 120.0
    while min(p.get_subscription_count() for p in (p_pos, p_speed, p_mass)) == 0:
        if time.monotonic() > end:
            raise SystemExit('publisher: the twin did not subscribe within 120 s')
        time.sleep(0.05)
    time.sleep(1.0)                    # let the twin settle after discovery
    sent = {'/vehicle/position': 0, '/vehicle/speed': 0, '/vehicle/mass': 0}
    period = 1.0 / rate_hz
    mass_every = max(1, int(round(rate_hz / 10.0)))
    t0 = time.monotonic()
    late = 0
    i = 0
    while True:
        due = t0 + i * period
        now = time.monotonic()
        if now - t0 >= duration_s:
            break
        if due > now:
            time.sleep(due - now)
        elif now - due > 0.01:
            late += 1
        t_s = i * period
        msg = PointStamped()
        ns = time.time_ns()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)
        msg.header.frame_id = 'bridge'
        msg.point.x = SPEED_M_S * t_s
        p_pos.publish(msg)
        p_speed.publish(Float64(data=SPEED_M_S))
        sent['/vehicle/position'] += 1
        sent['/vehicle/speed'] += 1
        if i % mass_every == 0:
            p_mass.publish(Float64(data=50000.0))
            sent['/vehicle/mass'] += 1
        i += 1
    wall = time.monotonic() - t0
    time.sleep(2.0)                    # reliable delivery of the tail before exit
    out.write_text(json.dumps({'sent': sent, 'wall_s': wall, 'late_10ms': late}))
    node.destroy_node()
    rclpy.shutdown()


def _rss_mb(pid: int) -> float:
    try:
        for line in Path(f'/proc/{pid}/status').read_text().splitlines():
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    except OSError:
        pass
    return float('nan')


def _pct(values, q):
    if not values:
        return float('nan')
    s = sorted(values)
    return s[min(len(s) - 1, int(q * len(s)))]


def _windows(pairs, t0, t1, n=10):
    """pairs (t, value) -> per-window (median, p99, max) over n equal windows of [t0, t1]."""
    out = []
    w = (t1 - t0) / n
    for k in range(n):
        vals = [v for t, v in pairs if t0 + k * w <= t < t0 + (k + 1) * w]
        out.append((statistics.median(vals) if vals else float('nan'), _pct(vals, 0.99),
                    max(vals) if vals else float('nan')))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0, help='publishing time, s')
    ap.add_argument('--rate', type=float, default=1000.0, help='input rate per topic, Hz')
    ap.add_argument('--depth', type=int, default=1000,
                    help="the twin's input_depth and the publisher's history depth "
                         '(default 1000, the node default)')
    ap.add_argument('--keep', action='store_true', help='keep the recording')
    ap.add_argument('--publisher', metavar='OUT_JSON', help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.publisher:
        _publisher(args.duration, args.rate, args.depth, Path(args.publisher))
        return 0

    tmp = Path(tempfile.mkdtemp(prefix='bench_load_'))
    rec = tmp / 'load.mcap'
    env = dict(os.environ, PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(random.randint(1, 101)),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    os.environ.update(ROS_DOMAIN_ID=env['ROS_DOMAIN_ID'],
                      ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    twin = subprocess.Popen(
        [sys.executable, '-m', 'floating_bridge_twin.cli', 'twin', '--ros-args',
         '-p', 'rate_hz:=100.0', '-p', f'record_path:={rec}',
         '-p', f'input_depth:={args.depth}'],
        env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=open(tmp / 'twin.log', 'w'))
    pub_json = tmp / 'published.json'
    pub = subprocess.Popen([sys.executable, __file__, '--publisher', str(pub_json),
                            '--duration', str(args.duration), '--rate', str(args.rate),
                            '--depth', str(args.depth)],
                           env=env, cwd=tmp)

    import rclpy
    from geometry_msgs.msg import PoseArray
    from rclpy.executors import SingleThreadedExecutor
    rclpy.init()
    mon = rclpy.create_node('load_monitor')
    out_lat = []                       # (wall s, latency ms)
    mon.create_subscription(
        PoseArray, 'bridge/pontoon_poses',
        lambda m: out_lat.append((time.time(), (time.time_ns() - (
            m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec)) * 1e-6)), 100)
    ex = SingleThreadedExecutor()
    ex.add_node(mon)
    rss = []                           # (wall s, MB)
    next_rss = time.monotonic()
    try:
        while pub.poll() is None:
            ex.spin_once(timeout_sec=0.01)
            if time.monotonic() >= next_rss:
                rss.append((time.time(), _rss_mb(twin.pid)))
                next_rss += 1.0
            if twin.poll() is not None:
                raise SystemExit(f'the twin exited ({twin.returncode}); see {tmp}/twin.log')
    finally:
        twin.send_signal(signal.SIGINT)
        try:
            twin.wait(timeout=60)
        except subprocess.TimeoutExpired:
            twin.kill()
        mon.destroy_node()
        rclpy.shutdown()
    if pub.returncode != 0:
        raise SystemExit(f'publisher failed ({pub.returncode})')
    published = json.loads(pub_json.read_text())

    from floating_bridge_twin.io.mcap_read import read_messages
    counts, in_lat, diag, got_i, pose_t = {}, [], None, set(), []
    for m in read_messages(rec):
        counts[m.topic] = counts.get(m.topic, 0) + 1
        if m.topic == '/bridge/pontoon_poses':
            pose_t.append(m.log_time_ns * 1e-9)
        if m.topic == '/vehicle/position':
            # x = SPEED_M_S * i / rate: the publisher's message index, to locate losses
            got_i.add(int(round(m.message.point.x / SPEED_M_S * args.rate)))
            st = m.message.header.stamp
            in_lat.append((m.log_time_ns * 1e-9,
                           (m.log_time_ns - (st.sec * 1_000_000_000 + st.nanosec)) * 1e-6))
        elif m.topic == '/diagnostics':
            diag = {v.key: v.value for v in m.message.status[0].values
                    if v.key.startswith('twin') is False}
    t0 = in_lat[0][0] if in_lat else time.time()
    t1 = in_lat[-1][0] if in_lat else time.time()

    print(f'twin at 100 Hz, inputs at {args.rate:g} Hz per topic for {published["wall_s"]:.1f} '
          f's (publisher late by > 10 ms: {published["late_10ms"]} times), recording on, '
          f'input depth {args.depth}')
    print(f'\n{"topic":<22} {"published":>10} {"recorded":>10} {"lost":>6}')
    for topic, n in published['sent'].items():
        r = counts.get(topic, 0)
        print(f'{topic:<22} {n:>10} {r:>10} {n - r:>6}')
    poses = counts.get('/bridge/pontoon_poses', 0)
    span = pose_t[-1] - pose_t[0]
    print(f'{"/bridge/pontoon_poses":<22} {"":>10} {poses:>10}  ({(poses - 1) / span:.1f} Hz '
          f'over their span {span:.1f} s)')
    missing = sorted(set(range(published['sent']['/vehicle/position'])) - got_i)
    if missing:
        runs, start = [], missing[0]
        for a, b in zip(missing, missing[1:] + [None]):
            if b != a + 1:
                runs.append((start, a))
                start = b
        print(f'lost positions: {len(missing)} in {len(runs)} run(s), at publisher time '
              + ', '.join(f'{a / args.rate:.2f} s (x{b - a + 1})' for a, b in runs[:12]))
    if diag:
        print(f"twin's last diagnostics: ticks {diag.get('ticks')}, overruns "
              f"{diag.get('overruns')}, dropped_s {diag.get('dropped_s')}, longest tick "
              f"{float(diag.get('tick_time_max_us', 'nan')) / 1e3:.1f} ms, mean step "
              f"{diag.get('step_time_us')} us, rejected position "
              f"{diag.get('vehicle/position_rejected')}")
    win_in = _windows(in_lat, t0, t1)
    win_out = _windows(out_lat, t0, t1)
    win_rss = _windows(rss, t0, t1)
    print(f'\n{"tenth":>5} {"in med ms":>10} {"in p99":>8} {"in max":>8} '
          f'{"out med ms":>11} {"out p99":>8} {"out max":>8} {"RSS MB":>8}')
    for k in range(10):
        print(f'{k + 1:>5} {win_in[k][0]:>10.2f} {win_in[k][1]:>8.2f} {win_in[k][2]:>8.1f} '
              f'{win_out[k][0]:>11.2f} {win_out[k][1]:>8.2f} {win_out[k][2]:>8.1f} '
              f'{win_rss[k][0]:>8.1f}')
    print(f'\nratios last/first tenth (this run): input latency median '
          f'{win_in[-1][0] / win_in[0][0]:.2f}, output latency median '
          f'{win_out[-1][0] / win_out[0][0]:.2f}, RSS {win_rss[-1][0] / win_rss[0][0]:.3f}')
    print(f'recording: {rec.stat().st_size / 1e6:.1f} MB'
          + (f' kept at {rec}' if args.keep else ''))
    if not args.keep:
        rec.unlink()
    return 0


if __name__ == '__main__':
    sys.exit(main())
