"""Rosbag2 recorder over raw (serialized) subscriptions, written with `rosbags`.

Messages are written exactly as received (CDR bytes, never re-encoded), with the real type
names and definitions (from rosbags' Jazzy typestore), MCAP by default or sqlite3, and the
offered QoS of each topic in ``metadata.yaml`` (``ros2 bag play`` republishes the status
topics transient-local, like their publishers). Topics are chosen by exact names and
fnmatch patterns (``patterns``: a name without wildcards is an exact name). The topic
contract's topics that match are subscribed at once (so a node's first messages are not
lost while discovery runs); any other matching topic is picked up as it appears in the
graph. ``compress=True`` writes zstd-compressed MCAP chunks (a standard MCAP that
``ros2 bag`` and the ``mcap`` readers decode). At the end :meth:`BagRecorder.close`
returns, per topic, how many messages were received and written.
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

STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
DEFAULT_PATTERNS = ("/morpho/*", "/mocap/*")

#: Record reliably with a deep queue so a busy recorder drops nothing.
RECORD_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                        reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
RECORD_QOS_LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                reliability=ReliabilityPolicy.RELIABLE,
                                durability=DurabilityPolicy.TRANSIENT_LOCAL)


def bag_qos(profile: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags writes it into metadata.yaml (offered_qos_profiles)."""
    zero = QosTime(0, 0)
    return Qos(QosHistory.KEEP_LAST, profile.depth,
               QosReliability.RELIABLE if profile.reliability == ReliabilityPolicy.RELIABLE
               else QosReliability.BEST_EFFORT,
               QosDurability.TRANSIENT_LOCAL if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
               else QosDurability.VOLATILE,
               zero, zero, QosLiveliness.AUTOMATIC, zero, False)


def message_class(type_name: str):
    """Python class of a ROS interface name such as 'nav_msgs/msg/Odometry'."""
    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


@dataclass
class TopicCount:
    type: str
    received: int = 0
    written: int = 0


@dataclass
class BagRecorder:
    node: Node
    path: Path
    patterns: tuple[str, ...] = DEFAULT_PATTERNS
    storage: str = "mcap"
    compress: bool = False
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
        self.subs = []
        self.closed = False
        self.last_rx_ns: dict[str, int] = {}
        self.last_rx_wall: dict[str, float] = {}
        self.taps: dict[str, tuple] = {}
        self.subscribe_contract()
        self.discover()
        self.timer = self.node.create_timer(0.5, self.discover)

    def wants(self, topic: str) -> bool:
        return any(fnmatch.fnmatchcase(topic, p) for p in self.patterns)

    def subscribe_contract(self) -> None:
        """Subscribe now to every topic of the contract that matches (its type is known)."""
        from morpho_msgs_py.topics import TOPICS

        for name, t in TOPICS.items():
            if name not in self.connections and self.wants(name):
                self.add_topic(name, t.type)

    def discover(self) -> None:
        """Subscribe to every matching topic now in the graph (called periodically)."""
        for topic, types in self.node.get_topic_names_and_types():
            if topic in self.connections or not self.wants(topic) or not types:
                continue
            type_name = types[0]
            if type_name not in self.typestore.types:
                self.node.get_logger().warn(f"recorder: no definition for {type_name}; {topic} not recorded")
                self.connections[topic] = None
                continue
            self.add_topic(topic, type_name)

    def add_topic(self, topic: str, type_name: str) -> None:
        from morpho_msgs_py.topics import TOPICS

        latched = topic.endswith("/status")
        qos = RECORD_QOS_LATCHED if latched else RECORD_QOS
        offered = qos
        if topic in TOPICS:
            from morpho_msgs_py.qos import qos_for

            offered = qos_for(topic)
        with self.lock:
            self.connections[topic] = self.writer.add_connection(
                topic, type_name, typestore=self.typestore, offered_qos_profiles=[bag_qos(offered)])
        self.counts[topic] = TopicCount(type_name)
        self.subs.append(self.node.create_subscription(
            message_class(type_name), topic, lambda data, t=topic: self.on_message(t, data), qos, raw=True))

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
        count.written += 1

    def close(self) -> dict[str, TopicCount]:
        with self.lock:
            if not self.closed:
                self.closed = True
                self.node.destroy_timer(self.timer)
                for s in self.subs:
                    self.node.destroy_subscription(s)
                self.writer.close()
        return self.counts
