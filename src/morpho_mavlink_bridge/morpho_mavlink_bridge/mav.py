"""pymavlink for this package: import it only through this module, which takes it from
:mod:`morpho_model.mavlink` (the one import point, MAVLink 2 always) and adds the bridge's
link, :class:`PeerLockedUdpin`. No rclpy here.
"""
from __future__ import annotations

import errno
import socket
import time

from morpho_model.mavlink import encoder, mavlink2, mavutil

__all__ = ["mavutil", "mavlink2", "encoder", "PeerLockedUdpin"]


class PeerLockedUdpin(mavutil.mavudp):
    """A ``udpin:HOST:PORT`` link that answers one peer only.

    pymavlink's udpin sends every datagram to every address that ever sent it anything (its
    ``clients`` set), so a port scanner or a GCS on the same network would get the bridge's
    setpoints and commands. Here the peer is the first address whose datagram holds valid
    MAVLink (CRC-checked) from ``system_id``, the autopilot; until then nothing is sent and
    nothing else is read. Datagrams from any other address are dropped and counted
    (``dropped``). A peer silent for ``release_after_s`` is released (PX4 rebooted onto another
    port, SITL restarted): the next autopilot datagram locks again. ``events`` collects the
    lock/release lines for the node's log.
    """

    def __init__(self, host: str, port: int, system_id: int, release_after_s: float, **kwargs):
        super().__init__(f"{host}:{int(port)}", input=True, **kwargs)
        self.expected_system = int(system_id)
        self.release_after_s = float(release_after_s)
        self.peer: tuple | None = None
        self.peer_seen = 0.0
        self.dropped = 0
        self.events: list[str] = []

    def _from_autopilot(self, data: bytes) -> bool:
        parser = mavlink2.MAVLink(None)
        parser.robust_parsing = True
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - garbage never locks
            return False
        return any(m.get_type() != "BAD_DATA" and not m.get_type().startswith("UNKNOWN")
                   and m.get_srcSystem() == self.expected_system for m in msgs)

    def recv(self, n=None):
        try:
            data, addr = self.port.recvfrom(mavutil.UDP_MAX_PACKET_LEN)
        except socket.error as e:
            if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                return ""
            raise
        now = time.monotonic()
        if self.peer is not None and addr != self.peer and now - self.peer_seen > self.release_after_s:
            self.events.append(f"MAVLink peer {self.peer[0]}:{self.peer[1]} silent for "
                               f"{now - self.peer_seen:.1f} s: released")
            self.peer = None
        if self.peer is None:
            if not self._from_autopilot(data):
                self.dropped += 1
                return ""
            self.peer = addr
            self.events.append(f"MAVLink peer {addr[0]}:{addr[1]} (system {self.expected_system}): the only "
                               "address the bridge answers")
        elif addr != self.peer:
            self.dropped += 1
            return ""
        self.peer_seen = now
        self.clients = {addr}
        self.clients_last_alive = {addr: time.time()}
        return data

    def write(self, buf):
        if self.peer is None:
            return
        try:
            self.port.sendto(buf, self.peer)
        except socket.error:
            pass
