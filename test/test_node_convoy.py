"""The convoy output at the ROS level (issue 13 item 4): a twin node fed a column of vehicles
on ``convoy/vehicles`` publishes ``convoy/advised_speeds`` and the ``convoy_*`` keys of the
wave warning, read back from the node's own MCAP recording with mcap and mcap_ros2 (an
independent reader and decoder of the file the node wrote, not the node's code).

A real node (rclpy, private context, ``proc_helpers.TwinContext``) on a 3-bay (20.1 m)
copy of the reference pontoons under the coefficient water (its static table and full-step runs are short); the
node's convoy advisor is the real one (its child process, analysis/crossing_run.py) with
coarse options (one speed tried, the 3 m/s of the column; one spacing, the column's
15.25 m; one static table, of 50 t; 2.2 s of CPU) and at the test's own priority (the
node's niceness 10 starves it on a loaded test machine) so the advice comes within
seconds, and the node's timer runs at 20 Hz. The column: three 50 t vehicles (ids 7, 8, 9), 15.25 m apart at
3 m/s, the lead entering the bridge. Per-vehicle advice
for mixed masses is test_convoy_advice's (ROS-free); this test is the ROS path.
"""

import math
import os
import time

import numpy as np
import pytest
import yaml
from proc_helpers import TwinContext, ros_domain

os.environ['ROS_DOMAIN_ID'] = str(ros_domain())
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

rclpy = pytest.importorskip('rclpy')

from rclpy.parameter import Parameter  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

from floating_bridge_twin.core.config import config_dir  # noqa: E402
from floating_bridge_twin.core.model import BridgeModel  # noqa: E402
from floating_bridge_twin.ros.node import TwinNode  # noqa: E402
from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402
from floating_bridge_twin.runtime.convoy_advice import ConvoyAdvisor  # noqa: E402

COARSE = dict(spacings_m=(15.25,), floor_m_s=3.0, top_m_s=3.0, tol_m_s=1.0,
              dt_s=0.004, every=25)
MASSES = (50_000.0, 50_000.0, 50_000.0)
SPACING_M, SPEED = 15.25, 3.0
#: wall time (s) the niced child may take on a loaded machine (~3 s of CPU)
CHILD_TIMEOUT_S = 120.0


def _rows(t_s: float) -> list:
    """The column at t_s (s) after the first message: ids 7, 8, 9, lead at x = 2 m."""
    return [v for i, m in enumerate(MASSES)
            for v in (7.0 + i, 2.0 - i * SPACING_M + SPEED * t_s, SPEED, m)]


def test_node_publishes_per_vehicle_advice_and_convoy_keys_in_its_recording(tmp_path):
    """Fed convoy/vehicles (3 rows, Float64MultiArray), the node's recording holds
    convoy/advised_speeds messages of exactly 3 speeds (layout dim 'vehicle' of 3), the
    ones the node's convoy advisor computed, none before the first wave warning that has
    the advice (convoy_advice_available true), and wave warnings with convoy_spacing_m
    15.25 m (the column's own gap, dead-reckoned, which selects the spacing tried), the column speed (the slowest advised),
    the minimum spacing, the class at the column's spacing and the reason as the advisor
    computed them, and 3 vehicles."""
    from mcap_ros2.reader import read_ros2_messages
    # the reference pontoons under the coefficient water and default thresholds (a bem
    # database does not shrink to 3 bays)
    cfg = BridgeModel.from_yaml(config_dir() / 'reference_50t_coefficients.yaml').replace(
        pontoons=3)
    path = tmp_path / 'scenario.yaml'
    path.write_text(yaml.safe_dump(cfg.to_dict()))
    rec = tmp_path / 'convoy.mcap'
    rig = TwinContext(TwinNode, [Parameter('config', value=str(path)),
                                 Parameter('record_path', value=str(rec)),
                                 Parameter('advice_process', value=False),
                                 Parameter('rate_hz', value=20.0)])
    advice = None
    try:
        rt = rig.twin.runtime
        rt.convoy_advisor.close()
        rt.convoy_advisor = ConvoyAdvisor(rt.model, log=None, nice=0, **COARSE)
        pub = rig.peer.create_publisher(Float64MultiArray, 'convoy/vehicles',
                                        topic_qos('convoy/vehicles'))
        t0 = time.monotonic()
        nxt = t0
        while time.monotonic() - t0 < CHILD_TIMEOUT_S:
            now = time.monotonic()
            if now >= nxt:
                msg = Float64MultiArray(data=_rows(now - t0))
                msg.layout.dim = [MultiArrayDimension(label='vehicle', size=3, stride=12),
                                  MultiArrayDimension(label='field', size=4, stride=4)]
                pub.publish(msg)
                nxt += 0.2
            rig.executor.spin_once(timeout_sec=0.01)
            advice = rt.convoy_advisor.update(MASSES)
            assert not rt.convoy_advisor.errors, rt.convoy_advisor.last_error
            if advice is not None and now - t0 > 1.0:
                break
        assert advice is not None, 'no convoy advice within the timeout'
        t_adv = time.monotonic()
        while time.monotonic() - t_adv < 0.5:          # a few warnings after it
            if time.monotonic() >= nxt:
                pub.publish(Float64MultiArray(data=_rows(time.monotonic() - t0)))
                nxt += 0.2
            rig.executor.spin_once(timeout_sec=0.01)
    finally:
        rig.close()
    speeds, warnings = [], []
    for m in read_ros2_messages(str(rec), topics=['/convoy/advised_speeds',
                                                  '/bridge/wave_warning']):
        if m.channel.topic == '/convoy/advised_speeds':
            speeds.append((m.log_time_ns, list(m.ros_msg.data),
                           [(d.label, d.size) for d in m.ros_msg.layout.dim]))
        else:
            st = m.ros_msg.status[0]
            warnings.append((m.log_time_ns, {kv.key: kv.value for kv in st.values}))
    assert speeds, 'no convoy/advised_speeds in the recording'
    assert all(s == list(advice.speeds_m_s) and dims == [('vehicle', 3)]
               for _, s, dims in speeds), speeds[:3]
    assert len(advice.speeds_m_s) == 3 and advice.speeds_m_s == (3.0,) * 3, advice
    with_convoy = [(t, kv) for t, kv in warnings if 'convoy_spacing_m' in kv]
    assert with_convoy, 'no wave warning with convoy keys'
    done = [(t, kv) for t, kv in with_convoy if kv['convoy_advice_available'] == 'True']
    assert done, with_convoy[-1]
    # nothing per vehicle before the first warning that has the advice
    assert min(t for t, _, _ in speeds) >= min(t for t, _ in done)
    last = done[-1][1]
    assert abs(float(last['convoy_spacing_m']) - SPACING_M) < 1e-6, last
    # floats go out with 6 significant digits (ros/convert._kv)
    assert float(last['convoy_column_speed_m_s']) == pytest.approx(min(advice.speeds_m_s),
                                                                   rel=1e-5)
    ms = float(last['convoy_min_spacing_m'])
    assert (math.isnan(ms) and math.isnan(advice.min_spacing_m)) or \
        ms == pytest.approx(advice.min_spacing_m, rel=1e-5)
    assert last['convoy_spacing_class'] == {0: 'normal', 1: 'caution', 2: 'risk',
                                            3: 'halt'}[advice.spacing_class(SPACING_M)]
    assert last['vehicles'] == '3' and last['convoy_advice_reason'] == advice.reason
    assert np.all(np.isfinite(advice.speeds_m_s))
