"""Launch-free integration tests of the ``twin`` node (real rclpy, in this process).

Each test makes a private ``rclpy.Context`` with the twin and a test node
(``proc_helpers.TwinContext``) on a SingleThreadedExecutor, spins
for a bounded wall time and tears everything down in ``finally``. Discovery is
kept on this machine on a random domain id (set before the first init).

The twin runs the reference bridge under the coefficient water (``COEF``:
``reference_50t_coefficients.yaml``): these tests are about the node (rates, stalls,
recording, parameters, inputs) and need only a bridge, the coefficient step is a third of
the default bem step, and a bem model builds its memory realisation in every process
(seconds under load), so their time limits measure the node, not the water model. The
node's default scenario (bem) is run by test_node_cli.py's README pair and the demo test
(test_node_recording.py), which checks that it is bem.
"""

import math
import os
import statistics
import time

import pytest
from proc_helpers import TwinContext, ros_domain
from offline_helpers import offline_q

os.environ['ROS_DOMAIN_ID'] = str(ros_domain())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from geometry_msgs.msg import PointStamped, PoseArray  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from floating_bridge_twin.core.config import config_dir  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402
from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402

#: the reference bridge under the coefficient water (the default scenario is bem)
COEF_YAML = config_dir() / 'reference_50t_coefficients.yaml'
COEF = Parameter('config', value=str(COEF_YAML))

INPUT_QOS = topic_qos('vehicle/speed')
WARNING_QOS = topic_qos('bridge/wave_warning')


class Rig(TwinContext):
    """A private context with the twin node and a test node ``test`` (publishers,
    subscribers), spun by :meth:`spin_for`."""

    def __init__(self, parameter_overrides=()):
        overrides = list(parameter_overrides)
        if not any(p.name == 'config' for p in overrides):
            overrides.insert(0, COEF)
        super().__init__(TwinNode, overrides, peer_name='twin_test')
        self.test = self.peer

    def spin_for(self, seconds, every=None, period=0.1):
        """Spin for ``seconds`` of wall time; call ``every(elapsed)`` each ``period`` s."""
        t0 = time.monotonic()
        nxt = t0
        while True:
            now = time.monotonic()
            if now - t0 >= seconds:
                break
            if every is not None and now >= nxt:
                every(now - t0)
                nxt += period
            self.executor.spin_once(timeout_sec=0.01)


def _drive(rig, speed, mass, start_x):
    """A feeder: vehicle/speed at 10 Hz and vehicle/position at 10 Hz (stamped, frame bridge)
    for a vehicle moving at constant ``speed`` from ``start_x``; mass once per second."""
    p_speed = rig.test.create_publisher(Float64, 'vehicle/speed', INPUT_QOS)
    p_pos = rig.test.create_publisher(PointStamped, 'vehicle/position', INPUT_QOS)
    p_mass = rig.test.create_publisher(Float64, 'vehicle/mass', INPUT_QOS)
    clock = rig.test.get_clock()
    state = {'n': 0, 't0': None}

    def feed(_elapsed):
        # time since the feeder's first call (not since the spin_for call: a loop of
        # spin_for calls must not send the vehicle back to start_x, a rejected jump)
        now = time.monotonic()
        state['t0'] = now if state['t0'] is None else state['t0']
        msg = PointStamped()
        msg.header.stamp = clock.now().to_msg()
        msg.header.frame_id = 'bridge'
        msg.point.x = start_x + speed * (now - state['t0'])
        p_speed.publish(Float64(data=float(speed)))
        p_pos.publish(msg)
        if mass is not None and state['n'] % 10 == 0:
            p_mass.publish(Float64(data=float(mass)))
        state['n'] += 1
    return feed


@pytest.mark.serial
def test_poses_at_configured_rate():
    """Fed by a test publisher (speed + position), the node publishes PoseArrays of N
    finite pontoon poses in frame 'bridge' at rate_hz (100 Hz: median stamp interval
    within 10 %, and at least half the poses of ~3 s)."""
    rig = Rig()
    try:
        got = []
        rig.test.create_subscription(PoseArray, 'bridge/pontoon_poses',
                                     lambda m: got.append((time.monotonic(), m)), 50)
        feed = _drive(rig, 3.0, 50000.0, -2.0)
        rig.spin_for(1.0, feed)                      # discovery, warm-up
        n0 = len(got)
        t0 = time.monotonic()
        rig.spin_for(3.0, feed)
        rate = (len(got) - n0) / (time.monotonic() - t0)
        # the period from the header stamps' median interval (a vCPU stall swallows timer
        # periods: it moves the mean rate over 3 s, not the median)
        stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for _, m in got[n0:]]
        period_s = statistics.median(b - a for a, b in zip(stamps, stamps[1:]))
        N = rig.twin.model.pontoons
        assert got, 'no poses received'
        for _, m in got[-50:]:
            assert m.header.frame_id == 'bridge'
            assert len(m.poses) == N
            for p in m.poses:
                vals = (p.position.x, p.position.y, p.position.z, p.orientation.x,
                        p.orientation.y, p.orientation.z, p.orientation.w)
                assert all(math.isfinite(v) for v in vals)
                assert abs(math.hypot(p.orientation.y, p.orientation.w) - 1.0) < 1e-9
        assert 0.009 <= period_s <= 0.011, f'pose period {period_s * 1e3:.2f} ms, expected 10'
        assert rate >= 50.0, f'pose rate {rate:.1f} Hz over 3 s, expected about 100 Hz'
        print(f'pose rate {rate:.1f} Hz, mean step {rig.twin.runtime.mean_step_us:.0f} us, '
              f'overruns {rig.twin.runtime.stats.overruns}')
    finally:
        rig.close()


@pytest.mark.serial
def test_advice_from_the_child_process_under_the_wall_clock():
    """Wall clock, advice_process true (the default): the speed advice comes from the
    child process (diagnostics: advice_process 'running', advice_completed >= 1) and
    reaches bridge/wave_warning (advice_available true, with an advised speed) within
    a few seconds of a 50 t vehicle at 12 m/s entering; destroying the node stops the
    child. With advice_process false the advice stays in the tick (no child)."""
    rig = Rig()
    try:
        warnings, diags = [], []
        rig.test.create_subscription(DiagnosticArray, 'bridge/wave_warning',
                                     lambda m: warnings.append(m.status[0]), WARNING_QOS)
        rig.test.create_subscription(DiagnosticArray, 'diagnostics',
                                     lambda m: diags.append(m.status[0]), 10)
        w = rig.twin.runtime.advisor.worker
        assert w is not None and w.alive
        feed = _drive(rig, 12.0, 50000.0, 2.0)
        t_end = time.monotonic() + 30.0
        while time.monotonic() < t_end and not (
                rig.twin.runtime.advisor.completed >= 1 and warnings and
                {kv.key: kv.value for kv in warnings[-1].values}.get('advice_available')
                == 'True'):
            rig.spin_for(0.5, feed)
        kv = {k.key: k.value for k in warnings[-1].values}
        adv = rig.twin.runtime.advisor
        assert kv.get('advice_available') == 'True', (
            kv, adv.completed, adv.errors, adv.last_error, adv.worker.submitted,
            adv.worker.finished, adv.worker.busy, adv._discard, adv._worker_s,
            time.monotonic() - adv.worker.submitted_at_s, rig.twin.runtime.state.vehicle_x,
            rig.twin.runtime.has_vehicle)
        assert float(kv['predicted_accumulation_m']) >= 0.0
        rig.spin_for(1.2, feed)
        hk = {k.key: k.value for k in diags[-1].values}
        assert hk['advice_process'] == 'running' and int(hk['advice_completed']) >= 1, hk
        assert hk['advice_errors'] == '0'
    finally:
        rig.close()
    w._proc.join(10.0)
    assert not w._proc.is_alive()
    rig = Rig([Parameter('advice_process', value=False)])
    try:
        assert rig.twin.runtime.advisor.worker is None and rig.twin.runtime.advisor.worker is None
    finally:
        rig.close()


def _max_level(speed, mass, start_x, sim_seconds, factor=0.4):
    """Run the twin under use_sim_time with a /clock this test publishes at ``factor`` x
    real time (so the core keeps up on a loaded machine), feeding a vehicle at constant
    speed stamped in sim time; return the highest non-STALE warning level and the largest
    accumulation seen."""
    from rosgraph_msgs.msg import Clock
    rig = Rig([Parameter('use_sim_time', value=True)])
    try:
        levels = []
        rig.test.create_subscription(DiagnosticArray, 'bridge/wave_warning',
                                     lambda m: levels.append(m.status[0]), WARNING_QOS)
        p_clock = rig.test.create_publisher(Clock, '/clock', 10)
        p_speed = rig.test.create_publisher(Float64, 'vehicle/speed', INPUT_QOS)
        p_pos = rig.test.create_publisher(PointStamped, 'vehicle/position', INPUT_QOS)
        p_mass = rig.test.create_publisher(Float64, 'vehicle/mass', INPUT_QOS)
        t_start_ns = 1_000_000_000_000
        last = {'input': None}

        def tick(elapsed):
            sim = max(elapsed - 1.0, 0.0) * factor      # 1 s of discovery at t = start
            t_ns = t_start_ns + int(sim * 1e9)
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
            p_clock.publish(c)
            if last['input'] is None or t_ns - last['input'] >= 100_000_000:
                last['input'] = t_ns
                msg = PointStamped()
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 1_000_000_000)
                msg.header.frame_id = 'bridge'
                msg.point.x = start_x + speed * sim
                p_mass.publish(Float64(data=float(mass)))
                p_speed.publish(Float64(data=float(speed)))
                p_pos.publish(msg)
        rig.spin_for(1.0 + sim_seconds / factor, tick, period=0.005)
        assert levels, 'no wave warning received'
        assert rig.twin.runtime.state.t >= 0.9 * sim_seconds, rig.twin.runtime.state.t
        acc = max(float({kv.key: kv.value for kv in s.values}['accumulation_m'])
                  for s in levels)
        # STALE (3) is not a wave level: the first ticks, before the first fix is taken,
        # are STALE by design (vehicle state unknown); the highest assessed level counts
        fresh = [s for s in levels if _level(s) != DiagnosticStatus.STALE[0]]
        assert fresh, 'only STALE warnings'
        return max(_level(s) for s in fresh), acc, rig.twin
    finally:
        rig.close()


def _level(status):
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


def test_warning_rises_for_fast_heavy_and_stays_ok_for_slow_light():
    """Under use_sim_time (/clock from the test): 50 t at 15 m/s entering the bridge raises
    the wave warning above OK (WARN at the default 0.05 m) within 4 s; 5 t at 1 m/s over
    3 s stays OK. (Offline, the largest accumulation ahead is ~0.069 m for the first and
    ~0.027 m for a full slow light crossing.)"""
    level, acc, tw = _max_level(15.0, 50000.0, -3.0, 4.0)
    print(f'fast heavy: level {level}, accumulation {acc:.4f} m, sim {tw.runtime.state.t:.2f} s')
    assert level >= _level(DiagnosticStatus(level=DiagnosticStatus.WARN)), \
        f'fast heavy: level {level}, max accumulation {acc:.4f} m'
    level, acc, tw = _max_level(1.0, 5000.0, -1.0, 3.0)
    print(f'slow light: level {level}, accumulation {acc:.4f} m, sim {tw.runtime.state.t:.2f} s')
    assert level == _level(DiagnosticStatus(level=DiagnosticStatus.OK)), \
        f'slow light: level {level}, max accumulation {acc:.4f} m'


def test_recording_has_every_topic(tmp_path):
    """With record_path in tmp_path, after the node ran and was destroyed, rosbags'
    AnyReader reads every input and output topic with counts > 0 and monotonic log times,
    and the parameters and model are in the metadata."""
    from rosbags.highlevel import AnyReader
    from pathlib import Path
    path = tmp_path / 'run.mcap'
    rig = Rig([Parameter('record_path', value=str(path))])
    try:
        feed = _drive(rig, 5.0, 50000.0, 0.0)
        rig.spin_for(2.5, feed)
    finally:
        rig.close()
    assert path.exists()
    with AnyReader([Path(path)]) as reader:
        counts = {c.topic: 0 for c in reader.connections}
        last = {}
        for conn, t, _raw in reader.messages():
            counts[conn.topic] += 1
            assert t >= last.get(conn.topic, 0), f'{conn.topic} not monotonic'
            last[conn.topic] = t
    # bridge/advised_speed is not among them: nothing goes out on it before the first
    # advice has been computed (crossing classes, README), which a run this short may
    # not reach
    expected = {'/vehicle/speed', '/vehicle/position', '/vehicle/mass',
                '/bridge/pontoon_poses', '/bridge/node_displacements', '/bridge/markers',
                '/bridge/wave_warning', '/diagnostics'}
    assert expected <= set(counts), sorted(counts)
    for t in expected:
        assert counts[t] > 0, f'{t}: no messages ({counts})'
    from floating_bridge_twin.io.mcap_read import read_metadata
    meta = read_metadata(path)
    assert meta['floating_bridge_twin.parameters']['record_path'] == str(path)
    assert meta['floating_bridge_twin.model']['bridge.pontoons'] == '15'


def test_bad_parameter_rejected_old_value_kept():
    """Setting rate_hz = -5 or warn >= error is rejected with a reason and the old values
    stay; a valid change is accepted; the read-only 'config' cannot be changed."""
    rig = Rig()
    try:
        tw = rig.twin
        res = tw.set_parameters([Parameter('rate_hz', value=-5.0)])[0]
        assert not res.successful and 'rate_hz' in res.reason
        assert tw.get_parameter('rate_hz').value == 100.0
        res = tw.set_parameters([Parameter('warn_accumulation_m', value=0.2)])[0]
        assert not res.successful and 'error_accumulation_m' in res.reason
        assert tw.get_parameter('warn_accumulation_m').value == 0.05
        res = tw.set_parameters([Parameter('vehicle_mass', value=float('nan'))])[0]
        assert not res.successful
        res = tw.set_parameters([Parameter('config', value='/tmp/other.yaml')])[0]
        assert not res.successful
        res = tw.set_parameters([Parameter('lookahead_m', value=40.0)])[0]
        assert res.successful and tw.runtime.detector.lookahead_m == 40.0
    finally:
        rig.close()


def _sim_clock_feeder(rig, factor, t_start_ns=1_000_000_000_000, warmup_s=1.0):
    from rosgraph_msgs.msg import Clock
    p_clock = rig.test.create_publisher(Clock, '/clock', 10)

    def tick(elapsed):
        t_ns = t_start_ns + int(max(elapsed - warmup_s, 0.0) * factor * 1e9)
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
        p_clock.publish(c)
    return tick


def test_input_bag_matches_offline_simulate_to_the_step():
    """With input_bag = bags/crossing_50t_15ms.mcap (under use_sim_time), the node's
    coordinates after K steps equal an offline simulate() of the same inputs (the same
    VehicleTracker rule queried at the same step times) to the last bit."""
    import numpy as np
    from pathlib import Path
    bag = Path(__file__).resolve().parent.parent / 'bags' / 'crossing_50t_15ms.mcap'
    rig = Rig([Parameter('use_sim_time', value=True), Parameter('input_bag', value=str(bag))])
    try:
        # /clock at 0.25x real time: a stall of the test process would have to last 2 s
        # before the node (backlog above MAX_LAG_S) drops a step
        tick = _sim_clock_feeder(rig, 0.25)
        rig.spin_for(1.0 + 3.5 / 0.25, tick, period=0.005)
        tw = rig.twin
        assert tw.runtime.dropped_steps == 0
        steps, t0, offset = tw.runtime.state.steps, tw.runtime.t0_ns, tw.runtime.bag_offset_ns
        q_node = tw.runtime.state.q.copy()
        vmass = tw.get_parameter('vehicle_mass').value
        model = tw.model
    finally:
        rig.close()
    assert steps > 3000 and offset is not None
    np.testing.assert_array_equal(offline_q(bag, model, vmass, steps, t0, offset), q_node)


def _stall_once(rig, at_s, stall_s):
    """A timer on the test node (same executor as the twin) that sleeps ``stall_s`` once,
    ``at_s`` after it is made: the twin's timer cannot run meanwhile."""
    state = {'done': False, 'ticks_before': None}

    def cb():
        if not state['done']:
            state['done'] = True
            state['ticks_before'] = rig.twin.runtime.ticks
            time.sleep(stall_s)
    rig.test.create_timer(at_s, cb)
    return state


@pytest.mark.serial
def test_stall_is_caught_up_not_dropped_and_bag_run_stays_exact():
    """A 60 ms stall of the executor (a callback that sleeps once) on a wall-clock twin
    reading bags/crossing_50t_15ms.mcap: no step is dropped, the backlog is carried and
    caught up (the lag after the stall falls back below one period within 20 ticks, and
    the simulation ends where the clock is), and the coordinates still equal the
    offline simulate() of the same inputs to the bit (no time shift)."""
    import numpy as np
    from pathlib import Path
    bag = Path(__file__).resolve().parent.parent / 'bags' / 'crossing_50t_15ms.mcap'
    rig = Rig([Parameter('input_bag', value=str(bag))])
    try:
        tw = rig.twin
        period_ms = 1e3 / tw.get_parameter('rate_hz').value
        stall = _stall_once(rig, 1.5, 0.060)
        lags = []                       # (tick count, lag at its end, ms), once per tick

        def watch(_elapsed):
            if not lags or lags[-1][0] != tw.runtime.ticks:
                lags.append((tw.runtime.ticks, tw.runtime.stats.lag_ms))
        rig.spin_for(3.0, watch, period=0.001)
        assert stall['done']
        assert tw.runtime.dropped_steps == 0
        after = [lag for k, lag in lags if k > stall['ticks_before']]
        assert after and max(after) > period_ms, 'the stall left no lag to catch up'
        i = int(np.argmax(after))
        assert min(after[i:i + 20]) < period_ms, after[i:i + 20]
        assert tw.runtime.stats.late_ticks >= 1 and tw.runtime.stats.max_lag_ms >= max(after)
        steps, t0, offset = tw.runtime.state.steps, tw.runtime.t0_ns, tw.runtime.bag_offset_ns
        q_node = tw.runtime.state.q.copy()
        vmass = tw.get_parameter('vehicle_mass').value
        model = tw.model
        kv = dict(tw.runtime.health(tw.get_clock().now().nanoseconds).values)
        assert int(kv['late_ticks']) == tw.runtime.stats.late_ticks and int(kv['dropped_steps']) == 0
        assert float(kv['tick_time_p99_us']) >= float(kv['tick_time_p50_us']) > 0.0
    finally:
        rig.close()
    assert steps > 2000
    np.testing.assert_array_equal(offline_q(bag, model, vmass, steps, t0, offset), q_node)


@pytest.mark.serial
def test_stall_longer_than_max_lag_drops_and_counts_an_overrun():
    """A stall longer than runtime.twin.MAX_LAG_S (0.7 s against 0.5 s) is not caught up: the
    backlog beyond one period is dropped once (dropped_steps, an overrun, logged in
    overrun_ticks_ns), and the twin is live again afterwards (lag below one period)."""
    from floating_bridge_twin.runtime import tick_stats
    from floating_bridge_twin.runtime import twin as twin_mod
    rig = Rig()
    try:
        tw = rig.twin
        period_ms = 1e3 / tw.get_parameter('rate_hz').value
        assert twin_mod.MAX_LAG_S < 0.7
        stall = _stall_once(rig, 1.0, 0.7)
        lags = []

        def watch(_elapsed):
            if not lags or lags[-1][0] != tw.runtime.ticks:
                lags.append((tw.runtime.ticks, tw.runtime.stats.lag_ms))
        rig.spin_for(2.5, watch, period=0.001)
        assert stall['done']
        dt_s = tw.model.dt
        assert tw.runtime.dropped_steps * dt_s >= 0.7 - twin_mod.MAX_LAG_S - 0.05
        assert tw.runtime.stats.overruns >= 1 and len(tw.runtime.stats.overrun_ticks_ns()) == min(tw.runtime.stats.overruns,
                                                                      tick_stats.OVERRUN_LOG)
        assert min(lag for k, lag in lags[-20:]) < period_ms
    finally:
        rig.close()


def test_player_drives_twin_with_clock():
    """The `play` node (BagPlayer, rate 0.5) publishes a bag's vehicle topics and /clock;
    a twin with use_sim_time follows /clock, receives every topic and puts the vehicle
    where the bag says (x within 1 m of the last position published)."""
    from pathlib import Path
    from floating_bridge_twin.ros.player import BagPlayer
    bag = Path(__file__).resolve().parent.parent / 'bags' / 'crossing_50t_15ms.mcap'
    rig = Rig([Parameter('use_sim_time', value=True)])
    player = None
    try:
        player = BagPlayer(str(bag), rate=0.5, context=rig.ctx)
        rig.executor.add_node(player)
        rig.spin_for(4.0)
        tw = rig.twin
        assert all(v > 0 for v in player.published.values()), player.published
        assert tw.runtime.received['vehicle/speed'] > 0 and tw.runtime.received['vehicle/position'] > 0
        assert tw.runtime.received['vehicle/mass'] > 0
        assert sum(tw.runtime.rejected.values()) == 0
        now = tw.get_clock().now().nanoseconds
        assert abs(now - player.clock_ns()) < 0.2e9
        e = tw.runtime.tracker.estimate(now)
        assert e.has_position and e.mass_kg == 50000.0
        assert tw.runtime.state.steps > 1000
    finally:
        if player is not None:
            player.destroy_node()
        rig.close()


@pytest.mark.serial
def test_separate_processes_play_then_sigterm(tmp_path):
    """`floating-bridge-twin twin` (via the CLI module) and the `play` executable run as
    separate processes on this test's random domain: the twin follows play's /clock,
    records, and on SIGTERM finishes the MCAP cleanly (rosbags reads it; every input
    and output topic is there; exit status 0)."""
    import signal
    import subprocess
    import sys
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    root = Path(__file__).resolve().parent.parent
    rec = tmp_path / 'proc.mcap'
    env = dict(os.environ, PYTHONPATH=str(root))
    log = open(tmp_path / 'twin.log', 'w+b')
    twin = subprocess.Popen(
        [sys.executable, '-m', 'floating_bridge_twin.cli', 'twin', '--ros-args',
         '--params-file', str(root / 'msg_config' / 'twin_params.yaml'),
         '-p', 'use_sim_time:=true', '-p', f'record_path:={rec}', '-p', f'config:={COEF_YAML}'],
        env=env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    play = None
    try:
        # the twin is up (its start line) before play starts: on a loaded machine the
        # start-up can take seconds, and a SIGTERM during it is a clean stop, unrecorded
        end = time.monotonic() + 60.0
        while b'pontoons, dt' not in (tmp_path / 'twin.log').read_bytes():
            assert twin.poll() is None and time.monotonic() < end, \
                (tmp_path / 'twin.log').read_text()
            time.sleep(0.1)
        play = subprocess.Popen(
            [sys.executable, '-c', 'import sys; from floating_bridge_twin.ros.player import main; '
             'sys.exit(main(sys.argv))', str(root / 'bags' / 'crossing_50t_15ms.mcap'),
             '--rate', '0.5'], env=env, cwd=tmp_path,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        time.sleep(8.0)
        assert twin.poll() is None, (tmp_path / 'twin.log').read_text()
        twin.send_signal(signal.SIGTERM)
        twin.wait(timeout=15)
        out = (tmp_path / 'twin.log').read_text()
        assert twin.returncode == 0, out
    finally:
        for p in (twin, play):
            if p is not None and p.poll() is None:
                p.kill()
                p.communicate()
        log.close()
    assert 'recording finished' in out, out
    with AnyReader([rec]) as reader:
        counts = {}
        t_poses = []
        for conn, _t, _raw in reader.messages():
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
            if conn.topic == '/bridge/pontoon_poses':
                t_poses.append(_t)
    for t in ('/vehicle/speed', '/vehicle/position', '/vehicle/mass', '/bridge/pontoon_poses',
              '/bridge/node_displacements', '/bridge/markers', '/bridge/wave_warning',
              '/diagnostics'):
        assert counts.get(t, 0) > 0, (t, counts, out)
    # bridge/advised_speed only once the first advice is computed (none may come in a
    # 3 s run): test_node_recording holds its count to the warnings that carry one
    # 100 Hz of sim time over the recorded span after its first 0.5 s (how much of the
    # bag is played depends on discovery, up to ~3 s on a loaded machine)
    # (median interval: a vCPU stall makes the sim-time timer skip periods, which moves
    # the mean rate, not the median; and at least half the ticks of the span)
    t_poses = [t for t in t_poses if t >= t_poses[0] + 500_000_000]
    span_s = (t_poses[-1] - t_poses[0]) * 1e-9
    period_ms = statistics.median(b - a for a, b in zip(t_poses, t_poses[1:])) * 1e-6
    assert span_s > 1.0 and 9.0 <= period_ms <= 11.0, (span_s, period_ms, counts)
    assert len(t_poses) - 1 >= 50.0 * span_s, (len(t_poses), span_s)


def test_conversions_match_kinematics():
    """ros/convert.py (no spinning): pose i is M_0k applied to the centroid, its quaternion's
    rotation matrix is M_0k's rotation (about y by theta_k); displacements have N+1 values
    with layout label 'node'; markers hold N cubes, the water line and the vehicle."""
    import numpy as np
    from floating_bridge_twin.ros import convert as rc
    from floating_bridge_twin.core.config import config_dir
    from floating_bridge_twin.core.kinematics import kinematics
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    m = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml')
    st = equilibrium_state(m)
    rng = np.random.default_rng(3)
    q = st.q + rng.normal(0, 0.02, st.q.shape)
    kin = kinematics(q, np.zeros_like(q), m.pontoon_length)
    pa = rc.pontoon_poses(m, q, 1_500_000_000)
    assert pa.header.frame_id == 'bridge' and pa.header.stamp.sec == 1
    c = np.append(m.centroid_in_pontoon, 1.0)
    for k, p in enumerate(pa.poses):
        w = kin.M_0k[k] @ c
        np.testing.assert_allclose([p.position.x, p.position.y, p.position.z], w[:3],
                                   atol=1e-12)
        x, y, z, qw = p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w
        R = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * qw), 2 * (x * z + y * qw)],
                      [2 * (x * y + z * qw), 1 - 2 * (x * x + z * z), 2 * (y * z - x * qw)],
                      [2 * (x * z - y * qw), 2 * (y * z + x * qw), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(R, kin.M_0k[k][:3, :3], atol=1e-12)
    d = rc.displacements_msg(m, q)
    assert d.layout.dim[0].label == 'node' and d.layout.dim[0].size == m.pontoons + 1
    assert len(d.data) == m.pontoons + 1
    mk = rc.markers_msg(m, q, 20.0, True, 0)
    ns = [x.ns for x in mk.markers]
    assert ns.count('pontoons') == m.pontoons and 'water' in ns and 'vehicle' in ns


def test_detector_hysteresis():
    """WaveDetector: rises to WARN at warn_m and ERROR at error_m; falls back only below
    80 % of the threshold of its level; only nodes within lookahead ahead count."""
    import numpy as np
    from floating_bridge_twin.analysis.detector import ERROR, OK, WARN
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    from floating_bridge_twin.runtime.wave_detector import WaveDetector
    m = BridgeModel(pontoons=4, hinge_play=None)
    q0 = equilibrium_state(m).q
    det = WaveDetector(0.05, 0.15, 30.0)
    stops = np.zeros(3)

    def lvl(h, x=-1.0):
        q = q0.copy()
        q[0] += h                      # lift the whole bridge by h (all nodes)
        return det.update(m, q, stops, x, True).level
    assert [lvl(h) for h in (0.0, 0.0501, 0.041, 0.039, 0.1501, 0.121, 0.119, 0.039)] == \
        [OK, WARN, WARN, OK, ERROR, ERROR, WARN, OK]
    assert lvl(0.2, x=100.0) == OK            # vehicle past every node: nothing ahead
    a = det.update(m, q0 + np.r_[0.06, np.zeros(4)], stops, 0.0, True)
    assert a.accumulation_x_m > 0.0 and abs(a.accumulation_m - 0.06) < 1e-12
