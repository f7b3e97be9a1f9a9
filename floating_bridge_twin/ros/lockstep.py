"""The twin in lock-step sim time: a real :class:`~floating_bridge_twin.ros.node.TwinNode`
fed by a bag, driven one ``/clock`` period at a time (``make demo``, the golden test).

A private rclpy context on a random ``ROS_DOMAIN_ID`` with localhost discovery holds the
twin (``use_sim_time``, ``input_bag``, ``record_path`` replaced on purpose) and a driver
node that publishes ``/clock`` one timer period (1 / ``rate_hz``) at a time and waits for
the twin's tick, so the run goes as fast as the core allows, never drops a step, and is
the same run a live twin would make at real time.
"""

from __future__ import annotations

import math
import os
import random
import time
from pathlib import Path

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from floating_bridge_twin.core.errors import BagError, InputError
from floating_bridge_twin.io.bag_input import read_vehicle_bag
from floating_bridge_twin.io.contract import TOPIC_CLOCK
from floating_bridge_twin.ros.node import TwinNode
from floating_bridge_twin.ros.qos import topic_qos

__all__ = ['run_lockstep', 'TICK_TIMEOUT_S']

#: Wall time the driver waits for one tick of the twin before giving up (s).
TICK_TIMEOUT_S = 5.0


def clock_tick(rt, ex, pub, t_ns: int, timeout_s: float = TICK_TIMEOUT_S) -> bool:
    """Publish one /clock message at ``t_ns`` (ns) on ``pub`` and spin ``ex`` until the
    twin ``rt`` (the node's runtime) has ticked, at most ``timeout_s`` (s) of wall time.
    Returns whether it ticked."""
    c = Clock()
    c.clock.sec, c.clock.nanosec = divmod(int(t_ns), 1_000_000_000)
    before = rt.ticks
    pub.publish(c)
    deadline = time.perf_counter() + timeout_s
    while rt.ticks == before and time.perf_counter() < deadline:
        ex.spin_once(timeout_sec=0.05)
    return rt.ticks != before


def run_lockstep(bag: Path, out: Path, *, duration_s: float | None = None,
                  tail_s: float = 3.0, domain_id: int | None = None,
                  config: str | Path | None = None) -> dict:
    """Run the twin on ``bag`` in lock-step sim time, recording to ``out/twin.mcap``.

    Simulates from the bag's first message to its last plus ``tail_s`` (or
    ``duration_s`` of sim time if given); ``config``: the scenario YAML (None: the
    node's default, the bundled reference_50t.yaml). Returns the node's health figures.
    """
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    inputs = read_vehicle_bag(bag)
    start_ns, end_ns = inputs.start_ns, inputs.end_ns
    span_ns = end_ns - start_ns + int(tail_s * 1e9) if duration_s is None else \
        int(duration_s * 1e9)
    if span_ns <= 0:
        raise InputError(f'duration_s must be > 0 s, got {duration_s!r}')
    out.mkdir(parents=True, exist_ok=True)
    rec = out / 'twin.mcap'
    domain = random.randint(1, 101) if domain_id is None else int(domain_id)
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=domain)
    twin = driver = None
    stalls = 0
    try:
        overrides = [] if config is None else [Parameter('config', value=str(config))]
        twin = TwinNode(context=ctx, parameter_overrides=overrides + [
            Parameter('use_sim_time', value=True),
            # the advice time-sliced in the ticks (fixed steps per tick): reproducible
            Parameter('advice_process', value=False),
            Parameter('input_bag', value=str(bag)),
            Parameter('record_path', value=str(rec)),
            Parameter('record_overwrite', value=True)])
        driver = rclpy.create_node('demo_clock', context=ctx)
        pub = driver.create_publisher(Clock, TOPIC_CLOCK, topic_qos(TOPIC_CLOCK))
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(twin)
        ex.add_node(driver)
        rt = twin.runtime                   # the node's Twin: state and counters
        period_ns = int(round(1e9 / twin.get_parameter('rate_hz').value))
        n_ticks = int(math.ceil(span_ns / period_ns)) + 1
        wall0 = time.perf_counter()
        for k in range(n_ticks):
            t_ns = start_ns + k * period_ns
            if not clock_tick(rt, ex, pub, t_ns):
                stalls += 1
                if stalls >= 3:
                    raise BagError(f'the twin did not tick for {TICK_TIMEOUT_S:g} s of wall '
                                   f'time three times (sim time {(t_ns - start_ns) * 1e-9:.2f} s)')
            if k % 500 == 0:
                print(f'  sim {(t_ns - start_ns) * 1e-9:6.2f} s / {span_ns * 1e-9:.2f} s, '
                      f'wall {time.perf_counter() - wall0:6.1f} s', flush=True)
        wall_s = time.perf_counter() - wall0
        health = {'ticks': rt.ticks, 'steps': rt.state.steps,
                  'sim_time_s': rt.state.steps * rt.model.dt, 'wall_s': wall_s,
                  'real_time_factor': rt.state.steps * rt.model.dt / wall_s,
                  'mean_step_us': rt.mean_step_us, 'overruns': rt.stats.overruns,
                  'dropped_steps': rt.dropped_steps,
                  'numerical_errors': rt.numerical_errors, 'clock_stalls': stalls,
                  'rejected_inputs': dict(rt.rejected), 'received_inputs': dict(rt.received),
                  'rejected_by_reason': {f'{t}: {r}': n for (t, r), n in
                                         sorted(rt.guard.counts.items())},
                  'clock_jumps_back': rt.clock_jumps_back,
                  'pontoons': twin.model.pontoons, 'dt_s': twin.model.dt,
                  'hydro_model': twin.model.hydro_model,
                  'rate_hz': twin.get_parameter('rate_hz').value,
                  'warn_accumulation_m': twin.get_parameter('warn_accumulation_m').value,
                  'error_accumulation_m': twin.get_parameter('error_accumulation_m').value,
                  'domain_id': domain}
        ex.shutdown(timeout_sec=1.0)
    finally:
        for n in (driver, twin):
            if n is not None:
                n.destroy_node()            # the twin finishes its recording here
        if ctx.ok():
            rclpy.shutdown(context=ctx)
    health['recording'] = str(rec)
    health['bag'] = str(bag)
    health['bag_start_ns'] = start_ns
    return health
