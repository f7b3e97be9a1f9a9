"""How often the node's speed advice refreshes at N = 15 (issue 15, item 3): the twin's own
advisor set-up, without ROS.

The same pieces as ``runtime/twin.py`` with ``advice_process`` true: a
:class:`~floating_bridge_twin.runtime.advisor.SpeedAdvisor` with the node's settings
(threshold 5 cm, ``ADVICE_FLOOR_M_S``, ``ADVICE_HORIZON_S``, ``ADVICE_DT_S``, the crossing
classes, ``ADVICE_PROCESS_INTERVAL_S``, ``ADVICE_PROCESS_DUTY``) over a real
:class:`~floating_bridge_twin.runtime.advice_worker.AdviceWorker` child process; this
process plays the node: a 100 Hz tick of 10 core steps of the reference bridge (the
coefficient file ``reference_50t_coefficients.yaml``: the compiled ensemble search the
numbers in benchmarks/README.md measure takes the coefficient water only) with a
50 t vehicle at 10 m/s, calling ``advised_speed`` every tick. The child first builds the
static table of the vehicle's mass (timed separately: once per mass); then the
advices finished over ``--seconds`` of wall time while the vehicle is on the bridge give
the refresh rate, with each advice's duration in the child (request to answer).

Usage: python benchmarks/bench_advice_rate.py [--seconds S] [--config YAML]
"""

import argparse
import os
import platform
import time

import numpy as np

from floating_bridge_twin.analysis.crossing import ClassLimits
from floating_bridge_twin.core.engines import step, warm
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.core.state import equilibrium_state
from floating_bridge_twin.runtime import twin as rt
from floating_bridge_twin.runtime.advice_worker import AdviceWorker
from floating_bridge_twin.runtime.advisor import SpeedAdvisor


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--seconds', type=float, default=8.0)
    ap.add_argument('--config', default='msg_config/reference_50t_coefficients.yaml',
                    help='scenario YAML (default: the coefficient file; the default '
                         'msg_config/reference_50t.yaml is bem water, one prediction at a time)')
    a = ap.parse_args()
    print(f'config {a.config}; machine: {platform.machine()} python '
          f'{platform.python_version()} numpy {np.__version__}; load average '
          f'{os.getloadavg()[0]:.2f}')
    warm.warm_up()
    m = BridgeModel.from_yaml(a.config).replace(vehicle_speed=10.0)
    with AdviceWorker(m) as w:
        adv = SpeedAdvisor(threshold_m=0.05, floor_m_s=rt.ADVICE_FLOOR_M_S,
                           horizon_s=rt.ADVICE_HORIZON_S, lookahead_m=30.0,
                           dt_s=rt.ADVICE_DT_S, worker=w,
                           min_interval_s=rt.ADVICE_PROCESS_INTERVAL_S,
                           max_duty=rt.ADVICE_PROCESS_DUTY, limits=ClassLimits())
        st = equilibrium_state(m, vehicle_x=1.0, vehicle_speed=10.0)
        t0 = time.monotonic()
        while adv.completed < 2:                    # the child builds the static table
            adv.advised_speed(m, st, 10.0, True, 0.0)
            time.sleep(0.01)
            if time.monotonic() - t0 > 300:
                raise SystemExit('no advice within 300 s')
        t_first = time.monotonic() - t0
        st = equilibrium_state(m, vehicle_x=1.0, vehicle_speed=10.0)
        done0, durations, last_req = adv.completed, [], w.submitted_at_s
        t0 = nxt = time.monotonic()
        ticks = 0
        while time.monotonic() - t0 < a.seconds and st.vehicle_x < m.bridge_length:
            for _ in range(10):
                step(m, st)
            n_before = adv.completed
            adv.advised_speed(m, st, st.vehicle_speed, True, 0.0)
            if adv.completed > n_before:
                durations.append(adv._worker_s)
            if w.submitted_at_s != last_req:
                last_req = w.submitted_at_s
            ticks += 1
            nxt += 0.01
            time.sleep(max(nxt - time.monotonic(), 0.0))
        wall = time.monotonic() - t0
        n = adv.completed - done0
    if adv.errors:
        print(f'{adv.errors} failed requests, last: {adv.last_error}')
    d = np.array(durations or [np.nan]) * 1e3
    print(f'first advice (static table built in the child): {t_first:.1f} s')
    print(f'{n} advices in {wall:.2f} s of wall time ({ticks} ticks): {n / wall:.1f} Hz; '
          f'request-to-answer ms median {np.median(d):.1f}, max {d.max():.1f}; '
          f'min interval {rt.ADVICE_PROCESS_INTERVAL_S:g} s, duty {rt.ADVICE_PROCESS_DUTY:g}; '
          f'load average {os.getloadavg()[0]:.2f}')


if __name__ == '__main__':
    main()
