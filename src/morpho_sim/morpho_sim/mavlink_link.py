"""MAVLink 2 over UDP the way PX4 SITL's offboard link does it: listen on one port, send to another.

PX4 SITL (``mavlink start -u 14580 ... -o 14540``) receives on UDP 14580 and sends to 14540
on localhost, so a companion that binds 14540 (``udpin:127.0.0.1:14540``) hears it and its
replies come back to 14580. No rclpy; the parser is pymavlink's with robust parsing, so
garbage on the wire becomes BAD_DATA messages (counted), never an exception.

Fault injection: ``impair(direction) -> bool`` (e.g. :meth:`morpho_sim.faults.FaultInjector.drop_packet`
bound to the simulation clock) is asked for every datagram, 'up' for those received (to
the vehicle), 'down' for those sent; True drops it (counted in ``dropped``), like a lossy
or cut radio link. Whole datagrams are lost, as UDP loses them.
"""
from __future__ import annotations

import errno
import os
import socket

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

__all__ = ["UdpMavlinkLink", "free_udp_port"]

_MAX_DATAGRAM = 65535
_MAX_PAYLOAD = 1400          # stay below a typical MTU: a batch never fragments


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (for tests running side by side)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


class UdpMavlinkLink:
    """A bound UDP socket speaking MAVLink 2 to one fixed remote address."""

    def __init__(self, listen=("127.0.0.1", 14580), remote=("127.0.0.1", 14540),
                 system_id: int = 1, component_id: int = 1, impair=None):
        self.remote = (str(remote[0]), int(remote[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # no SO_REUSEADDR: a second simulator on the same port must fail loudly, not share it
        self.sock.bind((str(listen[0]), int(listen[1])))
        self.sock.setblocking(False)
        self.mav = mavlink2.MAVLink(None, srcSystem=int(system_id), srcComponent=int(component_id))
        self.mav.robust_parsing = True
        self.parse_errors = 0
        self.bytes_in = 0
        self.last_peer = None
        self.impair = impair
        self.dropped = {"up": 0, "down": 0}

    @property
    def port(self) -> int:
        return self.sock.getsockname()[1]

    def receive(self, max_datagrams: int = 2000) -> list:
        """Every message that has arrived (BAD_DATA included), oldest first; never raises."""
        out = []
        for _ in range(max_datagrams):
            try:
                data, peer = self.sock.recvfrom(_MAX_DATAGRAM)
            except BlockingIOError:
                break
            except OSError as exc:
                if exc.errno in (errno.ECONNREFUSED, errno.EAGAIN):
                    continue
                raise
            if self.impair is not None and self.impair("up"):
                self.dropped["up"] += 1
                continue
            self.bytes_in += len(data)
            self.last_peer = peer
            try:
                msgs = self.mav.parse_buffer(data) or []
            except Exception:  # noqa: BLE001 - a corrupt frame must not stop the link
                self.parse_errors += 1
                self.mav.buf = bytearray()
                self.mav.buf_index = 0
                continue
            out.extend(msgs)
        return out

    def send(self, msg) -> None:
        """Pack with this link's system/component id and sequence number and send."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.send_bytes(buf)

    def send_many(self, msgs) -> None:
        """Pack several messages into as few datagrams as fit (whole messages, at most
        ``_MAX_PAYLOAD`` bytes each), as PX4's mavlink module fills a UDP buffer per
        iteration: one system call instead of one per message."""
        batch, size = [], 0
        for msg in msgs:
            buf = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
            if batch and size + len(buf) > _MAX_PAYLOAD:
                self.send_bytes(b"".join(batch))
                batch, size = [], 0
            batch.append(buf)
            size += len(buf)
        if batch:
            self.send_bytes(b"".join(batch))

    def send_bytes(self, buf: bytes) -> None:
        if self.impair is not None and self.impair("down"):
            self.dropped["down"] += 1
            return
        try:
            self.sock.sendto(buf, self.remote)
        except OSError as exc:   # nobody listening yet (ICMP port unreachable): like PX4, keep going
            if exc.errno not in (errno.ECONNREFUSED, errno.ENETUNREACH, errno.EAGAIN):
                raise

    def close(self) -> None:
        self.sock.close()
