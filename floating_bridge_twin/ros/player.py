"""``play``: publish a vehicle bag's topics in real time, with ``/clock``.

    play BAG.mcap [--rate FACTOR] [--loop] [--namespace NS] [--clock-hz HZ]
                  [--time wall|bag] [--ros-args ...]

Reads the bag with :func:`~floating_bridge_twin.io.bag_input.read_vehicle_bag` and
publishes ``vehicle/speed`` (std_msgs/Float64), ``vehicle/position``
(geometry_msgs/PointStamped) and ``vehicle/mass`` (relative names, so
``--ros-args -r __ns:=/truck1`` namespaces them) at their log times, scaled by
``--rate``, plus ``/clock`` (rosgraph_msgs/Clock) at ``--clock-hz``.

**Time** (``--time``). ``wall`` (the default) re-stamps: the bag's time is shifted so
that its first message falls on the wall clock (system time) when playing starts;
``header.stamp`` and ``/clock`` carry that shifted time (the bag's latencies and
spacing kept). At ``--rate 1`` it stays on the wall clock, so a twin on the wall
clock (the default, ``use_sim_time:=false``) and one following ``/clock``
(``use_sim_time:=true``) both place the vehicle right. At another rate only a twin
with ``use_sim_time:=true`` can follow (a wall-clock twin rejects the fixes as
``future_stamp`` / ``stale_stamp`` and reports STALE). ``bag`` publishes the
recorded stamps and ``/clock`` in bag time (for a ``use_sim_time`` twin that must
see the original times); a wall-clock twin refuses them (``stale_stamp``), it does
not dead-reckon the vehicle over the months between the recording and now.

``--loop`` replays the bag again and again with time continuing forward: each
pass is shifted by the bag's duration plus one clock period, stamps included,
so ``/clock`` never jumps back.
"""

from __future__ import annotations

import argparse
import sys
import time

import rclpy
from geometry_msgs.msg import PointStamped
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64

from floating_bridge_twin.core.errors import BridgeTwinError
from floating_bridge_twin.io.bag_input import read_vehicle_bag
from floating_bridge_twin.io.contract import FRAME_ID, TOPIC_CLOCK, TOPIC_POSITION, VEHICLE_INPUTS
from floating_bridge_twin.ros.convert import input_msg
from floating_bridge_twin.ros.qos import topic_qos
from floating_bridge_twin.runtime.params import FRAME_RE

__all__ = ['BagPlayer', 'main', 'build_parser', 'TIME_BASES']

TIME_BASES = ('wall', 'bag')


def _split(t_ns: int):
    return divmod(int(t_ns), 1_000_000_000)


class BagPlayer(Node):
    """Publishes a vehicle bag on a wall-clock timer (name ``vehicle_player``)."""

    def __init__(self, bag: str, *, rate: float = 1.0, loop: bool = False,
                 namespace: str = '/', clock_hz: float = 100.0, time_base: str = 'wall',
                 frame_id: str = FRAME_ID, context=None):
        super().__init__('vehicle_player', context=context)
        if not rate > 0.0:
            raise ValueError(f'--rate must be > 0, got {rate!r}')
        if not clock_hz > 0.0:
            raise ValueError(f'--clock-hz must be > 0 Hz, got {clock_hz!r}')
        if time_base not in TIME_BASES:
            raise ValueError(f'--time must be one of {TIME_BASES}, got {time_base!r}')
        if not (isinstance(frame_id, str) and FRAME_RE.fullmatch(frame_id)):
            raise ValueError(f'--frame-id must be a tf frame name (letters, digits, _, '
                             f'segments joined by /), got {frame_id!r}')
        self.time_base = time_base
        #: frame of the published vehicle/position (the twin's ``frame_id`` parameter)
        self.frame_id = frame_id
        #: published time - bag time (ns): set when playing starts (0 with --time bag)
        self.offset_ns = 0
        self.inputs = read_vehicle_bag(bag, namespace=namespace)
        self.events = self.inputs.schedule()
        self.start_ns = self.inputs.start_ns
        self.duration_ns = self.inputs.end_ns - self.start_ns
        self.rate, self.loop = float(rate), bool(loop)
        self.clock_period_ns = int(1e9 / clock_hz)
        self.pubs = {t: self.create_publisher(PointStamped if t == TOPIC_POSITION else
                                              Float64, t, topic_qos(t))
                     for t in VEHICLE_INPUTS}
        self.pub_clock = self.create_publisher(Clock, TOPIC_CLOCK, topic_qos(TOPIC_CLOCK))
        self.published = {t: 0 for t in self.pubs}
        self.passes = 0
        self.done = False
        self._i = 0
        self._shift_ns = 0
        self._wall0 = None
        self._timer = self.create_timer(1.0 / clock_hz, self._on_timer)
        self.get_logger().info(
            f'playing {bag}: {len(self.events)} messages, {self.duration_ns * 1e-9:.2f} s, '
            f'rate x{self.rate:g}, {time_base} time' + (', looping' if self.loop else ''))

    def bag_time_ns(self) -> int:
        """Current playback time in bag time (ns, shifted by the loop passes)."""
        el = time.monotonic_ns() - self._wall0
        return self.start_ns + int(el * self.rate)

    def clock_ns(self) -> int:
        """The time published on ``/clock`` now (ns): bag time plus :attr:`offset_ns`."""
        return self.bag_time_ns() + self.offset_ns

    def _on_timer(self):
        if self.done:
            return
        if self._wall0 is None:
            self._wall0 = time.monotonic_ns()
            if self.time_base == 'wall':
                self.offset_ns = time.time_ns() - self.start_ns
        now = self.bag_time_ns()
        ev = self.events
        while True:
            while self._i < len(ev) and ev[self._i].t_ns + self._shift_ns <= now:
                self._publish(ev[self._i])
                self._i += 1
            if self._i < len(ev):
                break
            if not self.loop:
                self.done = True
                self.passes += 1
                self.get_logger().info(f'finished: {sum(self.published.values())} messages')
                break
            self.passes += 1
            self._i = 0
            self._shift_ns += self.duration_ns + self.clock_period_ns
            if ev[0].t_ns + self._shift_ns > now:
                break
        c = Clock()
        c.clock.sec, c.clock.nanosec = _split(now + self.offset_ns)
        self.pub_clock.publish(c)

    def _publish(self, e):
        self.pubs[e.topic].publish(input_msg(e.topic, e.value,
                                             e.stamp_ns + self._shift_ns + self.offset_ns,
                                             self.frame_id))
        self.published[e.topic] += 1


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='play', description=__doc__.split('\n')[0])
    p.add_argument('bag', help='vehicle bag (.mcap), see bags/README.md')
    p.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1)')
    p.add_argument('--loop', action='store_true', help='replay forever, time moving forward')
    p.add_argument('--namespace', default='/', help="namespace of the topics in the bag ('/')")
    p.add_argument('--clock-hz', type=float, default=100.0, help='/clock rate, Hz (100)')
    p.add_argument('--time', choices=TIME_BASES, default='wall',
                   help='wall (default): stamps and /clock shifted to start at the wall '
                        'clock, for a twin on the wall clock or on /clock; bag: the '
                        "recorded times (a twin must use_sim_time)")
    p.add_argument('--frame-id', default=FRAME_ID,
                   help=f"frame of vehicle/position: the twin's frame_id parameter "
                        f"({FRAME_ID!r})")
    return p


def main(argv=None) -> int:
    argv = list(sys.argv if argv is None else argv)
    args = build_parser().parse_args(remove_ros_args(argv)[1:])
    try:
        with rclpy.init(args=argv):
            try:
                node = BagPlayer(args.bag, rate=args.rate, loop=args.loop,
                                 namespace=args.namespace, clock_hz=args.clock_hz,
                                 time_base=args.time, frame_id=args.frame_id)
            except (BridgeTwinError, ValueError) as err:
                print(f'play: error: {err}', file=sys.stderr)
                return 2
            try:
                while rclpy.ok() and not node.done:
                    rclpy.spin_once(node, timeout_sec=0.1)
            finally:
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    return 0


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
