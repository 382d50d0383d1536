"""QoS profiles of the topic contract (imports rclpy; keep it out of pure modules)."""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions, QoSPolicyKind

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
    # /diagnostics: volatile, as diagnostic_updater publishes it (tools match it; no replay of
    # old statuses to late joiners); one topic, a publisher per node: a reader keeps several
    # so that statuses arriving together from different nodes do not replace each other
    "diagnostics": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                              reliability=ReliabilityPolicy.RELIABLE,
                              durability=DurabilityPolicy.VOLATILE),
    "clock": QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE),
}


def qos_for(name: str) -> QoSProfile:
    """The QoS profile of a contract topic."""
    return PROFILES[topic(name).qos]


#: What the estimator subscribes mocap poses with: REP-2003's sensor-data profile (best
#: effort, keep last 5). Mocap drivers publish best effort (vrpn_mocap's default
#: ``sensor_data_qos``) or reliable (mocap4r2, our simulator); a best-effort subscription
#: matches both, a reliable one matches only the latter.
MOCAP_SUBSCRIPTION = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                                reliability=ReliabilityPolicy.BEST_EFFORT,
                                durability=DurabilityPolicy.VOLATILE)


def overridable() -> QoSOverridingOptions:
    """QoS overrides for a subscription: ``qos_overrides.<topic>.subscription.<policy>``
    (reliability, history, depth, durability) become parameters of the node, settable with
    ``--ros-args -p`` or a params file, as on any rclcpp/rclpy node that enables them."""
    return QoSOverridingOptions([QoSPolicyKind.RELIABILITY, QoSPolicyKind.HISTORY,
                                 QoSPolicyKind.DEPTH, QoSPolicyKind.DURABILITY], callback=_check_overridden)


#: Deepest queue an override may ask for (a typo of 1e9 would allocate for a billion samples).
MAX_DEPTH = 100_000


def qos_override_problem(qos: QoSProfile) -> str:
    """Why a profile with the ``qos_overrides.*`` parameters applied is unusable, or ''.

    The reason starts with ``<policy> = <value>:`` (node_params names the parameter from it).
    rclpy maps any member name of a policy enum, so ``reliability: unknown`` passes it and
    rcl then fails with "invalid allocator"; so does ``depth: -1``."""
    for policy in ("reliability", "durability", "history"):
        value = getattr(qos, policy)
        if value.name == "UNKNOWN":
            return f"{policy} = {value.name.lower()}: not a policy a subscription can ask for"
    if not 0 <= qos.depth <= MAX_DEPTH:
        return f"depth = {qos.depth}: must be in [1, {MAX_DEPTH}] (0 only with history keep_all)"
    if qos.history == HistoryPolicy.KEEP_LAST and qos.depth < 1:
        return f"depth = {qos.depth}: must be in [1, {MAX_DEPTH}] with history keep_last"
    return ""


def _check_overridden(qos: QoSProfile):
    """rclpy's QoS-override callback: :func:`qos_override_problem` as a QosCallbackResult
    (an unsuccessful one makes rclpy raise InvalidQosOverridesError, which run_node reports
    as one line naming the parameter)."""
    from rclpy.qos_overriding_options import QosCallbackResult

    reason = qos_override_problem(qos)
    return QosCallbackResult(successful=not reason, reason=reason)


def reliable_subscription(topic_name: str) -> dict:
    """The parameter override that makes an overridable subscription on ``topic_name``
    reliable: for a simulator or a bag replay, whose reliable publisher should lose nothing
    to best-effort delivery (under load, shared memory drops best-effort samples)."""
    return {f"qos_overrides.{topic_name}.subscription.reliability": "reliable"}


#: What tf2's broadcasters offer: /tf reliable, volatile, depth 100; /tf_static reliable,
#: transient local, depth 1 (late joiners get the fixed frames).
TF = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE)
TF_STATIC = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: A viewer's inputs (the visualizer): the newest sample is all a picture needs; best effort
#: matches any publisher.
NEWEST = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.BEST_EFFORT,
                    durability=DurabilityPolicy.VOLATILE)


def publisher(node, msg_type, name: str):
    """``node.create_publisher`` on contract topic ``name`` with its QoS (the name said once)."""
    return node.create_publisher(msg_type, name, qos_for(name))


def subscription(node, msg_type, name: str, callback):
    """``node.create_subscription`` on contract topic ``name`` with its QoS."""
    return node.create_subscription(msg_type, name, callback, qos_for(name))
