"""`play` (ros/player.py): the frame of the positions it publishes.

In-process: a BagPlayer and a listener on a private context and a domain of this
worker's own (proc_helpers.ros_domain), localhost discovery."""

import os
import time
from pathlib import Path

import pytest
from proc_helpers import ros_domain

os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

import rclpy  # noqa: E402
from geometry_msgs.msg import PointStamped  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402

from floating_bridge_twin.io.contract import TOPIC_POSITION  # noqa: E402
from floating_bridge_twin.ros.player import BagPlayer  # noqa: E402
from floating_bridge_twin.ros.qos import topic_qos  # noqa: E402

BAG = Path(__file__).resolve().parent.parent / 'bags' / 'crossing_50t_15ms.mcap'


def test_frame_id_of_the_published_positions():
    """`play --frame-id bridge1` stamps every vehicle/position in frame 'bridge1' (what a
    twin with frame_id:=bridge1 accepts), the default is the contract's 'bridge', and a
    frame that is not a tf frame name is refused by name before anything is published."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=ros_domain())
    try:
        with pytest.raises(ValueError, match='--frame-id'):
            BagPlayer(str(BAG), frame_id='/bad frame', context=ctx)
        frames = {}
        for fid in ('bridge1', None):
            kw = {} if fid is None else {'frame_id': fid}
            player = BagPlayer(str(BAG), rate=4.0, context=ctx, **kw)
            lst = rclpy.create_node('frame_listener', context=ctx)
            got = []
            lst.create_subscription(PointStamped, TOPIC_POSITION,
                                    lambda m: got.append(m.header.frame_id),
                                    topic_qos(TOPIC_POSITION))
            ex = SingleThreadedExecutor(context=ctx)
            ex.add_node(player)
            ex.add_node(lst)
            t_end = time.monotonic() + 20.0
            while len(got) < 20 and time.monotonic() < t_end:
                ex.spin_once(timeout_sec=0.05)
            ex.shutdown()
            player.destroy_node()
            lst.destroy_node()
            frames[fid] = set(got)
            assert len(got) >= 20, f'only {len(got)} positions received'
        assert frames['bridge1'] == {'bridge1'}
        assert frames[None] == {'bridge'}
    finally:
        rclpy.shutdown(context=ctx)
