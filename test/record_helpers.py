"""Shared pieces of the recorder and reader tests: a log-time base, Float64 CDR from
rclpy, and a small recording written by the project's recorder."""

from rclpy import serialization
from std_msgs.msg import Float64

from floating_bridge_twin.io.recorder import McapRecorder

T0 = 1_700_000_000_000_000_000          # a plausible wall-clock epoch, ns
MS = 1_000_000


def f64(value) -> bytes:
    """CDR of a std_msgs/Float64 from rclpy."""
    return serialization.serialize_message(Float64(data=float(value)))


def write_simple(path, n=50, topics=('a', 'b'), **kwargs):
    """Record n Float64 messages per topic at 100 Hz log time; return the recorder."""
    with McapRecorder(path, **kwargs) as rec:
        for topic in topics:
            rec.register(topic, 'std_msgs/msg/Float64')
        for i in range(n):
            for topic in topics:
                assert rec.write(topic, f64(i), T0 + i * 10 * MS)
    return rec
