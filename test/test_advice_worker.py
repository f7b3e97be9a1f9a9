"""advice_worker: the speed advice computed in a child process."""

import math
import os
import time

import numpy as np
import pytest
from proc_helpers import sigkill, ros_domain

from floating_bridge_twin.runtime.advice_worker import AdviceWorker
from floating_bridge_twin.core.errors import BridgeTwinError
from floating_bridge_twin.core.model import BridgeModel
from floating_bridge_twin.analysis.prediction import advise
from floating_bridge_twin.runtime.advisor import SpeedAdvisor
from floating_bridge_twin.core.state import equilibrium_state

KW = dict(threshold_m=0.05, floor_m_s=1.0, horizon_s=0.6, lookahead_m=30.0, dt_s=0.004,
          tol_m_s=0.5, margin_m=0.002)


def _wait(worker, timeout_s=60.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        out = worker.poll(0.05)
        if out is not None:
            return out
    raise AssertionError('no answer from the advice worker')


@pytest.fixture(scope='module')
def bridge():
    m = BridgeModel(pontoons=6, vehicle_speed=12.0)
    s = equilibrium_state(m, vehicle_x=5.0, vehicle_speed=12.0, vehicle_mass=50000.0)
    return m, s


def test_worker_gives_the_in_process_advice(bridge):
    """The child runs the same advise() on a pickled copy of the state: its Advice equals
    the one computed in this process field by field (same code, same floats), and the
    state handed over is not modified."""
    m, s = bridge
    q0 = s.q.copy()
    ref = advise(m, s, **KW)
    with AdviceWorker(m) as w:
        assert w.submit(s, **KW)
        assert not w.submit(s, **KW)               # one request in flight at a time
        kind, got = _wait(w)
    assert kind == 'ok'
    assert np.array_equal(s.q, q0)
    for f in ('advised_speed_m_s', 'current_speed_m_s', 'predicted_at_current_m',
              'predicted_at_advised_m', 'feasible', 'evaluations', 'steps', 'state_t_s'):
        assert getattr(got, f) == getattr(ref, f), f
    for a, b in zip(got.predictions, ref.predictions):
        assert np.array_equal(a.node_accumulation_m, b.node_accumulation_m)


def test_bad_request_is_an_error_answer_and_the_worker_goes_on(bridge):
    """A request advise() refuses (a NaN state) comes back as ('error', message naming
    the input) instead of killing the child, which then answers the next request."""
    m, s = bridge
    bad = s.copy()
    bad.q[0] = math.nan
    with AdviceWorker(m) as w:
        w.submit(bad, **KW)
        kind, msg = _wait(w)
        assert kind == 'error' and 'InputError' in msg and 'state' in msg
        w.submit(s, **KW)
        assert _wait(w)[0] == 'ok'


def test_close_is_idempotent_and_the_child_exits_with_its_pipe(bridge):
    """close() twice is fine and stops the child; a child whose parent end of the pipe
    closes (what a SIGKILLed node leaves) exits on its own; submit after close refuses."""
    m, s = bridge
    w = AdviceWorker(m)
    pid = w._proc.pid
    w.close()
    w.close()
    assert not w.alive and w._proc.exitcode is not None
    with pytest.raises(BridgeTwinError):
        w.submit(s, **KW)
    w2 = AdviceWorker(m)
    w2._conn.close()                                # the parent's end goes away
    w2._proc.join(30.0)
    assert w2._proc.exitcode == 0
    assert pid != w2._proc.pid
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


@pytest.mark.serial
def test_speed_advisor_with_a_worker_never_blocks_and_discards_stale_answers(bridge):
    """SpeedAdvisor(worker=...) hands the worker the state and returns at once; the
    finished advice appears in a later tick; an answer to a request made before reset()
    (old thresholds) is dropped, not shown."""
    m, s = bridge
    with AdviceWorker(m) as w:
        adv = SpeedAdvisor(worker=w, **KW)
        t0 = time.perf_counter()
        assert adv.tick(m, s, 0.0) is None
        assert time.perf_counter() - t0 < 0.05 and w.busy
        adv.reset()                                  # the answer in flight is now stale
        t_end = time.monotonic() + 60.0
        while adv.completed == 0 and time.monotonic() < t_end:
            adv.tick(m, s, 0.0)
            time.sleep(0.02)
        assert adv.completed == 1 and w.submitted >= 2 and w.finished >= 2
        assert adv.last.advised_speed_m_s == advise(m, s, **KW).advised_speed_m_s


def test_speed_advisor_holds_its_worker_to_the_duty_and_the_interval(bridge):
    """With max_duty 0.5 a request that took T s lets the next one go only 2 T after it
    was sent, and min_interval_s is a floor: the advisor does not hand the idle worker a
    new state before then, and does once the wait is over."""
    m, s = bridge
    with AdviceWorker(m) as w:
        adv = SpeedAdvisor(worker=w, min_interval_s=0.0, max_duty=0.5, **KW)
        adv._worker_s = 30.0                     # as if the last request took 30 s
        w.submitted_at_s = time.monotonic() - 59.0
        adv.tick(m, s, 0.0)
        assert w.submitted == 0                  # 59 s < 2 x 30 s
        w.submitted_at_s = time.monotonic() - 61.0
        adv.tick(m, s, 0.0)
        assert w.submitted == 1
        _wait(w)
        adv2 = SpeedAdvisor(worker=w, min_interval_s=100.0, max_duty=1.0, **KW)
        w.submitted_at_s = time.monotonic() - 99.0
        adv2.tick(m, s, 0.0)
        assert w.submitted == 1                  # the interval's floor holds


def _children(pid):
    """PIDs whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir('/proc'):
        if d.isdigit():
            try:
                with open(f'/proc/{d}/stat') as f:
                    fields = f.read().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(d))
    return out


@pytest.mark.serial
def test_sigkilled_twin_leaves_no_advice_process(tmp_path):
    """The twin executable (wall clock, inputs from a bag, advice_process true) has its
    advice child (the coefficient file: the test is about the child's exit, not the
    water); SIGKILL the twin and the child, whose pipe has closed, exits by itself
    within a few seconds (no orphan keeps a core busy). The child is usually computing
    at the kill, so this covers its exit on the failed send; the exit on a closed pipe
    while idle is test_close_is_idempotent_and_the_child_exits_with_its_pipe."""
    import signal
    import subprocess
    import sys
    from pathlib import Path
    root = Path(__file__).resolve().parents[1]
    env = dict(os.environ, PYTHONPATH=str(root), ROS_DOMAIN_ID=str(ros_domain()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'floating_bridge_twin.cli', 'twin', '--ros-args',
         '-p', f"input_bag:={root / 'bags' / 'crossing_50t_15ms.mcap'}",
         '-p', f"config:={root / 'msg_config' / 'reference_50t_coefficients.yaml'}"],
        env=env, cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t_end = time.monotonic() + 30.0
        kids = []
        while time.monotonic() < t_end and not kids:
            assert proc.poll() is None, 'twin exited early'
            kids = _children(proc.pid)
            time.sleep(0.1)
        assert kids, 'no advice process under the twin'
        time.sleep(1.0)                     # let it take requests
    finally:
        sigkill(proc)
    assert proc.returncode == -signal.SIGKILL
    t_end = time.monotonic() + 15.0
    alive = kids
    while alive and time.monotonic() < t_end:
        time.sleep(0.1)
        alive = [k for k in alive if os.path.exists(f'/proc/{k}') and
                 open(f'/proc/{k}/stat').read().rsplit(')', 1)[1].split()[0] != 'Z']
    assert not alive, f'advice process(es) {alive} outlived the SIGKILLed twin'
