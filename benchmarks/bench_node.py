"""The twin node live, fast vs reference engine: step cost, tick time, overruns, CPU.

Runs ``TwinNode`` in this process (real rclpy, private context, random domain, wall
clock) at ``rate_hz`` 100 (10 core steps of 1 ms per tick) for a few seconds per
case, with a 50 t vehicle fed at 10 Hz on vehicle/speed and vehicle/position.
Prints the node's own diagnostics (mean core step time, largest tick time,
overruns, dropped steps) and the process CPU used per second of wall time. The
largest tick includes the first one, where the node computes the bridge's wave
speed (linear.analyse, once).
Usage: python benchmarks/bench_node.py [--seconds S] [--cases fast:15,fast:1000] [--no-record]
"""

import argparse
import os
import random
import tempfile
import time
from pathlib import Path

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(1, 101)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
import yaml  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from floating_bridge_twin.model import BridgeModel  # noqa: E402
from floating_bridge_twin.node import INPUT_QOS, TwinNode  # noqa: E402

# Above 60 pontoons the node takes the wave speed from the dispersion formula, so long
# bridges start at once; the reference engine is left out above N = 100 (it cannot keep up).
CASES = (('fast', 15), ('reference', 15), ('fast', 100), ('reference', 100), ('fast', 1000))


def run(engine: str, N: int, seconds: float, tmp: Path, record: bool = True) -> dict:
    cfg = tmp / f'bridge_{engine}_{N}.yaml'
    model = BridgeModel(pontoons=N, engine=engine, vehicle_speed=10.0)
    cfg.write_text(yaml.safe_dump(model.to_dict()))
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    twin = feeder = None
    try:
        t_init = time.perf_counter()
        twin = TwinNode(context=ctx, parameter_overrides=[
            Parameter('config', value=str(cfg)), Parameter('rate_hz', value=100.0)]
            + ([Parameter('record_path', value=str(tmp / f'rec_{engine}_{N}.mcap'))]
               if record else []))
        t_init = time.perf_counter() - t_init
        feeder = rclpy.create_node('bench_feeder', context=ctx)
        ex.add_node(twin)
        ex.add_node(feeder)
        p_speed = feeder.create_publisher(Float64, 'vehicle/speed', INPUT_QOS)
        p_pos = feeder.create_publisher(PointStamped, 'vehicle/position', INPUT_QOS)
        p_mass = feeder.create_publisher(Float64, 'vehicle/mass', INPUT_QOS)
        clock = feeder.get_clock()
        t0 = time.monotonic()
        nxt = t0
        cpu0 = time.process_time()
        while (now := time.monotonic()) - t0 < seconds:
            if now >= nxt:
                msg = PointStamped()
                msg.header.stamp = clock.now().to_msg()
                msg.header.frame_id = 'bridge'
                msg.point.x = 10.0 * (now - t0) - 5.0
                p_speed.publish(Float64(data=10.0))
                p_pos.publish(msg)
                p_mass.publish(Float64(data=50000.0))
                nxt += 0.1
            ex.spin_once(timeout_sec=0.005)
        cpu = (time.process_time() - cpu0) / (time.monotonic() - t0)
        return dict(init_s=t_init, step_us=twin.mean_step_us, tick_max_us=twin._tick_us_max,
                    overruns=twin.overruns, dropped=twin.dropped_steps, ticks=twin.ticks,
                    cpu=cpu)
    finally:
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
    args = ap.parse_args()
    cases = CASES if not args.cases else [
        (c.split(':')[0], int(c.split(':')[1])) for c in args.cases.split(',')]
    print(f'recording: {"off" if args.no_record else "on"}; {args.seconds:g} s per case')
    print('| engine | N | start-up s | core us/step | max tick us (10 steps) | ticks | overruns '
          '| dropped steps | CPU s per s |')
    print('|---|---|---|---|---|---|---|---|---|')
    with tempfile.TemporaryDirectory() as d:
        for engine, N in cases:
            r = run(engine, N, args.seconds, Path(d), record=not args.no_record)
            print(f"| {engine} | {N} | {r['init_s']:.2f} | {r['step_us']:.1f} | "
                  f"{r['tick_max_us']:.0f} | {r['ticks']} | {r['overruns']} | {r['dropped']} | "
                  f"{r['cpu']:.2f} |", flush=True)


if __name__ == '__main__':
    main()
