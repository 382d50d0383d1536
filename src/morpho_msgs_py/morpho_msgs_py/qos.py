"""QoS profiles of the topic contract (imports rclpy; keep it out of pure modules)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from .topics import topic

#: sensor: newest sample wins, best effort would drop on shared memory under load, so keep
#: reliable with a short queue; setpoint: reliable, depth 1 (stale setpoints are useless);
#: status: reliable, transient local so late joiners see the last status; clock: depth 1.
PROFILES = {
    "sensor": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE),
    "setpoint": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE),
    "status": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL),
    "clock": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE),
}


def qos_for(name: str) -> QoSProfile:
    """The QoS profile of a contract topic."""
    return PROFILES[topic(name).qos]
