"""The twin as a managed (lifecycle) node, and the client that drives one.

:class:`ManagedTwinNode` (``twin --managed``) is the :class:`~floating_bridge_twin.ros.node.TwinNode`
on ``rclpy.lifecycle``: it starts *unconfigured* with only its parameters, the
``~/reset`` service and the lifecycle services (``~/get_state``, ``~/change_state``, ...)
and does the work on the transitions:

- **configure**: load the model, build the twin, its (lifecycle) publishers,
  subscriptions or input bag, recording and live views (a bad value: the transition
  fails with one logged line and the node stays unconfigured);
- **activate**: start the timer: the twin runs and publishes (after a pause the paused
  clock time is skipped, not caught up);
- **deactivate**: stop the timer (publishers disabled): the twin pauses with its state;
- **cleanup**: release everything configure built and finish the recording;
- **shutdown** (from any state): the same, then *finalized*.

The wheels have no ``ros2 lifecycle``: :func:`lifecycle_client` (the command
``floating-bridge-twin lifecycle get|set TRANSITION [--node NAME]``) calls the standard
``lifecycle_msgs`` services GetState, GetAvailableTransitions and ChangeState;
:func:`reset_client` (``floating-bridge-twin reset [--node NAME]``) the twin's ``~/reset``.
"""

from __future__ import annotations

import os
from contextlib import contextmanager

import rclpy
from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetAvailableTransitions, GetState
from rclpy.executors import SingleThreadedExecutor
from rclpy.lifecycle import LifecycleNode, TransitionCallbackReturn
from std_srvs.srv import Trigger

from floating_bridge_twin.core.errors import BridgeTwinError, InputError
from floating_bridge_twin.io.contract import SERVICE_CHANGE_STATE, SERVICE_GET_STATE, SERVICE_RESET
from floating_bridge_twin.ros.node import TwinNode

__all__ = ['ManagedTwinNode', 'TRANSITIONS', 'lifecycle_client', 'reset_client']

#: The transitions the client asks for, by their rcl_lifecycle label.
TRANSITIONS = ('configure', 'activate', 'deactivate', 'cleanup', 'shutdown')
#: How long (s) the client waits for a transition's answer: configure loads the model and
#: the compiled engine (a few s; ~35 s on a first, uncached compile).
ANSWER_TIMEOUT_S = 120.0
_OK = TransitionCallbackReturn.SUCCESS


class ManagedTwinNode(TwinNode, LifecycleNode):
    """The twin node with the ROS 2 node lifecycle (see the module docstring)."""

    MANAGED = True

    def _publisher(self, msg_type, name: str, qos):
        return self.create_lifecycle_publisher(msg_type, name, qos)

    def _drop_publisher(self, pub) -> None:
        self.destroy_lifecycle_publisher(pub)

    def on_configure(self, state) -> TransitionCallbackReturn:
        try:
            self.configure_twin()
        except BridgeTwinError as err:
            self.get_logger().error(f'configure failed: {err}')
            return TransitionCallbackReturn.FAILURE
        self.get_logger().info('configured (inactive): activate to run')
        return super().on_configure(state)

    def on_activate(self, state) -> TransitionCallbackReturn:
        ret = super().on_activate(state)        # enables the lifecycle publishers
        if ret == _OK:
            self.activate_twin()
            self.get_logger().info('active: the twin runs')
        return ret

    def on_deactivate(self, state) -> TransitionCallbackReturn:
        self.deactivate_twin()
        self.get_logger().info('inactive: the twin is paused')
        return super().on_deactivate(state)

    def on_cleanup(self, state) -> TransitionCallbackReturn:
        return self._release(state, 'cleaned up (unconfigured)', LifecycleNode.on_cleanup)

    def on_shutdown(self, state) -> TransitionCallbackReturn:
        return self._release(state, 'shut down (finalized)', LifecycleNode.on_shutdown)

    def _release(self, state, done: str, parent) -> TransitionCallbackReturn:
        """cleanup and shutdown: release what configure built, say so, then the
        lifecycle's own handler ``parent`` (which releases the managed entities)."""
        self.cleanup_twin()
        self.get_logger().info(done)
        return parent(self, state)

    def on_error(self, state) -> TransitionCallbackReturn:
        self.cleanup_twin()
        self.get_logger().error('error in a transition: cleaned up (unconfigured)')
        return _OK


def _service(node: str, name: str) -> str:
    return f"{node.rstrip('/')}/{name[2:]}"       # '~/get_state' under the node's name


def _call(executor, node, srv_type, name: str, request, timeout_s: float,
          answer_s: float = ANSWER_TIMEOUT_S):
    cli = node.create_client(srv_type, name)
    try:
        if not cli.wait_for_service(timeout_sec=timeout_s):
            raise InputError(f'no service {name} within {timeout_s:g} s: is a twin (for '
                             'lifecycle: twin --managed) running under that name, on this '
                             f"ROS_DOMAIN_ID ({os.environ.get('ROS_DOMAIN_ID', '0')})?")
        future = cli.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=answer_s)
        if not future.done():
            raise InputError(f'{name} did not answer within {answer_s:g} s')
        return future.result()
    finally:
        node.destroy_client(cli)


def lifecycle_client(action: str, transition: str | None = None, *, node: str = '/twin',
                     timeout_s: float = 5.0) -> tuple[int, str]:
    """``get``: the lifecycle state of the managed node ``node`` (a fully qualified name,
    e.g. ``/bridge1/twin``); ``set``: ask it for ``transition`` (one of
    :data:`TRANSITIONS`); ``timeout_s``: how long to look for the node's services (an
    answer may take up to ``ANSWER_TIMEOUT_S``). Returns (exit status, one line): 0
    done; 1 the node refused or the transition failed (it says why in its log);
    InputError for a bad request or no such node (the command prints it, exit 2)."""
    if action not in ('get', 'set'):
        raise InputError(f"lifecycle: action must be 'get' or 'set', got {action!r}")
    if action == 'set' and transition not in TRANSITIONS:
        raise InputError(f'lifecycle set: transition must be one of {", ".join(TRANSITIONS)}, '
                         f'got {transition!r}')
    if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise InputError(f'lifecycle: --timeout must be > 0 s, got {timeout_s!r}')
    node = node if node.startswith('/') else '/' + node
    with _session() as (ex, client):
        state = _call(ex, client, GetState, _service(node, SERVICE_GET_STATE),
                      GetState.Request(), timeout_s).current_state.label
        if action == 'get':
            return 0, f'{node}: {state}'
        avail = _call(ex, client, GetAvailableTransitions,
                      _service(node, '~/get_available_transitions'),
                      GetAvailableTransitions.Request(), timeout_s)
        labels = sorted({t.transition.label for t in avail.available_transitions})
        if transition not in labels:
            return 1, (f'{node}: {transition} is not possible from {state} (possible: '
                       f"{', '.join(labels) or 'none'})")
        res = _call(ex, client, ChangeState, _service(node, SERVICE_CHANGE_STATE),
                    ChangeState.Request(transition=Transition(label=transition)), timeout_s)
        after = _call(ex, client, GetState, _service(node, SERVICE_GET_STATE),
                      GetState.Request(), timeout_s).current_state.label
        if not res.success:
            return 1, f'{node}: {transition} failed, now {after} (the node logs why)'
        return 0, f'{node}: {state} -> {after}'


def reset_client(*, node: str = '/twin', timeout_s: float = 5.0) -> tuple[int, str]:
    """Call the twin ``node``'s ``~/reset`` (std_srvs/Trigger): (0 reset, or 1 refused;
    and the node's answer). InputError when no such service answers."""
    if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
        raise InputError(f'reset: --timeout must be > 0 s, got {timeout_s!r}')
    node = node if node.startswith('/') else '/' + node
    with _session() as (ex, client):
        res = _call(ex, client, Trigger, _service(node, SERVICE_RESET), Trigger.Request(),
                    timeout_s)
    return (0 if res.success else 1), f'{node}: {res.message}'


@contextmanager
def _session():
    """A private context with one client node and its executor (torn down after)."""
    ctx = rclpy.Context()
    rclpy.init(args=None, context=ctx)
    client = ex = None
    try:
        client = rclpy.create_node(f'twin_client_{os.getpid()}', context=ctx,
                                   start_parameter_services=False)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(client)
        yield ex, client
    finally:
        if ex is not None:
            ex.shutdown()
        if client is not None:
            client.destroy_node()
        rclpy.shutdown(context=ctx)
