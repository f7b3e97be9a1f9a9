"""The ``twin`` process: rclpy up, the plain or the managed twin node, spin, a clean stop.

:func:`main` is what the ``twin`` command runs (``ros/launch.py`` imports it once ROS is
wanted, so ``twin --help`` needs no ROS): ``--managed`` (before ``--ros-args``) starts the
lifecycle node (:class:`~floating_bridge_twin.ros.lifecycle.ManagedTwinNode`), else the
plain :class:`~floating_bridge_twin.ros.node.TwinNode`. A bad parameter or a ROS that
cannot start is one line on stderr and exit status 2; SIGINT / SIGTERM finish the
recording and exit 0. It stands above both node modules, which import neither it nor
each other's way back.
"""

from __future__ import annotations

import sys

import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.executors import ExternalShutdownException

from floating_bridge_twin.core.errors import BridgeTwinError
from floating_bridge_twin.ros.lifecycle import ManagedTwinNode
from floating_bridge_twin.ros.node import TwinNode

__all__ = ['main']


def main(argv=None) -> int:
    """Entry point: ``twin [--ros-args ...]`` (argv[0] is the program name)."""
    argv = list(sys.argv if argv is None else argv)
    managed = _pop_flag(argv, '--managed')     # before --ros-args: the lifecycle node
    # rclpy.init installs SIGINT and SIGTERM handlers (SignalHandlerOptions.ALL): either
    # shuts the context down, spin raises ExternalShutdownException and the recorder is
    # finished in destroy_node.
    node = None
    try:
        with rclpy.init(args=argv):
            try:
                node = ManagedTwinNode() if managed else TwinNode()
            except BridgeTwinError as err:
                print(f'twin: error: {err}', file=sys.stderr)
                return 2
            try:
                rclpy.spin(node)
            except RCLError:
                # A signal shut the context down while a callback was publishing: a
                # clean stop, not a failure (a live context means a real error).
                if node.context.ok():
                    raise
            finally:
                node.destroy_node()
    except (KeyboardInterrupt, ExternalShutdownException):
        if node is not None:
            node.finish_recording()
    except RCLError as err:
        if node is not None:
            raise
        # rcl refused to start (e.g. ROS_SECURITY_STRATEGY=Enforce without the enclave's
        # keys, a bad --ros-args): one line, no traceback.
        print(f'twin: error: ROS 2 could not start: {err}', file=sys.stderr)
        return 2
    return 0


def _pop_flag(argv: list, flag: str) -> bool:
    """Remove ``flag`` from ``argv`` if it comes before ``--ros-args``; whether it did."""
    end = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    if flag in argv[1:end]:
        argv.remove(flag)
        return True
    return False


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
