"""The simulator's UDP MAVLink link: PX4 SITL's port pattern, robust to garbage."""
import os
import random
import socket
import time

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_sim.mavlink_link import UdpMavlinkLink, free_udp_port  # noqa: E402


def wait_receive(link, n=1, timeout=2.0):
    out = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        out += link.receive()
        time.sleep(0.005)
    return out


def test_listen_and_send_ports_like_px4_sitl():
    p_px4, p_companion = free_udp_port(), free_udp_port()
    px4 = UdpMavlinkLink(("127.0.0.1", p_px4), ("127.0.0.1", p_companion), 1, 1)
    companion = UdpMavlinkLink(("127.0.0.1", p_companion), ("127.0.0.1", p_px4), 1, 191)
    try:
        hb = px4.mav.heartbeat_encode(2, 12, 0, 0, 3)
        px4.send(hb)
        px4.send(hb)
        got = wait_receive(companion, 2)
        assert [m.get_type() for m in got] == ["HEARTBEAT", "HEARTBEAT"]
        assert (got[0].get_srcSystem(), got[0].get_srcComponent()) == (1, 1)
        assert got[1].get_seq() == (got[0].get_seq() + 1) % 256
        assert companion.last_peer == ("127.0.0.1", p_px4)       # replies go back to the listen port
        companion.send(companion.mav.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))
        (cmd,), = [wait_receive(px4, 1)]
        assert cmd.get_type() == "COMMAND_LONG" and cmd.command == 400 and cmd.get_srcComponent() == 191
    finally:
        px4.close()
        companion.close()


def test_garbage_becomes_bad_data_and_the_link_keeps_working():
    p_a, p_b = free_udp_port(), free_udp_port()
    a = UdpMavlinkLink(("127.0.0.1", p_a), ("127.0.0.1", p_b))
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        rng = random.Random(1)
        for _ in range(50):
            raw.sendto(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 400))), ("127.0.0.1", p_a))
        enc = mav.MAVLink(None, srcSystem=1, srcComponent=191)
        for _ in range(3):
            raw.sendto(enc.heartbeat_encode(18, 8, 0, 0, 4).pack(enc), ("127.0.0.1", p_a))
        time.sleep(0.1)
        msgs = a.receive()
        assert any(m.get_type() == "BAD_DATA" for m in msgs)
        assert sum(m.get_type() == "HEARTBEAT" for m in msgs) >= 2
    finally:
        raw.close()
        a.close()


def test_sending_to_nobody_does_not_raise_and_a_taken_port_does():
    p = free_udp_port()
    a = UdpMavlinkLink(("127.0.0.1", p), ("127.0.0.1", free_udp_port()))
    try:
        for _ in range(5):
            a.send(a.mav.heartbeat_encode(2, 12, 0, 0, 3))
            a.receive()
        with pytest.raises(OSError):
            UdpMavlinkLink(("127.0.0.1", p), ("127.0.0.1", 9))
    finally:
        a.close()
