"""MAVLink fuzzing of the bridge (issue 8): >= 10^5 random and mutated packets.

The pure core (BridgeCore) is fed through a pymavlink parser exactly as the node feeds it
(robust parsing, ``on_mavlink`` per decoded message): valid common-dialect messages with
random fields, mutated frames, unknown message ids, wrong CRCs, truncated frames and random
bytes. The core must never raise, and its state (link, armed flag, mode, offboard flags,
pending commands, setpoints) may change only through a well-formed HEARTBEAT or COMMAND_ACK
from the vehicle. Then the px4_bridge process gets 5,000 such datagrams over loopback UDP
and must keep running and publishing /morpho/px4/status with the link up.
"""
from __future__ import annotations

import os
import random
import socket
import struct
import sys
import time
from pathlib import Path

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402

VEHICLE = load_vehicle()
N_PACKETS = 100_000
MSG_CLASSES = sorted(mav.mavlink_map.values(), key=lambda c: c.id)


def random_message(rng: random.Random, cls=None):
    """A message of the common dialect with every field random (any value its type allows)."""
    cls = cls or rng.choice(MSG_CLASSES)
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):      # constructor order
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            args.append(bytes(rng.randrange(32, 127) for _ in range(rng.randrange(0, max(n, 1) + 1))))
            continue

        def one():
            if ftype in ("float", "double"):
                return rng.choice([rng.uniform(-1e6, 1e6), float("nan"), float("inf"), -float("inf"),
                                   0.0, rng.uniform(-1, 1)])
            bits = int("".join(c for c in ftype if c.isdigit()) or 8)
            if ftype.startswith("u"):
                return rng.randrange(0, 2 ** bits)
            return rng.randrange(-(2 ** (bits - 1)), 2 ** (bits - 1))
        args.append([one() for _ in range(n)] if n else one())
    return cls(*args)


def pack(msg, sysid: int, compid: int, seq: int) -> bytes:
    enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    enc.seq = seq
    return msg.pack(enc)


def unknown_frame(rng: random.Random) -> bytes:
    """A MAVLink 2 frame with a message id no dialect defines (CRC without CRC_EXTRA)."""
    while True:
        msgid = rng.randrange(0, 2 ** 24)
        if msgid not in mav.mavlink_map:
            break
    payload = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 60)))
    hdr = struct.pack("<BBBBBBBHB", 0xFD, len(payload), 0, 0, rng.randrange(256), rng.randrange(1, 256),
                      rng.randrange(256), msgid & 0xFFFF, msgid >> 16)
    crc = mavutil.mavlink.x25crc(hdr[1:] + payload).crc
    return hdr + payload + struct.pack("<H", crc)


def packets(rng: random.Random, n: int):
    """n packets of the mix described in the module docstring, as (kind, bytes)."""
    for i in range(n):
        kind = i % 6
        if kind == 0:                                # valid message, random fields, any source
            sysid, compid = rng.choice([(1, 1), (1, rng.randrange(256)), (rng.randrange(256), 1),
                                        (rng.randrange(256), rng.randrange(256))])
            yield "valid", pack(random_message(rng), sysid, compid, i % 256)
        elif kind == 1:                              # valid frame with bytes flipped
            data = bytearray(pack(random_message(rng), 1, 1, i % 256))
            for _ in range(rng.randrange(1, 4)):
                data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
            yield "mutated", bytes(data)
        elif kind == 2:
            yield "unknown", unknown_frame(rng)
        elif kind == 3:                              # wrong CRC
            data = bytearray(pack(random_message(rng), 1, 1, i % 256))
            data[-2] ^= rng.randrange(1, 256)
            yield "bad_crc", bytes(data)
        elif kind == 4:                              # truncated
            data = pack(random_message(rng), 1, 1, i % 256)
            yield "truncated", data[:rng.randrange(1, len(data))]
        else:                                        # random bytes, often with a magic byte in front
            data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
            yield "random", (bytes([rng.choice([0xFD, 0xFE])]) + data) if rng.random() < 0.5 else data


def snapshot(core: BridgeCore) -> tuple:
    v = core.link.vehicle
    wrench = None if core.wrench is None else (core.wrench.rx_t, core.wrench.value[0])
    return (core.link.state, core.link.last_heartbeat_t, getattr(v, "armed", None), getattr(v, "main_mode", None),
            getattr(v, "sub_mode", None), core.offboard.offboard_believed, core.offboard.streaming,
            tuple(id(r) for r in core.tracker.pending()), wrench, core.fold_target, core.cfg)


def _vehicle_msg_that_may_change_state(m) -> bool:
    return (m.get_type() in ("HEARTBEAT", "COMMAND_ACK")
            and (m.get_srcSystem(), m.get_srcComponent()) == (1, 1))


def test_core_survives_1e5_fuzzed_packets_and_keeps_its_state():
    rng = random.Random(20240808)
    core = BridgeCore(BridgeConfig(link_timeout_s=1e9), VEHICLE, 0.0)   # no timeout during the fuzz
    px4 = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    parser = mav.MAVLink(None)
    parser.robust_parsing = True

    def feed(t, data):
        for m in parser.parse_buffer(data) or []:
            yield m, core.on_mavlink(t, m)

    hb = px4.heartbeat_encode(2, 12, 1, P.encode_custom_mode(4, 3), 3).pack(px4)
    list(feed(0.0, hb))
    core.on_wrench(0.0, 0.0, VEHICLE.weight_n, [0.0, 0.0, 0.0])
    core.on_fold_setpoint(0.0, 0.5)
    core.tick(0.01)                                 # link found: telemetry rate requests pending
    assert core.link.up and core.tracker.pending()
    before = snapshot(core)
    kinds, decoded, legit = {}, 0, 0
    for k, (kind, data) in enumerate(packets(rng, N_PACKETS)):
        kinds[kind] = kinds.get(kind, 0) + 1
        for m, events in feed(0.02 + k * 1e-6, data):
            decoded += 1
            for ev, payload in events:
                assert ev in ("imu", "battery")
            if _vehicle_msg_that_may_change_state(m):
                legit += 1                          # a well-formed vehicle message: its effect is legitimate
                before = snapshot(core)
            else:
                after = snapshot(core)
                assert after == before, f"packet {k} ({kind}, {m.get_type()}) changed the state"
    assert sum(kinds.values()) == N_PACKETS and len(kinds) == 6
    assert core.counts["bad_mavlink"] > 1000 and core.counts["unknown_mavlink"] > 1000
    assert core.counts["ignored_mavlink"] > 1000 and decoded > N_PACKETS // 3
    # a valid heartbeat after all that is still processed: armed, OFFBOARD
    list(feed(1.0, px4.heartbeat_encode(2, 12, 1 | 128, P.encode_custom_mode(6, 0), 4).pack(px4)))
    v = core.link.vehicle
    assert core.link.up and v.armed and v.main_mode == 6 and core.link.last_heartbeat_t == 1.0
    msgs = core.tick(1.01)                          # and the core still produces well-formed output
    for m in msgs:
        assert parser.parse_buffer(m.pack(core.enc))


def test_state_before_any_heartbeat_is_untouched_by_fuzz():
    """Without a link nothing received (short of a vehicle heartbeat) brings it up or sends anything."""
    rng = random.Random(3)
    core = BridgeCore(BridgeConfig(), VEHICLE, 0.0)
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    for kind, data in packets(rng, 6000):
        for m in parser.parse_buffer(data) or []:
            core.on_mavlink(0.0, m)
            if not _vehicle_msg_that_may_change_state(m):
                assert not core.link.up and not core.tracker.pending()
    if not core.link.up:
        assert core.tick(0.01) == []


# --------------------------------------------------------------------------- the node over UDP

BIN = Path(sys.executable).parent


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.ros
def test_px4_bridge_process_survives_5000_fuzzed_datagrams(processes, ros_probe):
    from diagnostic_msgs.msg import DiagnosticArray

    from morpho_msgs_py.diagnostics import status_values
    from morpho_msgs_py.qos import qos_for

    port = _free_port()
    proc = processes.start([str(BIN / "px4_bridge"), "--ros-args", "-p", f"fcu_url:=udpin:127.0.0.1:{port}",
                            "-p", "link_timeout_s:=1.5",
                            # the fuzz peer never answers AUTOPILOT_VERSION: 'auto' would wait for it
                            # and stop the bridge (exit 2), so the mode is given
                            "-p", "setpoint_mode:=attitude_rates"], "px4_bridge")
    status = []
    ros_probe.node.create_subscription(DiagnosticArray, "/morpho/px4/status",
                                       lambda m: status.append((time.monotonic(), status_values(m))),
                                       qos_for("/morpho/px4/status"))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    hb = lambda: sock.sendto(enc.heartbeat_encode(2, 12, 1, P.encode_custom_mode(4, 3), 3).pack(enc),  # noqa: E731
                             ("127.0.0.1", port))
    try:
        deadline = time.monotonic() + 30.0
        while not (status and status[-1][1].get("link") == "up") and time.monotonic() < deadline:
            hb()
            ros_probe.spin_for(0.2)
            assert proc.poll() is None, processes.log_text(proc)
        assert status and status[-1][1]["link"] == "up", processes.log_text(proc)

        rng = random.Random(11)
        t_fuzz = time.monotonic()
        last_hb = 0.0
        for k, (kind, data) in enumerate(packets(rng, 5000)):
            sock.sendto(data, ("127.0.0.1", port))
            if time.monotonic() - last_hb > 0.3:   # the vehicle keeps talking in between
                hb()
                last_hb = time.monotonic()
            if k % 50 == 0:
                ros_probe.spin_for(0.01)
            if k % 10 == 0:
                time.sleep(0.0005)                 # ~2,000 datagrams/s: no kernel buffer overflow
        t_end = time.monotonic()
        # (on a loaded machine heartbeats can still be dropped with the garbage; the link must
        # then come back with the next heartbeats)
        deadline = t_end + 10.0
        while time.monotonic() < deadline:
            hb()
            ros_probe.spin_for(0.2)
            if any(t > t_end and s["link"] == "up" for t, s in status):
                break
        assert proc.poll() is None, processes.log_text(proc)
        during = [s for t, s in status if t_fuzz < t <= t_end]
        after = [s for t, s in status if t > t_end]
        assert during and after, processes.log_text(proc)         # kept publishing throughout
        assert after[-1]["link"] == "up" and int(after[-1]["bad_mavlink"]) > 100, after[-1]
        assert "Traceback" not in processes.log_text(proc)
    finally:
        sock.close()
