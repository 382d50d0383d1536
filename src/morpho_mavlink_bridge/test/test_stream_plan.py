"""The stream plan and the link's byte budget (issue 25, item 2).

The frame sizes are measured here by packing each message with every field non-zero (MAVLink 2
trims trailing zero bytes, so that is the full frame), independently of the bridge's own
arithmetic; the thresholds follow from 8N1 (10 bits a byte) and the 80 % rule.
"""
import math
import os
import sys
import time
from pathlib import Path

import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore, budget_check, link_budget  # noqa: E402

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def packed_len(msg_id: int) -> int:
    """Bytes on the wire of one MAVLink 2 frame of ``msg_id`` with no byte of a field zero."""
    cls = mav.mavlink_map[msg_id]
    args = []
    for name, ftype in zip(cls.fieldnames, cls.fieldtypes):
        n = cls.array_lengths[cls.ordered_fieldnames.index(name)]
        if ftype == "char":
            args.append(b"x" * max(n, 1))
            continue
        if ftype in ("float", "double"):
            one = 1.5                                   # little-endian: the last byte is the exponent's
        else:                                           # every byte non-zero, the high one too
            bits = int("".join(c for c in ftype if c.isdigit()) or 8)
            one = int.from_bytes(b"\x11" * (bits // 8), "little")
        args.append([one] * n if n else one)
    enc = mav.MAVLink(None, srcSystem=1, srcComponent=191)
    return len(cls(*args).pack(enc))


def requested(core: BridgeCore, t_end=2.0):
    """The message ids and rates the core asks PX4 for on link-up (SET_MESSAGE_INTERVAL)."""
    px4 = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    dec = mav.MAVLink(None)
    dec.robust_parsing = True
    out, t = [], 0.0
    while t < t_end:
        if round(t * 100) % 50 == 0:
            for m in dec.parse_buffer(px4.heartbeat_encode(2, 12, 1, 0, 3).pack(px4)) or []:
                core.on_mavlink(t, m)
        for msg in core.tick(t):
            for m in dec.parse_buffer(msg.pack(core.enc)) or []:
                if m.get_type() == "COMMAND_LONG":
                    if m.command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
                        out.append((int(m.param1), 1e6 / m.param2))
                    ack = px4.command_ack_encode(m.command, 0, 0, 0, 1, 191)
                    for a in dec.parse_buffer(ack.pack(px4)) or []:
                        core.on_mavlink(t, a)
        t = round(t + 0.01, 6)
    return out


def test_only_the_streams_in_use_are_requested(vehicle):
    core = BridgeCore(BridgeConfig(setpoint_mode="actuator_control"), vehicle, 0.0)
    got = dict(requested(core))
    assert got == {mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 250.0, mav.MAVLINK_MSG_ID_HIGHRES_IMU: 250.0,
                   mav.MAVLINK_MSG_ID_BATTERY_STATUS: 1.0, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 20.0,
                   # the pre-arm checks' EKF2 state, at prearm_telemetry_rate_hz
                   mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 5.0, mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0}
    # no pre-arm checks, or no mocap forwarded to EKF2: EKF2's state is not asked for
    for cfg in (dict(prearm_checks="none"), dict(odometry_rate_hz=0.0)):
        core = BridgeCore(BridgeConfig(setpoint_mode="actuator_control", **cfg), vehicle, 0.0)
        ids = {i for i, _ in requested(core)}
        assert mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS not in ids and mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED not in ids
        assert mav.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS not in ids     # SERVO_OUTPUT_RAW carries the same


def test_each_mode_counts_only_what_it_sends(vehicle):
    names = {m: {(r.direction, r.name) for r in link_budget(BridgeConfig(setpoint_mode=m), vehicle, m)}
             for m in ("actuator_control", "attitude", "rates_scheduled")}
    assert ("out", "SET_ACTUATOR_CONTROL_TARGET") in names["actuator_control"]
    assert not any(n.startswith("SET_ATTITUDE_TARGET") or n.startswith("PARAM_") for _, n in names["actuator_control"])
    assert ("out", "SET_ATTITUDE_TARGET") in names["attitude"]
    assert not any(n.startswith("PARAM_") or n == "SET_ACTUATOR_CONTROL_TARGET" for _, n in names["attitude"])
    assert any(n.startswith("PARAM_SET") for _, n in names["rates_scheduled"])
    # the fold moves rotors 0 and 1 (the upper arm) in the FC frame: their PX, PY and the two gains
    sched = [r for r in link_budget(BridgeConfig(setpoint_mode="rates_scheduled"), vehicle) if r.name.startswith("PARAM_SET")]
    assert sched[0].rate_hz == pytest.approx(6 * 10.0)
    off = [r for r in link_budget(BridgeConfig(setpoint_mode="rates_scheduled", geometry_schedule="off"), vehicle)
           if r.name.startswith("PARAM_SET")]
    assert off[0].rate_hz == pytest.approx(2 * 10.0)


def test_bytes_per_second_from_the_frames_on_the_wire(vehicle):
    cfg = BridgeConfig(setpoint_mode="actuator_control")
    rows = link_budget(cfg, vehicle, fold_rate_hz=50.0)
    m = mav
    want_in = (250 * packed_len(m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION) + 250 * packed_len(m.MAVLINK_MSG_ID_HIGHRES_IMU)
               + 1 * packed_len(m.MAVLINK_MSG_ID_BATTERY_STATUS) + 20 * packed_len(m.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW)
               + 5 * packed_len(m.MAVLINK_MSG_ID_ESTIMATOR_STATUS) + 5 * packed_len(m.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
               + 1 * packed_len(m.MAVLINK_MSG_ID_HEARTBEAT) + 50 * packed_len(m.MAVLINK_MSG_ID_COMMAND_ACK))
    want_out = (250 * packed_len(m.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET) + 50 * packed_len(m.MAVLINK_MSG_ID_ODOMETRY)
                + 50 * packed_len(m.MAVLINK_MSG_ID_COMMAND_LONG) + 1 * packed_len(m.MAVLINK_MSG_ID_HEARTBEAT))
    assert sum(r.bytes_per_s for r in rows if r.direction == "in") == pytest.approx(want_in)
    assert sum(r.bytes_per_s for r in rows if r.direction == "out") == pytest.approx(want_out)
    # 80 % of the UART's bytes per second (8N1: baud / 10), the heavier direction decides
    worst = max(want_in, want_out)
    just_ok = math.ceil(worst / 0.8 * 10) + 100
    just_over = math.floor(worst / 0.8 * 10) - 100
    lines, refusal = budget_check(rows, just_ok)
    assert refusal is None and any("% of" in ln for ln in lines)
    lines, refusal = budget_check(rows, just_over)
    assert refusal is not None and "\n" not in refusal and f"{worst:.0f} B/s" in refusal and "80%" in refusal
    # a network link: printed, never refused
    lines, refusal = budget_check(rows, 0)
    assert refusal is None and any(f"{want_in:.0f} B/s" in ln for ln in lines)


def test_auto_is_budgeted_for_the_heavier_mode_it_may_pick(vehicle):
    cfg = BridgeConfig(setpoint_mode="auto")
    total = {m: sum(r.bytes_per_s for r in link_budget(cfg, vehicle, m) if r.direction == "in")
             for m in ("actuator_control", "rates_scheduled", "auto")}
    assert total["auto"] == max(total["actuator_control"], total["rates_scheduled"])


# --- the node: printed at start, refused with exit 2 -------------------------------------------------

def _free_port() -> int:
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.ros
@pytest.mark.parametrize("params", [
    ["fcu_url:=udpin:127.0.0.1:{port}", "link_baud:=115200"],
    # a serial URL's baud is the link's: refused before the device is opened
    ["fcu_url:=serial:/dev/morpho-no-such-uart:57600"],
])
def test_a_plan_over_80_percent_of_the_link_exits_2_with_one_line(processes, params):
    args = [str(BIN / "px4_bridge"), "--ros-args"]
    for p in params:
        args += ["-p", p.format(port=_free_port())]
    proc = processes.start(args, "bridge_budget")
    assert proc.wait(timeout=60) == 2, processes.log_text(proc)
    log = processes.log_text(proc)
    fatal = [ln for ln in log.splitlines() if "[FATAL]" in ln]
    assert len(fatal) == 1 and "B/s" in fatal[0] and "80%" in fatal[0], log
    assert "Traceback" not in log and "cannot open" not in log


@pytest.mark.ros
def test_the_budget_is_printed_at_start(processes):
    proc = processes.start([str(BIN / "px4_bridge"), "--ros-args", "-p", f"fcu_url:=udpin:127.0.0.1:{_free_port()}",
                            "-p", "link_baud:=921600"], "bridge_budget_ok")
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and "out total" not in processes.log_text(proc):
        assert proc.poll() is None, processes.log_text(proc)
        time.sleep(0.2)
    log = processes.log_text(proc)
    assert "link budget (UART 921600 baud" in log and "% of 921600 baud (92160 B/s)" in log, log
    assert proc.poll() is None
