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


def _serial_pair(spec="serial:921600"):
    from morpho_sim.mavlink_link import SerialMavlinkLink
    from morpho_sim.uart_link import UartLink, parse_link_spec
    p_px4, p_companion = free_udp_port(), free_udp_port()
    udp = UdpMavlinkLink(("127.0.0.1", p_px4), ("127.0.0.1", p_companion), 1, 1)
    sizes = {i: c.unpacker.size + 12 for i, c in mav.mavlink_map.items()}
    px4 = SerialMavlinkLink(udp, UartLink(parse_link_spec(spec), sizes, (mav.MAVLINK_MSG_ID_HEARTBEAT,)))
    companion = UdpMavlinkLink(("127.0.0.1", p_companion), ("127.0.0.1", p_px4), 1, 191)
    return px4, companion


def test_serial_link_holds_frames_until_the_wire_delivers_them_and_stamps_answers_at_the_sample():
    px4, companion = _serial_pair()
    try:
        enc = px4.udp.mav
        px4.configure_streams({mav.MAVLINK_MSG_ID_HIGHRES_IMU: 0.004})
        imu = enc.highres_imu_encode(1_000_000, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 1013, 0, 0, 25, 0, 0)
        px4.offer(1.0, [imu], streams=True)
        frame = len(imu.get_msgbuf())
        assert px4.release(1.0 + 0.5 * frame / 92160) == []          # not all its bytes are out
        (msg, done), = px4.release(1.0 + 0.004)                     # delivered before the next step
        assert done == pytest.approx(1.0 + frame / 92160)
        got = wait_receive(companion, 1)
        assert [m.get_type() for m in got] == ["HIGHRES_IMU"]
        # the companion's answer carries the sample's time: queued when the sample arrived
        companion.send(companion.mav.set_actuator_control_target_encode(1_000_000, 0, 1, 1, [0.0] * 8))
        deadline = time.monotonic() + 2.0
        msgs = []
        while not msgs and time.monotonic() < deadline:
            msgs = px4.receive(1.0)
            time.sleep(0.002)
        assert [m.get_type() for m in msgs] == ["SET_ACTUATOR_CONTROL_TARGET"]
        up = len(msgs[0].get_msgbuf())
        arrival = done + up / 92160
        assert px4.deliver(arrival - 1e-6) == []                    # PX4 cannot have it yet
        assert [m.get_type() for m in px4.deliver(arrival)] == ["SET_ACTUATOR_CONTROL_TARGET"]
        s = px4.uart.summary()
        assert (s["down"]["frames"], s["down"]["bytes"]) == (1, frame)
        assert (s["up"]["frames"], s["up"]["bytes"]) == (1, up)
    finally:
        px4.close()
        companion.close()


def test_serial_link_replies_are_not_rate_scaled_but_streams_are():
    px4, companion = _serial_pair("serial:9600")               # 480 B/s for PX4's streams
    try:
        enc = px4.udp.mav
        imu_id = mav.MAVLINK_MSG_ID_HIGHRES_IMU
        px4.configure_streams({imu_id: 0.004})
        assert px4.uart.scheduler.rate_mult < 1.0
        imus = [enc.highres_imu_encode(k, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 1013, 0, 0, 25, 0, 0) for k in range(2)]
        px4.offer(0.0, imus[:1], streams=True)
        px4.offer(0.004, imus[1:], streams=True)                # due again only after 4 ms / rate_mult
        px4.offer(0.004, [enc.command_ack_encode(400, 0, 0, 0, 255, 0)], streams=False)
        out = px4.release(10.0)
        assert [m.get_type() for m, _ in out] == ["HIGHRES_IMU", "COMMAND_ACK"]
    finally:
        px4.close()
        companion.close()
