"""Per-vehicle speed advice and the column's minimum spacing in the running twin (issue 13
item 4, the node part; runtime/convoy_advice.py).

The convoy bags (``bags/convoy_4x50t_30p5m.mcap``: four 50 t at the doctrine's 30.5 m,
``convoy_4x50t_15p25m.mcap``: at half of it, both at 3 m/s) are fed to the ROS-free twin
(sim time) on ``convoy/vehicles``; the advice is computed by the real child process, on
coarse settings to stay cheap (spacings 15.25 and 30.5 m, speeds 2.5..3.5 m/s to 1 m/s,
full-step runs at 4 ms assessed every 0.1 s): one computation serves both bags (same
composition). The margins are thin and real: at the column speed 3.5 m/s the 15.25 m
column reaches a dynamic excess of 4.09 cm against the 4.0 cm caution threshold, the
30.5 m one stays at 3.69 cm and a hinge impact of 0.48 rad/s against 0.5 (measured with
analysis/crossing_run.spacing_table on these settings).
"""

import math
import time
from pathlib import Path

import numpy as np
import pytest

from floating_bridge_twin.analysis.crossing import CAUTION, NORMAL
from floating_bridge_twin.analysis.crossing_run import run_crossing
from floating_bridge_twin.io.mcap_read import read_messages
from floating_bridge_twin.runtime.convoy_advice import (ConvoyAdvice, ConvoyAdvisor,
                                                        column_spacing_m)
from test_twin import _twin

BAGS = Path(__file__).resolve().parent.parent / 'bags'
COARSE = dict(spacings_m=(15.25, 30.5), floor_m_s=2.5, top_m_s=3.5, tol_m_s=1.0,
              dt_s=0.004, every=25)
#: wall time (s) the child may take on a loaded machine (~6 s of CPU at load 9)
CHILD_TIMEOUT_S = 240.0


def _column(name: str):
    """The bag's first message with all four vehicles on the bridge: (log ns, data)."""
    for _, t, m in read_messages(BAGS / f'{name}.mcap'):
        rows = np.array(m.data).reshape(-1, 4)
        if np.all((rows[:, 1] >= 0.0) & (rows[:, 1] <= 100.5)):
            return t, list(m.data)
    raise AssertionError(f'{name}: never all four on the bridge')


def test_spacing_class_and_column_spacing():
    """The class at a column's spacing is that of the largest spacing tried not above
    it, to 1 mm (unknown below the smallest); the column's spacing is its smallest neighbour gap
    whatever the rows' order."""
    a = ConvoyAdvice((1.0, 1.0), (3.0, 3.0), (True, True), 3.0, 30.5,
                     ((15.25, CAUTION), (30.5, NORMAL)), '')
    assert a.spacing_class(10.0) is None
    assert a.spacing_class(15.25) == CAUTION and a.spacing_class(20.0) == CAUTION
    assert a.spacing_class(30.5) == NORMAL and a.spacing_class(99.0) == NORMAL
    # a dead-reckoned column at 30.5 m (2 - 30.5 + 3 t against 2 + 3 t) is at 30.5 m
    assert a.spacing_class(30.499999999999996) == NORMAL
    assert a.spacing_class(30.49) == CAUTION
    assert column_spacing_m([50.0, 0.0, 30.5, 80.0]) == 19.5
    assert math.isnan(column_spacing_m([3.0]))


def test_twin_advises_each_vehicle_and_the_column_spacing_from_the_convoy_bags():
    """At the doctrine's spacing the column is told it is in the normal class, at half of
    it caution, with one advice for both (same composition): a speed per vehicle on
    convoy/advised_speeds (Outputs.convoy_speeds_m_s, rows' order), the column speed and
    the minimum spacing (30.5 m: 15.25 m is caution) in the wave warning; nothing is
    published per vehicle before the child has answered. Checked against the full-step
    run itself: one 50 t at the advised speed stays normal, at one tolerance more not (the
    excess left out of this check, no static table: the other quantities decide)."""
    tw = _twin()
    # nice 0 (the default adds 10 for a node's child), as test_node_convoy: this test
    # waits for the answer, and at +10 the child gets only what the other xdist worker
    # and the rest of the machine leave it
    tw.convoy_advisor = ConvoyAdvisor(tw.model, nice=0, **COARSE)
    try:
        t_ns, data = _column('convoy_4x50t_30p5m')
        tw.on_vehicles(t_ns, data)
        res = tw.tick(t_ns)
        w = res.outputs.warning
        assert w.extra['convoy_advice_available'] is False and \
            res.outputs.convoy_speeds_m_s is None
        assert abs(w.extra['convoy_spacing_m'] - 30.5) < 1e-9
        t_end = time.monotonic() + CHILD_TIMEOUT_S
        while tw.convoy_advisor.update(np.full(4, 50_000.0)) is None:
            assert time.monotonic() < t_end and not tw.convoy_advisor.errors, \
                tw.convoy_advisor.last_error
            time.sleep(0.2)
        out = {}
        for name in ('convoy_4x50t_30p5m', 'convoy_4x50t_15p25m'):
            t_ns, data = _column(name)
            tw.on_vehicles(t_ns, data)
            tw._last_warning_ns = None                 # a warning is due at this tick
            o = tw.tick(t_ns).outputs
            out[name] = (o.warning.extra, o.convoy_speeds_m_s)
        assert tw.convoy_advisor.completed == 1
    finally:
        tw.close()
    doc, half = out['convoy_4x50t_30p5m'], out['convoy_4x50t_15p25m']
    v = doc[0]['convoy_column_speed_m_s']
    assert doc[1] == half[1] == (v,) * 4 and 2.5 <= v <= 3.5
    assert doc[0]['convoy_min_spacing_m'] == half[0]['convoy_min_spacing_m'] == 30.5
    assert doc[0]['convoy_spacing_class'] == 'normal', doc[0]
    assert half[0]['convoy_spacing_class'] == 'caution', half[0]
    assert abs(half[0]['convoy_spacing_m'] - 15.25) < 1e-9
    one = dict(dt_s=COARSE['dt_s'], every=COARSE['every'], stop_at_class=CAUTION)
    assert run_crossing(tw.model, None, v, [50_000.0], **one)['class'] == NORMAL
    assert run_crossing(tw.model, None, v + COARSE['tol_m_s'], [50_000.0],
                        **one)['class'] != NORMAL


def test_convoy_speeds_message_decodes_to_the_speeds_in_row_order():
    """convoy/advised_speeds as the node publishes it (ros/convert.convoy_speeds_cdr) is
    a std_msgs/Float64MultiArray of the speeds in the rows' order with one layout
    dimension 'vehicle' of size K, as rclpy decodes it."""
    ser = pytest.importorskip('rclpy.serialization')
    from std_msgs.msg import Float64MultiArray

    from floating_bridge_twin.ros.convert import convoy_speeds_cdr
    msg = ser.deserialize_message(convoy_speeds_cdr((3.5, 2.25, 3.0)), Float64MultiArray)
    assert list(msg.data) == [3.5, 2.25, 3.0]
    assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == [('vehicle', 3, 3)]
