"""On a ``udpin:`` URL the bridge answers its autopilot only (issue 26, item 6).

pymavlink's udpin sends to every address that ever sent it a datagram. Here: sockets on
loopback play PX4 (system 1), a GCS (system 255) and a sender of garbage; only PX4 may hear
from the bridge.
"""
import os
import random
import socket
import sys
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.mav import PeerLockedUdpin  # noqa: E402

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    return s


def heartbeat(sysid: int, compid: int = 1) -> bytes:
    enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return enc.heartbeat_encode(2, 12, 1, P.encode_custom_mode(4, 3), 3).pack(enc)


def drain(sock) -> list[bytes]:
    out = []
    while True:
        try:
            out.append(sock.recv(65535))
        except BlockingIOError:
            return out


def test_the_first_autopilot_sender_is_the_only_peer_and_a_silent_one_is_released():
    port = free_port()
    conn = PeerLockedUdpin("127.0.0.1", port, 1, 0.3, source_system=1, source_component=191)
    garbage, gcs, px4, px4_again = udp(), udp(), udp(), udp()
    try:
        dest = ("127.0.0.1", port)
        garbage.sendto(bytes(random.Random(1).randrange(256) for _ in range(40)), dest)
        gcs.sendto(heartbeat(255, 190), dest)          # valid MAVLink, but not the autopilot
        time.sleep(0.05)
        for _ in range(4):
            conn.recv_msg()
        conn.mav.send(conn.mav.heartbeat_encode(18, 8, 0, 0, 4))
        assert conn.peer is None and conn.dropped == 2
        px4.sendto(heartbeat(1), dest)
        time.sleep(0.05)
        m = None
        for _ in range(4):
            m = m or conn.recv_msg()
        assert m is not None and m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 1
        assert conn.peer == px4.getsockname()
        garbage.sendto(b"\xfd" + bytes(30), dest)
        gcs.sendto(heartbeat(255, 190), dest)
        time.sleep(0.05)
        for _ in range(4):
            conn.recv_msg()
        conn.mav.send(conn.mav.heartbeat_encode(18, 8, 0, 0, 4))
        time.sleep(0.05)
        assert len(drain(px4)) == 1 and drain(gcs) == [] and drain(garbage) == []
        assert conn.dropped == 4
        # PX4 gone quiet longer than release_after_s; it comes back from another port
        time.sleep(0.4)
        px4_again.sendto(heartbeat(1), dest)
        time.sleep(0.05)
        for _ in range(4):
            conn.recv_msg()
        assert conn.peer == px4_again.getsockname()
        assert any("released" in e for e in conn.events)
    finally:
        conn.close()
        for s in (garbage, gcs, px4, px4_again):
            s.close()


@pytest.mark.ros
def test_the_bridge_process_sends_nothing_to_other_udp_senders(processes):
    port = free_port()
    proc = processes.start([str(BIN / "px4_bridge"), "--ros-args", "-p", f"fcu_url:=udpin:127.0.0.1:{port}",
                            "-p", "setpoint_mode:=attitude", "-p", "link_timeout_s:=1.5"], "bridge_peer")
    garbage, gcs, px4 = udp(), udp(), udp()
    rng = random.Random(7)
    dest = ("127.0.0.1", port)
    got = {"garbage": 0, "gcs": 0}
    from_bridge = []
    dec = mav.MAVLink(None)
    dec.robust_parsing = True
    try:
        t0 = time.monotonic()
        next_hb = 0.0
        while time.monotonic() - t0 < 20.0:
            now = time.monotonic() - t0
            garbage.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 60))), dest)
            gcs.sendto(heartbeat(255, 190), dest)
            if now > 2.0 and now >= next_hb:           # PX4 speaks after the others
                px4.sendto(heartbeat(1), dest)
                next_hb = now + 0.25
            got["garbage"] += len(drain(garbage))
            got["gcs"] += len(drain(gcs))
            for data in drain(px4):
                from_bridge += [m for m in dec.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
            if now > 6.0 and any(m.get_type() == "COMMAND_LONG" for m in from_bridge):
                break
            assert proc.poll() is None, processes.log_text(proc)
            time.sleep(0.02)
        assert any(m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 191 for m in from_bridge), \
            processes.log_text(proc)
        assert any(m.get_type() == "COMMAND_LONG" for m in from_bridge)
        assert got == {"garbage": 0, "gcs": 0}
        deadline = time.monotonic() + 5.0
        while "the only address the bridge answers" not in processes.log_text(proc) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert f"MAVLink peer 127.0.0.1:{px4.getsockname()[1]}" in processes.log_text(proc)
    finally:
        for s in (garbage, gcs, px4):
            s.close()
