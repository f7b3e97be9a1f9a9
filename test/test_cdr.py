"""The fast CDR encoders write what rclpy's serializer writes.

rclpy leaves alignment padding bytes uninitialised, so the comparison is byte for byte
except at bytes proved to be padding (cdr_helpers.assert_same_cdr), plus the message
rclpy decodes from our bytes (field by field).
"""

import math

import numpy as np
import pytest

from floating_bridge_twin.io.cdr import float64_multiarray_cdr, pose_array_cdr

rclpy_ser = pytest.importorskip('rclpy.serialization')
from cdr_helpers import assert_same_cdr  # noqa: E402
from geometry_msgs.msg import Pose, PoseArray  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402


@pytest.mark.parametrize('k,frame', [(0, 'bridge'), (0, 'b'), (0, ''), (1, 'b'), (15, 'bridge'),
                                     (1000, 'abcd')])
def test_pose_array_bytes_equal_rclpy(k, frame):
    """Random poses, several frame-id lengths (alignment), empty arrays: rclpy's bytes
    byte for byte (but padding), and rclpy decodes them to a message equal to the
    original."""
    rng = np.random.default_rng(k)
    p = rng.normal(size=(k, 3)) * 50
    th = rng.uniform(-0.3, 0.3, k)
    q = np.stack([np.zeros(k), np.sin(th / 2), np.zeros(k), np.cos(th / 2)], axis=1)
    t_ns = 1_735_689_600_123_456_789
    msg = PoseArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, 10 ** 9)
    msg.header.frame_id = frame
    for i in range(k):
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = map(float, p[i])
        (pose.orientation.x, pose.orientation.y, pose.orientation.z,
         pose.orientation.w) = map(float, q[i])
        msg.poses.append(pose)
    raw = pose_array_cdr(t_ns, frame, p, q)
    assert len(raw) == len(rclpy_ser.serialize_message(msg))
    assert rclpy_ser.deserialize_message(raw, PoseArray) == msg
    assert_same_cdr(raw, rclpy_ser.serialize_message(msg), PoseArray)


@pytest.mark.parametrize('label,k', [('node', 16), ('', 0), ('nodes', 1001), ('node', 0),
                                     ('abc', 1)])
def test_multiarray_bytes_equal_rclpy(label, k):
    """Node displacements with a one-dimension layout (also empty): rclpy's bytes byte
    for byte (but padding), decodes equal."""
    d = np.linspace(-1.0, 1.0, k) * math.pi
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=label, size=k, stride=k)]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in d]
    raw = float64_multiarray_cdr(d, label)
    assert len(raw) == len(rclpy_ser.serialize_message(msg))
    assert rclpy_ser.deserialize_message(raw, Float64MultiArray) == msg
    assert_same_cdr(raw, rclpy_ser.serialize_message(msg), Float64MultiArray)


def test_node_messages_fast_path_equals_message_path():
    """ros/convert.py's CDR fast path for poses and displacements decodes to exactly the
    messages its object path builds, and equals rclpy's serialisation of them byte for
    byte but padding (N = 15 and N = 150, a bent bridge)."""
    from floating_bridge_twin.ros import convert as rc
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    for n in (15, 150):
        m = BridgeModel(pontoons=n)
        q = equilibrium_state(m).q
        q[1:] = np.random.default_rng(n).uniform(-0.02, 0.02, n)
        t = 123_000_000_456
        assert rclpy_ser.deserialize_message(rc.pontoon_poses_cdr(m, q, t), PoseArray) == \
            rc.pontoon_poses(m, q, t)
        assert rclpy_ser.deserialize_message(rc.displacements_cdr(m, q), Float64MultiArray) \
            == rc.displacements_msg(m, q)
        assert_same_cdr(rc.pontoon_poses_cdr(m, q, t),
                        rclpy_ser.serialize_message(rc.pontoon_poses(m, q, t)), PoseArray)
        assert_same_cdr(rc.displacements_cdr(m, q),
                        rclpy_ser.serialize_message(rc.displacements_msg(m, q)),
                        Float64MultiArray)


def test_long_bridge_markers_are_one_cube_list():
    """Above MARKER_CUBES_MAX pontoons the pontoons are one CUBE_LIST with a point per
    pontoon centre; below, one CUBE each."""
    from floating_bridge_twin.ros import convert as rc
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    from visualization_msgs.msg import Marker
    for n, count in ((rc.MARKER_CUBES_MAX, rc.MARKER_CUBES_MAX), (rc.MARKER_CUBES_MAX + 1, 1)):
        m = BridgeModel(pontoons=n)
        mk = rc.markers_msg(m, equilibrium_state(m).q, 10.0, True, 0)
        pont = [x for x in mk.markers if x.ns == 'pontoons']
        assert len(pont) == count
        if count == 1:
            assert pont[0].type == Marker.CUBE_LIST and len(pont[0].points) == n


def test_markers_cdr_decodes_to_markers_msg():
    """ros/convert.markers_cdr (numpy points spliced into the CUBE_LIST above
    MARKER_CUBES_MAX pontoons, plain rclpy serialisation below) decodes to the message
    markers_msg builds: N = 15, 101 and 1000, bent bridges, vehicle on and off, every
    warning level, and with ChainGeometry in place of Kinematics; and equals rclpy's
    serialisation of that message byte for byte but padding (below MARKER_CUBES_MAX the
    bytes are rclpy's own, so their padding need not be zero)."""
    from floating_bridge_twin.analysis.detector import ERROR, OK, WARN
    from floating_bridge_twin.ros import convert as rc
    from floating_bridge_twin.core.kinematics import chain_geometry
    from floating_bridge_twin.core.model import BridgeModel
    from floating_bridge_twin.core.state import equilibrium_state
    from visualization_msgs.msg import MarkerArray
    for n in (15, rc.MARKER_CUBES_MAX + 1, 1000):
        m = BridgeModel(pontoons=n)
        q = equilibrium_state(m).q
        q[1:] = np.random.default_rng(n).uniform(-0.02, 0.02, n)
        for vx, has, level in ((10.0, True, OK), (float('nan'), False, WARN),
                               (0.5 * m.bridge_length, True, ERROR)):
            t = 987_000_000_123
            want = rclpy_ser.deserialize_message(rclpy_ser.serialize_message(
                rc.markers_msg(m, q, vx, has, t, level)), MarkerArray)
            for kin in (None, chain_geometry(q, m.pontoon_length)):
                got = rclpy_ser.deserialize_message(
                    rc.markers_cdr(m, q, vx, has, t, level, kin), MarkerArray)
                assert got == want, (n, vx, level)
                assert_same_cdr(rc.markers_cdr(m, q, vx, has, t, level, kin),
                                rclpy_ser.serialize_message(
                                    rc.markers_msg(m, q, vx, has, t, level)),
                                MarkerArray, zero_padding=False)
