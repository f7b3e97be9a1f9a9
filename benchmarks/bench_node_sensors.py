"""The twin node live with pontoon sensors (issue 14, item 7): does it keep its rate?

Runs ``TwinNode`` in this process (real rclpy, private context, random domain, wall
clock, 100 Hz, N = 15, ``msg_config/reference_50t_coefficients.yaml`` by default;
``--config`` for the bem default, whose members step its coefficient surrogate) fed the
bundled ``bags/sensors_50t_06ms.mcap`` (a coefficient-water truth; ``--bag`` for another,
e.g. ``bags/sensors_50t_06ms_bem.mcap``, the bem-water truth for the default) through
``input_bag`` (vehicle topics and 5 IMUs at 100 Hz on pontoons 0, 4, 7, 10, 14), twice in
the same run: without sensors (no ``sensors.*`` parameters: the open-loop twin) and with
them (the bag's layout as ``sensors.*``, 32 members by default: the ensemble in its child
process, the tick never waiting for it).
Per case it prints ticks per second of wall time, dropped core steps, the tick time
p50 / p99 / max (us, the node's own diagnostics), the posterior's lag behind the clock
(s: median and max over the run, sampled every tick once the first posterior came), the
child's time per request (s) and the mass estimate at the end.

Usage: python benchmarks/bench_node_sensors.py [--seconds S] [--members M] [--config YAML]
       [--bag MCAP]
"""

import argparse
import json
import os
import random
import time
from pathlib import Path

import numpy as np

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402

from floating_bridge_twin.analysis.estimation.sensors import SensorLayout  # noqa: E402
from floating_bridge_twin.core.config import config_dir  # noqa: E402
from floating_bridge_twin.io.mcap_read import read_metadata  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
BAG = ROOT / 'bags' / 'sensors_50t_06ms.mcap'


def run_case(config: Path, bag: Path, seconds: float, sensors: dict | None,
             members: int) -> dict:
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=random.randint(1, 101))
    node = None
    try:
        over = {'config': str(config), 'input_bag': str(bag), 'ensemble_members': members,
                **(sensors or {})}
        node = TwinNode(context=ctx, parameter_overrides=[Parameter(k, value=v)
                                                          for k, v in over.items()])
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        rt = node.runtime
        lags = []
        t_end = time.perf_counter() + seconds
        ticks0 = None
        while time.perf_counter() < t_end:
            before = rt.ticks
            ex.spin_once(timeout_sec=0.05)
            if ticks0 is None and rt.ticks:
                ticks0, wall0 = rt.ticks, time.perf_counter()
            f = rt.fusion
            if f is not None and rt.ticks != before and f.snapshot is not None:
                lags.append(f.lag_s(node.get_clock().now().nanoseconds))
        wall = time.perf_counter() - wall0
        pct = rt.stats.percentiles_us()
        f = rt.fusion
        out = {'ticks_per_s': (rt.ticks - ticks0) / wall, 'ticks': rt.ticks,
               'dropped_steps': rt.dropped_steps, 'overruns': rt.stats.overruns,
               'tick_p50_us': pct[50], 'tick_p99_us': pct[99],
               'tick_max_us': rt.stats.tick_us_max, 'step_us': rt.stats.mean_step_us}
        if f is not None:
            snap = f.snapshot
            out.update({'mode': f.mode, 'requests': f.requests,
                        'lag_median_s': float(np.median(lags)) if lags else float('nan'),
                        'lag_max_s': float(np.max(lags)) if lags else float('nan'),
                        'lag_last_s': lags[-1] if lags else float('nan'),
                        'child_busy_last_s': f.busy_s,
                        'mass_kg': None if snap is None else snap.mass_kg,
                        'mass_std_kg': None if snap is None else snap.mass_std_kg,
                        'analyses': None if snap is None else snap.analyses,
                        'sim_s_assimilated': None if snap is None else snap.t,
                        'rejected': {k: v for k, v in f.rejected.items() if v}})
        ex.shutdown(timeout_sec=1.0)
        return out
    finally:
        if node is not None:
            node.destroy_node()
        if ctx.ok():
            rclpy.shutdown(context=ctx)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0, help='wall seconds per case')
    ap.add_argument('--members', type=int, default=32)
    ap.add_argument('--config', default=str(config_dir() / 'reference_50t_coefficients.yaml'))
    ap.add_argument('--bag', type=Path, default=BAG,
                    help='sensor bag (make-sensor-bag) fed through input_bag')
    args = ap.parse_args()
    meta = read_metadata(args.bag)['floating_bridge_twin.sensor_bag']
    made_from = json.loads(meta.get('config', 'null'))
    print(f'config {args.config}, bag {args.bag} (made from {made_from})', flush=True)
    lay = SensorLayout.from_mapping(json.loads(meta['sensors']))
    sensors = {f'sensors.{k}': v for k, v in lay.to_mapping().items() if v != []}
    print(f'load average before: {os.getloadavg()}', flush=True)
    res = {}
    for name, sens in (('without sensors', None), ('with sensors', sensors)):
        res[name] = r = run_case(Path(args.config), args.bag, args.seconds, sens,
                                     args.members)
        print(name, json.dumps(r, default=float), flush=True)
    print(f'load average after: {os.getloadavg()}')
    a, b = res['without sensors'], res['with sensors']
    print(f"ratio with/without: ticks/s {b['ticks_per_s'] / a['ticks_per_s']:.3f}, tick p50 "
          f"{b['tick_p50_us'] / a['tick_p50_us']:.2f}x, p99 {b['tick_p99_us'] / a['tick_p99_us']:.2f}x")
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
