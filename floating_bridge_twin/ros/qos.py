"""rclpy QoS profiles of the topic contract (:mod:`floating_bridge_twin.io.contract`)."""

from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from floating_bridge_twin.io.contract import TOPICS, Qos

__all__ = ['qos_profile', 'topic_qos']

_RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
                'best_effort': ReliabilityPolicy.BEST_EFFORT}
_DURABILITY = {'volatile': DurabilityPolicy.VOLATILE,
               'transient_local': DurabilityPolicy.TRANSIENT_LOCAL}
_HISTORY = {'keep_last': HistoryPolicy.KEEP_LAST}


def qos_profile(q: Qos, depth: int | None = None) -> QoSProfile:
    """The rclpy profile of ``q`` (``depth`` overrides its depth, messages)."""
    return QoSProfile(history=_HISTORY[q.history], depth=q.depth if depth is None else depth,
                      reliability=_RELIABILITY[q.reliability],
                      durability=_DURABILITY[q.durability])


def topic_qos(name: str, depth: int | None = None) -> QoSProfile:
    """The rclpy profile of the contract topic ``name``."""
    return qos_profile(TOPICS[name].qos, depth)
