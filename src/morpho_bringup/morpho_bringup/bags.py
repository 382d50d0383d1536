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


class CorruptBag(ValueError):
    """A bag that opens but whose data is damaged: a chunk that does not decompress or
    decode, or fewer messages than the bag's own index counts. ``str()`` names the bag and,
    for MCAP, the first bad chunk."""

    def __init__(self, bag: str | Path, what: str):
        super().__init__(f"{bag}: damaged bag: {what}")


def _first_bad_chunk(reader) -> str:
    """Where the first damaged MCAP chunk of ``reader`` (an open AnyReader) is, '' if none is
    found. Each chunk is read on its own and its messages counted against the chunk's
    message index: rosbags skips, without a word, a message whose log time or channel id a
    flipped bit moved outside what the index says (1,580 of 3,646 gone, measured)."""
    try:
        from rosbags.rosbag2.storage_mcap import msgsrc
    except ImportError:                      # another rosbags layout: say less, not wrong
        return ""
    # AnyReader -> rosbag2 Reader -> its DirectoryReader -> one McapReader per file
    subs = [getattr(r, "storage", r) for r in getattr(reader, "readers", [])]
    for sub in subs:
        for storage in getattr(sub, "storages", []):
            chunks = getattr(storage, "chunks", None) or []
            cmap = {c.id: c for c in getattr(storage, "connections", [])}
            name = Path(getattr(storage, "path", "?")).name
            for i, ch in enumerate(chunks):
                where = f"chunk {i} of {len(chunks)} (byte {ch.chunk_start_offset} of {name})"
                try:
                    got_all = sum(1 for m in msgsrc(ch, cmap, -2**63, 2**63 - 1, storage.bio)
                                  if m.connection is not None)
                    got = sum(1 for m in msgsrc(ch, cmap, ch.message_start_time, ch.message_end_time + 1,
                                                storage.bio) if m.connection is not None)
                except Exception as exc:  # zstd/lz4 errors, checksum, truncated records
                    return f"{where}: {type(exc).__name__}: {exc}"
                want = sum(ch.channel_count.values())
                if got_all != want:
                    return f"{where}: {got_all} of its {want} indexed messages readable"
                if got != want:
                    return (f"{where}: {want - got} of its {want} messages lie outside its indexed time "
                            "range (the chunk index is damaged)")
    return ""


def bag_messages(reader, bag: str | Path, connections=None):
    """``reader.messages(connections)`` (all when None), with damage reported: a
    decompression or record error, or a read that yields fewer messages of a connection than
    the bag's metadata counts, raises :class:`CorruptBag` instead of a traceback or a short
    result that looks whole."""
    conns = list(reader.connections if connections is None else connections)
    got: dict = {}
    try:
        for conn, t_ns, raw in reader.messages(connections=conns):
            key = (conn.topic, conn.msgtype, conn.id)
            got[key] = got.get(key, 0) + 1
            yield conn, t_ns, raw
    except Exception as exc:          # rosbags, zstd, lz4 and struct all raise their own types
        where = _first_bad_chunk(reader)
        raise CorruptBag(bag, where or f"{type(exc).__name__}: {exc}") from None
    short = [(c.topic, got.get((c.topic, c.msgtype, c.id), 0), c.msgcount) for c in conns
             if got.get((c.topic, c.msgtype, c.id), 0) < (c.msgcount or 0)]
    if short:
        read, want = sum(g for _, g, _ in short), sum(w for _, _, w in short)
        where = _first_bad_chunk(reader)
        raise CorruptBag(bag, f"read {read} of the {want} messages its metadata counts on "
                              f"{', '.join(t for t, _, _ in short[:3])}{' ...' if len(short) > 3 else ''}"
                              + (f"; first bad: {where}" if where else ""))


def decode(reader, bag: str | Path, conn, raw, t_ns: int):
    """``reader.deserialize(raw, conn.msgtype)``; a message that does not decode is a CorruptBag."""
    try:
        return reader.deserialize(raw, conn.msgtype)
    except Exception as exc:
        raise CorruptBag(bag, f"a {conn.msgtype} message on {conn.topic} at bag time {t_ns * 1e-9:.3f} s "
                              f"does not decode ({type(exc).__name__}: {exc})") from None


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
        for seq, (conn, bag_t_ns, raw) in enumerate(bag_messages(reader, bag, conns)):
            msg = decode(reader, bag, conn, raw, bag_t_ns)
            hdr = getattr(msg, "header", None)
            ns = hdr.stamp.sec * 1_000_000_000 + hdr.stamp.nanosec if hdr is not None else bag_t_ns
            stamp = hdr.stamp.sec + hdr.stamp.nanosec * 1e-9 if hdr is not None else bag_t_ns * 1e-9
            out[conn.topic].append(Recorded(bag_t_ns * 1e-9, stamp, bytes(raw), msg, conn.msgtype, int(ns), seq))
    return out
