"""Sub-commands ``lifecycle`` (state and transitions of a managed twin, ``twin --managed``)
and ``reset`` (the twin's ``~/reset`` service).

    floating-bridge-twin lifecycle get [--node /twin] [--timeout 5]
    floating-bridge-twin lifecycle set configure|activate|deactivate|cleanup|shutdown
        [--node /twin] [--timeout 5]
    floating-bridge-twin reset [--node /twin] [--timeout 5]

The ROS 2 wheels have no ``ros2 lifecycle``; this calls the node's ``lifecycle_msgs``
services (``<node>/get_state``, ``<node>/change_state``). Prints one line (the state,
or ``old -> new``); exit 0 done, 1 refused or failed, 2 no such node or a bad request.
The rclpy side is :func:`floating_bridge_twin.ros.lifecycle.lifecycle_client`, imported
only when the command runs (and :func:`~floating_bridge_twin.ros.lifecycle.reset_client`).
"""

from __future__ import annotations

import floating_bridge_twin.cli.main as cli

#: The transitions (rcl_lifecycle labels); also in ros/lifecycle.py (TRANSITIONS).
TRANSITIONS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')


def _cmd_lifecycle(args) -> int:
    from floating_bridge_twin.ros.lifecycle import lifecycle_client
    code, line = lifecycle_client(args.action, args.transition, node=args.node,
                                  timeout_s=args.timeout)
    print(line)
    return code


def _cmd_reset(args) -> int:
    from floating_bridge_twin.ros.lifecycle import reset_client
    code, line = reset_client(node=args.node, timeout_s=args.timeout)
    print(line)
    return code


def _node_args(p) -> None:
    p.add_argument('--node', default='/twin',
                   help='fully qualified node name (default /twin; e.g. /bridge1/twin)')
    p.add_argument('--timeout', type=float, default=5.0, metavar='S',
                   help='how long to look for the node, s (default 5); a transition may '
                        'then take up to 120 s to answer (configure loads the engine)')


def _add(sub) -> None:
    p = sub.add_parser('lifecycle', help='get or change the lifecycle state of a managed twin '
                                         '(twin --managed)',
                       description='Get the state of a managed twin node, or ask it for a '
                                   'transition (lifecycle_msgs GetState / ChangeState).')
    p.add_argument('action', choices=['get', 'set'])
    p.add_argument('transition', nargs='?', choices=TRANSITIONS,
                   help='with set: the transition to ask for')
    _node_args(p)
    p.set_defaults(func=_cmd_lifecycle)
    r = sub.add_parser('reset', help="restart a running twin from its unloaded equilibrium "
                                     "(its ~/reset service)",
                       description='Call the twin node\'s ~/reset (std_srvs/Trigger): it '
                                   'restarts from equilibrium, keeps its recording, and '
                                   'publishes the reset on diagnostics.')
    _node_args(r)
    r.set_defaults(func=_cmd_reset)


cli.register(_add)
