"""Rosbag2 recorder over raw (serialized) subscriptions, written with `rosbags`.

Messages are written exactly as received (CDR bytes, never re-encoded), with the real type
names and definitions (from rosbags' Jazzy typestore), MCAP by default or sqlite3, and the
offered QoS of each topic in ``metadata.yaml`` (``ros2 bag play`` republishes the latched
topics transient-local, like their publishers). Topics are chosen by exact names and
fnmatch patterns (``patterns``: a name without wildcards is an exact name). The topic
contract's topics that match are subscribed at once (so a node's first messages are not
lost while discovery runs); any other matching topic is picked up as it appears in the
graph. ``compress=True`` writes zstd-compressed MCAP chunks (a standard MCAP that
``ros2 bag`` and the ``mcap`` readers decode). At the end :meth:`BagRecorder.close`
returns, per topic, how many messages were received and written.

**QoS as ``ros2 bag record`` chooses it.** Each subscription matches what the topic's
publishers offer (:func:`adapted_qos`, from ``get_publishers_info_by_topic``): reliable only
when every publisher is reliable, transient local only when every publisher is. A mocap
driver publishing best effort (vrpn_mocap) is therefore recorded: when such a publisher
appears on a topic already subscribed reliably, the subscription is replaced by a
best-effort one (messages of the topic's other publishers can be missed while the new
subscription is discovered; mixed-QoS publishers on one topic are rare).

**Transforms.** tf2_msgs has no Python wheel, so nothing in a wheel-based stack broadcasts
``/tf``. The recorder writes it into the bag itself (``transforms=True``, the default),
serialized with rosbags' typestore, from the messages it records: ``map -> base_link`` per
``/morpho/odometry`` sample, ``base_link -> upper_arm / lower_arm / fc`` per
``/morpho/fold/state`` sample, and ``/tf_static`` (offered transient local) once, at the first
recorded message: ``map -> map_ned``, ``base_link -> base_link_frd``, ``fc -> imu_frd`` and the
rotor frames (:mod:`morpho_msgs_py.viz`, :mod:`morpho_model.parts`). Foxglove's 3D panel then
replays any run. Where a real ``/tf`` is recorded (``patterns`` match it), none is made up.
"""
from __future__ import annotations

import fnmatch
import importlib
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.typesys import Stores, get_typestore

from morpho_msgs_py import qos

STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
DEFAULT_PATTERNS = ("/morpho/*", "/mocap/*", "/diagnostics")

#: Record reliably with a deep queue so a busy recorder drops nothing.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
RECORD_QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)

TF, TF_STATIC = "/tf", "/tf_static"
TF_TYPE = "tf2_msgs/msg/TFMessage"
#: offered as tf2's broadcasters offer them (morpho_msgs_py.qos), so ``ros2 bag play`` latches /tf_static
TF_QOS, TF_STATIC_QOS = qos.TF, qos.TF_STATIC


def bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags writes it into metadata.yaml (offered_qos_profiles)."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, max(1, int(profile.depth)),
               QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
               else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def adapted_qos(offered: list[QoSProfile], default: QoSProfile) -> QoSProfile:
    """The subscription that matches every offered profile, as ``ros2 bag record`` picks it:
    reliable if all publishers are reliable (else best effort), transient local if all are
    (else volatile); ``default`` without publishers. Deep queue either way."""
    if not offered:
        return default
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    base = RECORD_QOS_LATCHED if latched else RECORD_QOS
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=base.depth,
                      reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=base.durability)


def compatible(sub: QoSProfile, pub: QoSProfile) -> bool:
    """DDS request/offer: a reliable reader needs a reliable writer, a transient-local reader
    a transient-local writer."""
    if sub.reliability == ReliabilityPolicy.RELIABLE and pub.reliability != ReliabilityPolicy.RELIABLE:
        return False
    return not (sub.durability == DurabilityPolicy.TRANSIENT_LOCAL
                and pub.durability != DurabilityPolicy.TRANSIENT_LOCAL)


def message_class(type_name: str):
    """Python class of a ROS interface name such as 'nav_msgs/msg/Odometry'."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def _importable(type_name: str) -> bool:
    try:
        message_class(type_name)
    except (ImportError, AttributeError):
        return False
    return True


@dataclass
class TopicCount:
    type: str
    received: int = 0
    written: int = 0


class TransformWriter:
    """Writes ``/tf`` and ``/tf_static`` (tf2_msgs/TFMessage, CDR by rosbags) from the
    recorded odometry and fold state. Called under the recorder's lock."""

    def __init__(self, writer: Writer, typestore, vehicle):
        # imported once here, not per message (about 185 a second in flight)
        from nav_msgs.msg import Odometry
        from sensor_msgs.msg import JointState

        from morpho_model.parts import part_poses_frd, rotor_mounts_frd

        from morpho_msgs_py import convert, viz

        self.writer, self.ts, self.vehicle = writer, typestore, vehicle
        self.viz, self.convert, self.part_poses_frd = viz, convert, part_poses_frd
        self._Odometry, self._JointState = Odometry, JointState
        self.static = viz.static_transforms(rotor_mounts_frd(vehicle))
        self.tf_conn = writer.add_connection(TF, TF_TYPE, typestore=typestore,
                                             offered_qos_profiles=[bag_qos(TF_QOS)])
        self.static_conn = writer.add_connection(TF_STATIC, TF_TYPE, typestore=typestore,
                                                 offered_qos_profiles=[bag_qos(TF_STATIC_QOS)])
        self.static_written = False
        self.written = {TF: 0, TF_STATIC: 0}
        self.rejected = 0
        self._last_alpha = None
        self._parts = None
        T = typestore.types
        self._TF, self._TS = T[TF_TYPE], T["geometry_msgs/msg/TransformStamped"]
        self._Header, self._Time = T["std_msgs/msg/Header"], T["builtin_interfaces/msg/Time"]
        self._Transform, self._V3, self._Q = (T["geometry_msgs/msg/Transform"], T["geometry_msgs/msg/Vector3"],
                                              T["geometry_msgs/msg/Quaternion"])

    def _serialize(self, t: float, tfs) -> bytes:
        sec = int(t // 1)
        nsec = min(999_999_999, int(round((t - sec) * 1e9)))
        stamp = self._Time(sec=sec, nanosec=nsec)
        msgs = [self._TS(header=self._Header(stamp=stamp, frame_id=tf.parent), child_frame_id=tf.child,
                         transform=self._Transform(translation=self._V3(*tf.translation),
                                                   rotation=self._Q(*tf.rotation)))
                for tf in tfs]
        return self.ts.serialize_cdr(self._TF(transforms=msgs), TF_TYPE)

    def on_message(self, topic: str, data: bytes, now_ns: int) -> None:
        if not self.static_written:
            self.writer.write(self.static_conn, now_ns, self._serialize(now_ns * 1e-9, self.static))
            self.static_written = True
            self.written[TF_STATIC] += 1
        if topic not in ("/morpho/odometry", "/morpho/fold/state"):
            return
        convert = self.convert
        try:
            if topic == "/morpho/odometry":
                o = convert.odometry_from_msg(deserialize_message(data, self._Odometry))
                t, tfs = o.t, [self.viz.body_transform(o.pos_ned, o.quat_xyzw)]
            else:
                t, alpha, _ = convert.fold_from_msg(deserialize_message(data, self._JointState))
                if alpha != self._last_alpha:
                    self._parts, self._last_alpha = self.part_poses_frd(alpha, self.vehicle), alpha
                tfs = self.viz.part_transforms(self._parts)
        except (convert.NonFiniteMessage, ValueError):
            self.rejected += 1          # recorded as received; it has no transform
            return
        self.writer.write(self.tf_conn, now_ns, self._serialize(t, tfs))
        self.written[TF] += 1


@dataclass
class BagRecorder:
    node: Node
    path: Path
    patterns: tuple[str, ...] = DEFAULT_PATTERNS
    storage: str = "mcap"
    compress: bool = False
    transforms: bool = True
    vehicle: object = None
    counts: dict[str, TopicCount] = field(default_factory=dict)

    def __post_init__(self):
        if self.storage not in STORAGE:
            raise ValueError(f"storage must be one of {sorted(STORAGE)}, got {self.storage!r}")
        self.path = Path(self.path)
        if self.path.exists():
            raise FileExistsError(f"bag {self.path} already exists")
        if isinstance(self.patterns, str):
            self.patterns = (self.patterns,)
        self.patterns = tuple(self.patterns)
        if not self.patterns:
            raise ValueError("patterns must name at least one topic or pattern")
        if self.compress and self.storage != "mcap":
            raise ValueError("compress needs storage 'mcap' (zstd chunks)")
        self.typestore = get_typestore(Stores.ROS2_JAZZY)
        self.writer = Writer(self.path, version=8, storage_plugin=STORAGE[self.storage])
        if self.compress:
            self.writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self.writer.open()
        self.lock = threading.Lock()
        self.connections = {}
        self.subs: dict[str, tuple] = {}          # topic -> (subscription, its QoS)
        self.closed = False
        self.last_rx_ns: dict[str, int] = {}
        self.last_rx_wall: dict[str, float] = {}
        self.taps: dict[str, tuple] = {}
        self.tf = None
        if (self.transforms and not (self.wants(TF) and _importable(TF_TYPE))
                and (self.wants("/morpho/odometry") or self.wants("/morpho/fold/state"))):
            if self.vehicle is None:
                from morpho_model.vehicle import load_vehicle

                self.vehicle = load_vehicle()
            self.tf = TransformWriter(self.writer, self.typestore, self.vehicle)
        self.subscribe_contract()
        self.discover()
        self.timer = self.node.create_timer(0.5, self.discover)

    def wants(self, topic: str) -> bool:
        return any(fnmatch.fnmatchcase(topic, p) for p in self.patterns)

    def subscribe_contract(self) -> None:
        """Subscribe now to every topic of the contract that matches (its type is known)."""
        from morpho_msgs_py.topics import TOPICS

        for name, t in TOPICS.items():
            if name in self.connections or not self.wants(name):
                continue
            if not _importable(t.type):              # e.g. tf2_msgs, which has no wheel
                self.node.get_logger().warn(f"recorder: {t.type} is not installed; {name} not recorded")
                self.connections[name] = None
                continue
            self.add_topic(name, t.type)

    def offered(self, topic: str) -> list[QoSProfile]:
        return [i.qos_profile for i in self.node.get_publishers_info_by_topic(topic)]

    def discover(self) -> None:
        """Subscribe to every matching topic now in the graph, and re-subscribe where a
        publisher's QoS does not match ours (called periodically)."""
        for topic, types in self.node.get_topic_names_and_types():
            if not self.wants(topic) or not types:
                continue
            if topic in self.connections:
                self.readapt(topic)
                continue
            type_name = types[0]
            if type_name not in self.typestore.types or not _importable(type_name):
                self.node.get_logger().warn(f"recorder: no definition or no Python message for {type_name}; "
                                            f"{topic} not recorded")
                self.connections[topic] = None
                continue
            self.add_topic(topic, type_name)

    def _default_qos(self, topic: str) -> QoSProfile:
        from morpho_msgs_py.topics import TOPICS

        if topic in TOPICS:
            from morpho_msgs_py.qos import qos_for

            latched = qos_for(topic).durability == DurabilityPolicy.TRANSIENT_LOCAL
            return RECORD_QOS_LATCHED if latched else RECORD_QOS
        return RECORD_QOS

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        sub = self.node.create_subscription(message_class(type_name), topic,
                                            lambda data, t=topic: self.on_message(t, data), qos, raw=True)
        self.subs[topic] = (sub, qos)

    def add_topic(self, topic: str, type_name: str) -> None:
        from morpho_msgs_py.topics import TOPICS

        offered = self.offered(topic)
        qos = adapted_qos(offered, self._default_qos(topic))
        if offered:
            profiles = [bag_qos(p) for p in offered]
        elif topic in TOPICS:
            from morpho_msgs_py.qos import qos_for

            profiles = [bag_qos(qos_for(topic))]
        else:
            profiles = [bag_qos(qos)]
        with self.lock:
            self.connections[topic] = self.writer.add_connection(
                topic, type_name, typestore=self.typestore, offered_qos_profiles=profiles)
        self.counts[topic] = TopicCount(type_name)
        self._subscribe(topic, type_name, qos)

    def readapt(self, topic: str) -> None:
        """A publisher our subscription cannot match (best effort, or volatile to our
        transient local) has appeared: subscribe again with a QoS that matches them all."""
        if topic not in self.subs or self.closed:
            return
        sub, qos = self.subs[topic]
        offered = self.offered(topic)
        if all(compatible(qos, p) for p in offered):
            return
        new = adapted_qos(offered, qos)
        self.node.get_logger().info(
            f"recorder: {topic} re-subscribed {new.reliability.name.lower()} / {new.durability.name.lower()} "
            "to match its publishers")
        self.node.destroy_subscription(sub)
        self._subscribe(topic, self.counts[topic].type, new)

    def tap(self, topic: str, msg_type, callback, every: int = 1) -> None:
        """Also hand every ``every``-th message of ``topic``, deserialised, to ``callback``."""
        self.taps[topic] = (msg_type, callback, max(1, int(every)))

    def on_message(self, topic: str, data: bytes) -> None:
        now_ns = self.node.get_clock().now().nanoseconds
        count = self.counts[topic]
        count.received += 1
        tap = self.taps.get(topic)
        if tap is not None and count.received % tap[2] == 0:
            tap[1](deserialize_message(data, tap[0]))
        self.last_rx_ns[topic] = now_ns
        self.last_rx_wall[topic] = time.monotonic()
        with self.lock:
            if self.closed:
                return
            self.writer.write(self.connections[topic], now_ns, data)
            if self.tf is not None:
                self.tf.on_message(topic, data, now_ns)
        count.written += 1

    def close(self) -> dict[str, TopicCount]:
        with self.lock:
            if not self.closed:
                self.closed = True
                self.node.destroy_timer(self.timer)
                for s, _ in self.subs.values():
                    self.node.destroy_subscription(s)
                self.writer.close()
        return self.counts
