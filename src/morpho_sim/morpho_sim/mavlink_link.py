"""MAVLink 2 over UDP the way PX4 SITL's offboard link does it: listen on one port, send to another.

PX4 SITL (``mavlink start -u 14580 ... -o 14540``) receives on UDP 14580 and sends to 14540
on localhost, so a companion that binds 14540 (``udpin:127.0.0.1:14540``) hears it and its
replies come back to 14580. No rclpy; the parser is pymavlink's with robust parsing, so
garbage on the wire becomes BAD_DATA messages (counted), never an exception.

Fault injection: ``impair(direction) -> bool`` (e.g. :meth:`morpho_sim.faults.FaultInjector.drop_packet`
bound to the simulation clock) is asked for every datagram, 'up' for those received (to
the vehicle), 'down' for those sent; True drops it (counted in ``dropped``), like a lossy
or cut radio link. Whole datagrams are lost, as UDP loses them.

:class:`SerialMavlinkLink`: the same socket behind a UART model (:mod:`morpho_sim.uart_link`)
on simulated time, for ``sim`` parameter ``link`` ``serial:BAUD``.
"""
from __future__ import annotations

import errno
import socket

from morpho_model.mavlink import mavlink2  # noqa: E402

__all__ = ["UdpMavlinkLink", "SerialMavlinkLink", "free_udp_port"]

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

    def pack(self, msg) -> bytes:
        """The MAVLink 2 frame of ``msg`` with this link's ids and the next sequence number."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return buf

    def send(self, msg) -> None:
        """Pack with this link's system/component id and sequence number and send."""
        self.send_bytes(self.pack(msg))

    def send_many(self, msgs) -> None:
        """Pack several messages into as few datagrams as fit (whole messages, at most
        ``_MAX_PAYLOAD`` bytes each), as PX4's mavlink module fills a UDP buffer per
        iteration: one system call instead of one per message."""
        self.send_frames(self.pack(msg) for msg in msgs)

    def send_frames(self, frames) -> None:
        """Send packed frames, as few datagrams as fit (see :meth:`send_many`)."""
        batch, size = [], 0
        for buf in frames:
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


class SerialMavlinkLink:
    """The UDP link with a UART between the vehicle and the companion, on simulated time.

    The datagrams still travel over loopback UDP, but each frame first crosses the
    :class:`morpho_sim.uart_link.UartLink` model: the vehicle's stream messages pass PX4's
    stream-rate scheduler, both directions queue for the wire, and a frame leaves the model
    only once its last byte is out. The simulator is frozen while the stack computes
    (lockstep), so on simulated time the stack answers at once; what the link adds is its
    serialization time (docs/serial-link.md):

    * downlink: frames offered after a step at ``t`` go out over UDP at the last step
      boundary before their delivery time (:meth:`release`, called with the next step's
      time), so the stack sees a frame the simulation has not reached yet, but only one that
      is delivered before the next step;
    * uplink: a received frame is queued at the simulated time it was sent: an actuator
      setpoint at the delivery time of the HIGHRES_IMU it answers (``time_usec``), anything
      else at the current time; PX4 handles it at the first step that starts at or after its
      delivery (:meth:`deliver`).
    """

    def __init__(self, udp: UdpMavlinkLink, uart):
        self.udp = udp
        self.uart = uart
        self._imu_delivered: dict[int, float] = {}

    @property
    def sock(self):
        return self.udp.sock

    def configure_streams(self, intervals: dict) -> None:
        self.uart.scheduler.configure(intervals)

    def offer(self, t: float, msgs, streams: bool) -> None:
        """Queue the vehicle's messages produced at ``t``. ``streams``: they come from PX4's
        stream scheduler (telemetry), so the rate scaling applies to the stream ids; else
        they are replies (ACKs, parameters, requested messages), sent as they are."""
        sched = self.uart.scheduler
        for msg in msgs:
            mid = msg.get_msgId()
            if streams and sched.is_stream(mid) and not sched.admit(mid, t):
                continue                      # PX4 would not have sent it: no frame, no sequence number
            frame = self.udp.pack(msg)        # packed (sequence consumed) even if the buffer is full, as PX4
            self.uart.offer_down(t, mid, len(frame), (msg, frame))

    def release(self, t_until: float) -> list:
        """Send every downlink frame delivered by ``t_until``; (message, delivery time) of each."""
        out = self.uart.down.deliver(t_until)
        if not out:
            return []
        self.udp.send_frames(frame for _, (_, frame) in out)
        released = []
        for done, (msg, _) in out:
            if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU:
                self._imu_delivered[msg.time_usec] = done
                while len(self._imu_delivered) > 256:
                    self._imu_delivered.pop(next(iter(self._imu_delivered)))
            released.append((msg, done))
        return released

    def receive(self, t: float) -> list:
        """Take what the companion sent (UDP) into the uplink queue; the messages taken."""
        msgs = self.udp.receive()
        for msg in msgs:
            sent_at = t
            mtype = msg.get_type()
            if mtype == "SET_ACTUATOR_CONTROL_TARGET":
                sent_at = max(t, self._imu_delivered.get(msg.time_usec, t))
            if mtype == "BAD_DATA":
                nbytes, mid = len(msg.data), -1
            else:
                nbytes, mid = len(msg.get_msgbuf()), msg.get_msgId()
            self.uart.offer_up(sent_at, mid, nbytes, msg)
        return msgs

    def deliver(self, t: float) -> list:
        """The companion's messages whose last byte reached the vehicle by ``t``, in order."""
        return [msg for _, msg in self.uart.up.deliver(t)]

    def close(self) -> None:
        self.udp.close()
