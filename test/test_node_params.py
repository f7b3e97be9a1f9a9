"""The node's parameters: descriptors with ranges and units (read back over the parameter
service, as ``ros2 param describe`` does), refused start values, and the on-set (checks)
/ post-set (side effects) split."""

import math
import os
import time

import pytest
from proc_helpers import ros_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
rclpy = pytest.importorskip('rclpy')

from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.parameter_client import AsyncParameterClient  # noqa: E402

from floating_bridge_twin.core.errors import InputError  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402
from floating_bridge_twin.runtime.params import PARAMS  # noqa: E402


@pytest.fixture
def rig():
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    nodes = []
    try:
        twin = TwinNode(context=ctx, parameter_overrides=[
            Parameter('advice_process', value=False), Parameter('use_sim_time', value=True)])
        nodes.append(twin)
        client_node = rclpy.create_node('param_client', context=ctx)
        nodes.append(client_node)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(twin)
        ex.add_node(client_node)
        yield ctx, twin, client_node, ex
    finally:
        for n in nodes:
            n.destroy_node()
        rclpy.shutdown(context=ctx)


def _spin_until(ex, cond, timeout_s=10.0):
    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, 'timed out'
        ex.spin_once(timeout_sec=0.05)


def test_descriptors_carry_ranges_units_and_read_only(rig):
    """Over the parameter service every parameter's descriptor has its description with
    the unit in brackets, 'unit: ...' as additional constraint, read_only as declared, and
    numbers their FloatingPointRange (doubles) or IntegerRange (ints) equal to the
    runtime/params.py table; strings and bools have no range."""
    _ctx, twin, client_node, ex = rig
    client = AsyncParameterClient(client_node, 'twin')
    _spin_until(ex, lambda: client.services_are_ready())
    fut = client.describe_parameters([p.name for p in PARAMS])
    _spin_until(ex, fut.done)
    got = {d.name: d for d in fut.result().descriptors}
    assert set(got) == {p.name for p in PARAMS}
    for p in PARAMS:
        d = got[p.name]
        assert d.read_only == p.read_only, p.name
        if p.unit:
            assert d.description.endswith(f'[{p.unit}]') and d.additional_constraints == \
                f'unit: {p.unit}', (p.name, d.description)
        if p.lo is None:
            assert not d.floating_point_range and not d.integer_range, p.name
        elif isinstance(p.default, int):
            r = d.integer_range[0]
            assert (r.from_value, r.to_value, r.step) == (p.lo, p.hi, 0) and \
                not d.floating_point_range, p.name
        else:
            r = d.floating_point_range[0]
            assert (r.from_value, r.to_value, r.step) == (p.lo, p.hi, 0.0), p.name
    rate = got['rate_hz'].floating_point_range[0]
    assert (rate.from_value, rate.to_value) == (0.0, 1000.0)
    assert (got['input_depth'].integer_range[0].from_value,
            got['input_depth'].integer_range[0].to_value) == (1, 100_000)
    assert got['lookahead_m'].floating_point_range[0].to_value == math.inf
    assert twin.describe_parameter('markers_hz').floating_point_range[0].to_value == 100.0


@pytest.mark.parametrize('name,value', [('rate_hz', -5.0), ('rate_hz', 2000.0),
                                        ('markers_hz', 0.0), ('vehicle_mass', 600_000.0),
                                        ('input_depth', 0), ('rate_hz', 'fast'),
                                        ('input_depth', 10.5)])
def test_bad_start_value_is_an_input_error_naming_the_parameter(name, value):
    """A start value outside the range (refused by rclpy from the descriptor, or by the
    node's own rule for open ends) or of the wrong type is an InputError naming it."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    try:
        with pytest.raises(InputError, match=name):
            TwinNode(context=ctx, parameter_overrides=[Parameter(name, value=value)])
    finally:
        rclpy.shutdown(context=ctx)


def test_integer_start_value_of_a_double_is_taken_as_the_double():
    """`-p rate_hz:=50` and `rate_hz: 100` in a params file reach the node as INTEGER
    overrides: they start the node with the double (50.0 Hz: a 20 ms timer), logged in one
    line, not an rclpy type error; an integer outside the range is still refused by it
    (rate_hz 5000), and a later set of an integer is refused by rclpy with a reason."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain(),
               args=['twin', '--ros-args', '-p', 'rate_hz:=50', '-p', 'vehicle_mass:=40000',
                     '-p', 'advice_process:=false'])
    try:
        twin = TwinNode(context=ctx)
        try:
            p = twin.get_parameter('rate_hz')
            assert p.type_ == Parameter.Type.DOUBLE and p.value == 50.0
            assert twin.runtime.period_s == 0.02 and twin.runtime.p['vehicle_mass'] == 40000.0
            res = twin.set_parameters([Parameter('rate_hz', value=60)])[0]
            assert not res.successful and twin.get_parameter('rate_hz').value == 50.0
        finally:
            twin.destroy_node()
        with pytest.raises(InputError, match='rate_hz'):
            TwinNode(context=ctx, parameter_overrides=[Parameter('rate_hz', value=5000)])
    finally:
        rclpy.shutdown(context=ctx)


def test_on_set_checks_and_post_set_applies(rig):
    """A change rclpy's range refuses (rate_hz 2000) or the node's rule refuses (warn >=
    error) is rejected with a reason and changes nothing; an accepted change reaches the
    twin only after it is set (post-set): lookahead_m at once, rate_hz at the next tick,
    which remakes the timer with the new period."""
    _ctx, twin, _client, ex = rig
    rt = twin.runtime
    res = twin.set_parameters([Parameter('rate_hz', value=2000.0)])[0]
    assert not res.successful and 'rate_hz' in res.reason and rt.p['rate_hz'] == 100.0
    res = twin.set_parameters([Parameter('warn_accumulation_m', value=0.2)])[0]
    assert not res.successful and 'error_accumulation_m' in res.reason
    assert rt.detector.warn_m == 0.05 and rt.p['warn_accumulation_m'] == 0.05
    res = twin.set_parameters([Parameter('lookahead_m', value=40.0),
                               Parameter('rate_hz', value=50.0)])
    assert all(r.successful for r in res)
    assert rt.detector.lookahead_m == 40.0 and rt.advisor.lookahead_m == 40.0
    assert rt.rate_pending and rt.period_s == 0.01
    from rosgraph_msgs.msg import Clock
    drv = rclpy.create_node('clock_driver', context=_ctx)
    try:
        pub = drv.create_publisher(Clock, '/clock', 10)
        ex.add_node(drv)
        k = [0]

        def clock_ticks():
            k[0] += 1
            c = Clock()
            c.clock.sec, c.clock.nanosec = 1000, k[0] * 10_000_000
            pub.publish(c)
            return rt.ticks >= 1
        _spin_until(ex, clock_ticks)
        assert not rt.rate_pending and rt.period_s == 0.02
        assert twin._timer.timer_period_ns == 20_000_000
    finally:
        ex.remove_node(drv)
        drv.destroy_node()
