"""The twin node's services (besides the lifecycle ones of the managed node).

``~/reset`` (``std_srvs/srv/Trigger``; ``/twin/reset``, or ``/<ns>/twin/reset`` when
namespaced): restart the twin from its unloaded equilibrium with no vehicle
(:meth:`~floating_bridge_twin.runtime.twin.Twin.reset`), keeping the recording, the
counters and the parameters. The reset is logged and published (and so recorded) on
``diagnostics`` as the status ``<node name>: reset`` (while the managed node is
inactive: recorded and logged, not published); the response says what was done.
Refused (``success`` false) while the managed node is not configured.
"""

from __future__ import annotations

from std_srvs.srv import Trigger

from floating_bridge_twin.io.contract import SERVICE_RESET, TOPIC_DIAG
from floating_bridge_twin.viz.live import status_fields

__all__ = ['add_services', 'reset_twin']


def reset_twin(node, reason: str) -> tuple[bool, str]:
    """Reset ``node``'s twin now (see the module docstring): (success, message)."""
    rt = node.runtime
    if rt is None:
        return False, 'the twin is not configured (lifecycle state unconfigured): nothing to reset'
    now = node.get_clock().now().nanoseconds
    report = rt.reset(now, reason)
    msg = node.status_msg(report, now)
    if node._timer is not None:         # running: published and recorded
        node._send(TOPIC_DIAG, msg, now)
    else:                               # inactive (paused): recorded only, no publishing
        node._record(node.pubs[TOPIC_DIAG].topic_name, msg, now)
    if node.live is not None and node.live.active:
        node.live.event(now, status_fields(msg.status[0]))
    return True, report.message


def add_services(node):
    """Create the node's ``~/reset`` service; returns it."""
    def on_reset(_request, response):
        response.success, response.message = reset_twin(node, 'reset service called')
        return response
    return node.create_service(Trigger, SERVICE_RESET, on_reset)
