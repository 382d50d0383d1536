"""Reading rosbag2 bags (MCAP or sqlite3) without rclpy: one opener for the flight data
(:mod:`morpho_bringup.flight_data`) and the replay harness (:mod:`morpho_bringup.replay`).

Messages are rosbags' deserialised dataclasses; :mod:`morpho_msgs_py.convert` decodes them
as it decodes rclpy messages (the same field names).
"""
from __future__ import annotations

import struct
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_STAMP = struct.Struct("<iI")


@contextmanager
def open_bag(bag: str | Path):
    """A rosbags AnyReader on ``bag`` with the Jazzy message types, closed on exit;
    FileNotFoundError for a missing path, ValueError naming it for an unreadable one."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    path = Path(bag)
    if not path.exists():
        raise FileNotFoundError(f"bag {path} does not exist")
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for broken bags
        raise ValueError(f"{path}: not a readable rosbag2 ({exc})") from None
    try:
        yield reader
    finally:
        reader.close()


def cdr_header_stamp(raw: bytes) -> float | None:
    """The header stamp (s) of a CDR message whose first field is a std_msgs/Header, read
    without deserialising: (int32 sec, uint32 nanosec) right after the 4-byte little-endian
    encapsulation header. None when ``raw`` is not little-endian CDR."""
    if len(raw) < 12 or raw[1] != 1:
        return None
    sec, nsec = _STAMP.unpack_from(raw, 4)
    return sec + nsec * 1e-9

@dataclass
class Recorded:
    """One recorded message: bag (receive) time, header stamp (bag time if none), CDR, message,
    and ``seq``, its place in the bag (the order the recorder received the messages in: bag
    times are only as fine as the recorder's clock, e.g. 20 ms steps of a 50 Hz /clock)."""

    bag_t: float
    stamp: float
    raw: bytes
    msg: Any
    msgtype: str
    stamp_ns: int = 0
    seq: int = 0

    @property
    def clock_s(self) -> float:
        """The stamp as a node's clock gives it (``nanoseconds * 1e-9``, which can differ in the
        last bit from ``sec + nanosec * 1e-9``: it matters where a timeout is compared)."""
        return self.stamp_ns * 1e-9


def read_topics(bag: str | Path, topics) -> dict[str, list[Recorded]]:
    """Messages of ``topics`` in recording order (per topic: the order they were published)."""
    wanted = set(topics)
    out: dict[str, list[Recorded]] = {t: [] for t in topics}
    with open_bag(bag) as reader:
        conns = [c for c in reader.connections if c.topic in wanted]
        # messages come sorted by bag time; among equal bag times in the order written
        for seq, (conn, bag_t_ns, raw) in enumerate(reader.messages(connections=conns)):
            msg = reader.deserialize(raw, conn.msgtype)
            hdr = getattr(msg, "header", None)
            ns = hdr.stamp.sec * 1_000_000_000 + hdr.stamp.nanosec if hdr is not None else bag_t_ns
            stamp = hdr.stamp.sec + hdr.stamp.nanosec * 1e-9 if hdr is not None else bag_t_ns * 1e-9
            out[conn.topic].append(Recorded(bag_t_ns * 1e-9, stamp, bytes(raw), msg, conn.msgtype, int(ns), seq))
    return out
