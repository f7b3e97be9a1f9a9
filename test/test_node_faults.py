"""The twin under faults: stale inputs, bad inputs, a clock that jumps back, a diverging state.

The node runs in this process (private context, random domain, localhost discovery)
under ``use_sim_time``; the test publishes ``/clock`` one tick (10 ms) at a time and
waits for the twin's tick, and publishes the vehicle inputs through real topics, so
each test is deterministic in sim time whatever the machine's load. The twin runs the
reference bridge under the coefficient water (``reference_50t_coefficients.yaml``): the
faults are the node's, and the default bem model costs seconds per start.
"""

import math
import os
import time

import numpy as np
import pytest
from proc_helpers import ros_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
rclpy = pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from geometry_msgs.msg import PointStamped, PoseArray  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from std_msgs.msg import Float64  # noqa: E402

from floating_bridge_twin.core.config import config_dir  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402
from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402

#: the reference bridge under the coefficient water (the default scenario is bem)
COEF_YAML = config_dir() / 'reference_50t_coefficients.yaml'

INPUT_QOS = topic_qos('vehicle/speed')
WARNING_QOS = topic_qos('bridge/wave_warning')

T_START_NS = 1_000_000_000_000
PERIOD_NS = 10_000_000


def _lvl(status) -> int:
    lv = status.level
    return lv[0] if isinstance(lv, (bytes, bytearray)) else int(lv)


class LockStep:
    """The twin and a driver node on a private context; the driver owns /clock."""

    def __init__(self, params=()):
        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=ros_domain())
        self.twin = self.drv = None
        try:
            # lock-step: the advice time-sliced in the ticks, as ros/lockstep.py runs it
            # the reference bridge under the coefficient water (the faults are the node's,
            # not the water's; the default bem model costs seconds per start)
            self.twin = TwinNode(context=self.ctx, parameter_overrides=[
                Parameter('config', value=str(COEF_YAML)),
                Parameter('use_sim_time', value=True),
                Parameter('advice_process', value=False), *params])
            self.drv = rclpy.create_node('fault_driver', context=self.ctx)
            self.ex = SingleThreadedExecutor(context=self.ctx)
            self.ex.add_node(self.twin)
            self.ex.add_node(self.drv)
            self.p_clock = self.drv.create_publisher(Clock, '/clock', 10)
            self.p_speed = self.drv.create_publisher(Float64, 'vehicle/speed', INPUT_QOS)
            self.p_pos = self.drv.create_publisher(PointStamped, 'vehicle/position', INPUT_QOS)
            self.p_mass = self.drv.create_publisher(Float64, 'vehicle/mass', INPUT_QOS)
            self.warnings, self.health, self.poses = [], [], []
            self.drv.create_subscription(DiagnosticArray, 'bridge/wave_warning',
                                         lambda m: self.warnings.append(m.status[0]),
                                         WARNING_QOS)
            self.drv.create_subscription(DiagnosticArray, 'diagnostics',
                                         lambda m: self.health.extend(m.status), 50)
            self.drv.create_subscription(PoseArray, 'bridge/pontoon_poses', self.poses.append,
                                         50)
            self.t_ns = T_START_NS
            self._spin_until(lambda: self.p_clock.get_subscription_count() > 0
                             and self.p_speed.get_subscription_count() > 0, 5.0)
            self._publish_clock(self.t_ns)       # the first tick, at T_START_NS
            self._spin_until(lambda: self.twin.runtime.ticks == 1)
        except Exception:
            self.close()
            raise

    def _spin_until(self, cond, timeout_s=5.0):
        end = time.monotonic() + timeout_s
        while not cond():
            assert time.monotonic() < end, 'timed out waiting'
            self.ex.spin_once(timeout_sec=0.02)

    def _publish_clock(self, t_ns):
        c = Clock()
        c.clock.sec, c.clock.nanosec = divmod(t_ns, 1_000_000_000)
        self.p_clock.publish(c)

    def send(self, speed=None, x=None, mass=None, frame='bridge', stamp_ns=None):
        """Publish inputs now (sim time self.t_ns) and wait until the twin received them."""
        n0 = sum(self.twin.runtime.received.values())
        n = 0
        if mass is not None:
            self.p_mass.publish(Float64(data=float(mass)))
            n += 1
        if speed is not None:
            self.p_speed.publish(Float64(data=float(speed)))
            n += 1
        if x is not None:
            m = PointStamped()
            s = self.t_ns if stamp_ns is None else stamp_ns
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(s, 1_000_000_000)
            m.header.frame_id = frame
            m.point.x = float(x)
            self.p_pos.publish(m)
            n += 1
        self._spin_until(lambda: sum(self.twin.runtime.received.values()) >= n0 + n)

    def tick(self, n=1, feed=None):
        """Advance /clock by n periods, one twin tick each; ``feed(t_s)`` before each."""
        for _ in range(n):
            if feed is not None:
                feed((self.t_ns - T_START_NS) * 1e-9)
            self.t_ns += PERIOD_NS
            k = self.twin.runtime.ticks
            self._publish_clock(self.t_ns)
            self._spin_until(lambda: self.twin.runtime.ticks > k)

    def settle(self):
        """Deliver what is in flight to the driver's subscriptions."""
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            self.ex.spin_once(timeout_sec=0.02)

    def close(self):
        try:
            for n in (self.drv, self.twin):
                if n is not None:
                    n.destroy_node()
        finally:
            if self.ctx.ok():
                rclpy.shutdown(context=self.ctx)


def _vehicle(rig, speed=5.0, x0=-2.0, every=10):
    """Feed a vehicle at constant speed: speed + position every ``every`` ticks."""
    state = {'k': 0}

    def feed(t_s):
        if state['k'] % every == 0:
            rig.send(speed=speed, x=x0 + speed * t_s, mass=50_000.0)
        state['k'] += 1
    return feed


def _kv(status):
    return {v.key: v.value for v in status.values}


def test_stale_inputs_make_the_warning_stale_not_ok():
    """STALE before any input (the vehicle's state unknown); a vehicle fed at 10 Hz for
    1 s: the assessed level; then nothing: once no input came for more than
    stale_after_s (2 s) the wave warning turns STALE (with the stale topics and the level
    the detector assessed), the twin keeps simulating (steps go on), and node health
    says 'stale input'; when inputs come back the warning leaves STALE."""
    rig = LockStep()
    try:
        rig.tick(100, _vehicle(rig))
        rig.settle()
        # the first tick (T_START, before any input): STALE, the vehicle's state unknown
        assert _lvl(rig.warnings[0]) == 3 and 'vehicle state unknown' in rig.warnings[0].message
        assert len(rig.warnings) > 1 and all(_lvl(s) != 3 for s in rig.warnings[1:])
        steps = rig.twin.runtime.state.steps
        rig.tick(180)                          # 1.9 s without inputs: not yet stale
        rig.settle()
        assert _lvl(rig.warnings[-1]) != 3, rig.warnings[-1].message
        rig.tick(30)                           # 2.2 s without inputs
        rig.settle()
        last = rig.warnings[-1]
        assert _lvl(last) == 3, last.message
        kv = _kv(last)
        assert kv['level'] == 'STALE' and 'vehicle/position' in kv['stale_inputs']
        assert kv['assessed_level'] in ('OK', 'WARN', 'ERROR')
        assert last.message.startswith('STALE')
        assert rig.twin.runtime.state.steps == steps + 2100
        assert any('stale input' in h.message for h in rig.health)
        rig.tick(20, _vehicle(rig, x0=20.0))
        rig.settle()
        assert _lvl(rig.warnings[-1]) != 3
    finally:
        rig.close()


def test_bad_inputs_rejected_counted_and_reported():
    """NaN and 60 m/s speeds, a 600 t mass, a position in frame 'map', one 40 m ahead of
    the track, one stamped 5 s in the future and one older than the last fix are each
    rejected, counted under their reason and reported on diagnostics; the vehicle stays
    where the good inputs put it and every published pose stays finite."""
    rig = LockStep()
    try:
        feed = _vehicle(rig, speed=5.0, x0=0.0)
        rig.tick(50, feed)
        rig.send(speed=math.nan)
        rig.send(speed=60.0)
        rig.send(mass=600_000.0)
        rig.send(x=3.0, frame='map')
        rig.send(x=45.0)
        rig.send(x=2.6, stamp_ns=rig.t_ns + 5_000_000_000)
        rig.send(x=1.0, stamp_ns=rig.t_ns - 300_000_000)
        rig.tick(150, feed)                     # diagnostics go out at 1 Hz
        rig.settle()
        c = rig.twin.runtime.guard.counts
        assert c == {('vehicle/speed', 'nonfinite'): 1, ('vehicle/speed', 'out_of_range'): 1,
                     ('vehicle/mass', 'out_of_range'): 1,
                     ('vehicle/position', 'wrong_frame'): 1, ('vehicle/position', 'jump'): 1,
                     ('vehicle/position', 'future_stamp'): 1,
                     ('vehicle/position', 'out_of_order'): 1}, c
        assert rig.twin.runtime.rejected == {'vehicle/speed': 2, 'vehicle/position': 4,
                                     'vehicle/mass': 1}
        kv = _kv([h for h in rig.health if h.name == 'twin: node health'][-1])
        assert kv['vehicle/position_rejected_jump'] == '1'
        assert kv['vehicle/speed_rejected_nonfinite'] == '1'
        assert kv['vehicle/mass_rejected_out_of_range'] == '1'
        assert 'last_rejection' in kv
        e = rig.twin.runtime.tracker.estimate(rig.t_ns)
        assert abs(e.x_m - 5.0 * 2.0) < 0.6 and e.speed_m_s == 5.0 and e.mass_kg == 50_000.0
        for m in rig.poses:
            assert all(math.isfinite(p.position.z) and math.isfinite(p.orientation.w)
                       for p in m.poses)
    finally:
        rig.close()


def test_clock_jump_back_restarts_and_is_counted():
    """/clock going back 1 s restarts the twin from its unloaded equilibrium with no
    vehicle (the stated rule), counts it and reports it on diagnostics."""
    rig = LockStep()
    try:
        rig.tick(100, _vehicle(rig))
        assert rig.twin.runtime.state.steps == 1000
        rig.t_ns -= 1_000_000_000 - PERIOD_NS
        rig._publish_clock(rig.t_ns)     # a ROS timer re-arms one period after a jump back
        rig.settle()
        rig.tick(120)
        rig.settle()
        assert rig.twin.runtime.clock_jumps_back == 1
        assert not rig.twin.runtime.has_vehicle
        assert rig.twin.runtime.state.steps == 1190
        kv = _kv([h for h in rig.health if h.name == 'twin: node health'][-1])
        assert kv['clock_jumps_back'] == '1'
    finally:
        rig.close()


def test_numerical_guard_reports_records_and_restarts(tmp_path):
    """A broken state (an infinite heave velocity put into the twin's state) makes the
    core's step raise NumericalError; the node publishes and records an ERROR diagnostic
    holding that state (q, dq), restarts from the unloaded equilibrium at the same time,
    keeps stepping, never publishes a non-finite pose, and its health is ERROR."""
    from floating_bridge_twin.io.mcap_read import read_messages
    from floating_bridge_twin.core.state import equilibrium_state
    rec = tmp_path / 'num.mcap'
    rig = LockStep([Parameter('record_path', value=str(rec))])
    try:
        rig.tick(50, _vehicle(rig))
        rig.twin.runtime.state.dq[0] = math.inf
        bad_dq = rig.twin.runtime.state.dq.copy()
        steps = rig.twin.runtime.state.steps
        rig.tick(1)
        assert rig.twin.runtime.numerical_errors == 1
        assert rig.twin.runtime.state.steps == steps           # the failed tick did no step
        np.testing.assert_array_equal(rig.twin.runtime.state.q, equilibrium_state(rig.twin.model).q)
        rig.tick(120, _vehicle(rig, x0=0.0))
        rig.settle()
        assert rig.twin.runtime.state.steps == steps + 1210    # caught up and went on
        assert rig.twin.runtime.state.is_finite()
        err = [h for h in rig.health if h.name == 'twin: numerical health']
        assert len(err) == 1 and _lvl(err[0]) == 2
        dq = np.array([float(v) for v in _kv(err[0])['dq'].split(',')])
        np.testing.assert_array_equal(dq, bad_dq)
        node_health = [h for h in rig.health if h.name == 'twin: node health']
        assert _lvl(node_health[-1]) == 2 and 'numerical error' in node_health[-1].message
        for m in rig.poses:
            assert all(math.isfinite(p.position.z) and math.isfinite(p.orientation.y)
                       for p in m.poses)
    finally:
        rig.close()
    recorded = [m for m in read_messages(rec, '/diagnostics')
                if m.message.status[0].name == 'twin: numerical health']
    assert len(recorded) == 1
    kv = {v.key: v.value for v in recorded[0].message.status[0].values}
    np.testing.assert_array_equal(np.array([float(v) for v in kv['dq'].split(',')]), bad_dq)
