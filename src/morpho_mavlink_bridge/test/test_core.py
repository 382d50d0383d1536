"""The bridge core against a scripted flight controller, byte level, with a fake clock.

Everything the core sends is packed to bytes and parsed back with an independent pymavlink
parser, as PX4 would see it.
"""
import math
import os
import random

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model import linkage as lk  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402
from morpho_mavlink_bridge.scaling import ActuatorScaling  # noqa: E402

DT = 0.01


class FakePx4:
    """Encodes what PX4 would send and decodes what the bridge sends."""

    def __init__(self, core):
        self.core = core
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.dec = mav.MAVLink(None)
        self.dec.robust_parsing = True
        self.rx = []                      # (t, message) decoded from the bridge's bytes
        self.t = 0.0
        self.main, self.sub, self.armed = 4, 3, False

    def feed(self, msg, t=None):
        """Deliver a message from PX4 to the core, through bytes."""
        out = []
        for m in self.dec_from(msg.pack(self.enc)):
            out += self.core.on_mavlink(self.t if t is None else t, m)
        return out

    def feed_bytes(self, data: bytes):
        p = mav.MAVLink(None)
        p.robust_parsing = True
        out = []
        for m in p.parse_buffer(data) or []:
            out += self.core.on_mavlink(self.t, m)
        return out

    @staticmethod
    def dec_from(data: bytes):
        p = mav.MAVLink(None)
        p.robust_parsing = True
        return p.parse_buffer(data) or []

    def heartbeat(self):
        base = 1 | (128 if self.armed else 0)
        return self.feed(self.enc.heartbeat_encode(2, 12, base, P.encode_custom_mode(self.main, self.sub), 3))

    def ack(self, command, result=0):
        return self.feed(self.enc.command_ack_encode(command, result, 0, 0, 1, 191))

    def receive(self, msgs):
        for m in msgs:
            data = m.pack(self.core.enc)
            for d in self.dec.parse_buffer(data) or []:
                self.rx.append((self.t, d))

    def run(self, seconds, heartbeat=True, each=None, ack=True):
        n = int(round(seconds / DT))
        for k in range(n):
            self.t = round(self.t + DT, 9)
            if heartbeat and k % 50 == 0:
                self.heartbeat()
            if each is not None:
                each(self.t)
            start = len(self.rx)
            self.receive(self.core.tick(self.t))
            if ack:
                for _, m in self.rx[start:]:
                    if m.get_type() == "COMMAND_LONG":
                        self.ack(m.command, 0)

    def wrench(self, t, thrust, torque):
        """A wrench setpoint reaches the core; whatever it forwards at once goes on the wire."""
        out = self.core.on_wrench(t, t, thrust, torque)
        if out:
            self.receive(out)
        return out

    def attitude(self, t, R_des, f_over_m):
        out = self.core.on_attitude_setpoint(t, t, R_des, f_over_m)
        if out:
            self.receive(out)
        return out

    def of_type(self, name, since=0.0):
        return [(t, m) for t, m in self.rx if m.get_type() == name and t >= since]


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def make(vehicle, **cfg):
    cfg.setdefault("setpoint_mode", "actuator_control")   # the node's default is auto
    core = BridgeCore(BridgeConfig(**cfg), vehicle, 0.0)
    return core, FakePx4(core)


def test_nothing_is_sent_before_the_vehicle_is_heard(vehicle):
    core, px4 = make(vehicle)
    core.on_wrench(0.0, 0.0, vehicle.weight_n, [0, 0, 0])
    px4.run(0.05, heartbeat=False)
    assert px4.rx == []
    assert core.heartbeat().type == P.MAV_TYPE_ONBOARD_CONTROLLER
    assert core.heartbeat().autopilot == P.MAV_AUTOPILOT_INVALID


def test_link_up_requests_telemetry_rates_one_at_a_time(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.05, ack=False)
    cmds = px4.of_type("COMMAND_LONG")
    # AUTOPILOT_VERSION first (which PX4 is it?), then the rates; one SET_MESSAGE_INTERVAL
    # at a time (same command id: queued)
    assert [m.command for _, m in cmds] == [P.MAV_CMD_REQUEST_MESSAGE, P.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert cmds[0][1].param1 == 148.0                                        # AUTOPILOT_VERSION
    assert (cmds[1][1].param1, cmds[1][1].param2) == (31.0, 4000.0)          # ATTITUDE_QUATERNION 250 Hz
    px4.rx.clear()
    px4.run(1.0)                                                             # ACK as they come
    cmds = [m for _, m in px4.of_type("COMMAND_LONG") if m.command == P.MAV_CMD_SET_MESSAGE_INTERVAL]
    # ... PX4's servo output at fold_output_rate_hz (20 Hz): SERVO_OUTPUT_RAW (ACTUATOR_OUTPUT_STATUS
    # carries the same, not asked for), and EKF2's state for the pre-arm checks (5 Hz)
    assert [(m.param1, m.param2) for m in cmds] == [(31.0, 4000.0), (105.0, 4000.0), (147.0, 1e6),
                                                    (36.0, 5e4), (230.0, 2e5), (32.0, 2e5)]
    assert [m.confirmation for m in cmds] == [1, 0, 0, 0, 0, 0]  # the unanswered one was resent


def test_setpoints_only_from_fresh_finite_wrenches(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.2)
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET") == []
    assert px4.wrench(0.2, float("nan"), [0, 0, 0]) is None                  # non-finite
    assert core.on_wrench(0.2, 0.0, vehicle.weight_n, [0, 0, 0]) is None      # stamp 0.2 s old
    assert core.counts["rejected_setpoints"] == 1 and core.counts["stale_setpoints"] == 1
    px4.run(0.1)
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET") == []
    torque = [0.2, -0.3, 0.05]
    sent_at = []

    def stream(t):
        if px4.wrench(t, 0.8 * vehicle.weight_n, torque):
            sent_at.append(t)
    px4.run(0.3, each=stream)
    sp = px4.of_type("SET_ACTUATOR_CONTROL_TARGET")
    # forwarded on arrival, one per wrench, from the first watchdog tick that saw the stream
    assert len(sp) == len(sent_at) == 29 and sent_at[0] == pytest.approx(0.32)
    assert [t for t, _ in sp] == sent_at
    expected, _ = ActuatorScaling(vehicle).controls(0.8 * vehicle.weight_n, torque)
    for _, m in sp:
        assert m.group_mlx == 0 and (m.target_system, m.target_component) == (1, 1)
        np.testing.assert_allclose(m.controls[:4], expected, atol=1e-6)       # float32 on the wire
        assert list(m.controls[4:]) == [0.0] * 4
    # the wrenches stop: nothing more, never a stale one from the watchdog
    px4.run(0.3)
    assert len(px4.of_type("SET_ACTUATOR_CONTROL_TARGET")) == len(sp)


def test_setpoints_carry_the_answered_sample_time_when_the_fcu_clock_is_ros_time(vehicle):
    """Simulation lockstep: the setpoint's time field is the stamp of the IMU sample (or
    pose) it answers; with a real PX4 it is the bridge's own time since start."""
    core, px4 = make(vehicle, fcu_clock_is_ros_time=True)
    px4.run(0.2, each=lambda t: px4.wrench(t, vehicle.weight_n, [0, 0, 0]))
    core.on_wrench(px4.t, px4.t - 0.0123, vehicle.weight_n, [0, 0, 0])
    out = core.on_wrench(px4.t, px4.t - 0.004, vehicle.weight_n, [0, 0, 0])
    assert out[0].time_usec == int(round((px4.t - 0.004) * 1e6))
    # an IMU sample is stamped with its own time, not the arrival time
    px4.feed(px4.enc.attitude_quaternion_encode(1, 1.0, 0, 0, 0, 0, 0, 0, [0] * 4))
    (kind, (_, _, _, stamp)), = px4.feed(px4.enc.highres_imu_encode(123456, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0,
                                                                    0, 0, 0, 0, 0))
    assert kind == "imu" and stamp == pytest.approx(0.123456)
    core2, px42 = make(vehicle)
    px42.run(0.2, each=lambda t: px42.wrench(t, vehicle.weight_n, [0, 0, 0]))
    out = core2.on_wrench(px42.t, px42.t - 0.004, vehicle.weight_n, [0, 0, 0])
    assert out[0].time_usec == int(round(px42.t * 1e6))


def test_offboard_sequence_bytes(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.5)
    answers = []
    core.request("offboard", px4.t, on_done=answers.append)
    t_stream = px4.t
    px4.run(2.0, each=lambda t: px4.wrench(t, vehicle.weight_n, [0, 0, 0]))
    modes = [(t, m) for t, m in px4.of_type("COMMAND_LONG") if m.command == P.MAV_CMD_DO_SET_MODE]
    assert len(modes) == 1
    t_mode, m = modes[0]
    assert t_mode - t_stream >= 1.0 - 1e-9                       # >= 1 s of setpoints first
    assert (m.param1, m.param2, m.param3) == (1.0, 6.0, 0.0)
    assert (m.target_system, m.target_component, m.confirmation) == (1, 1, 0)
    sp_before = [t for t, _ in px4.of_type("SET_ACTUATOR_CONTROL_TARGET") if t < t_mode]
    assert sp_before and min(sp_before) <= t_stream + 2 * DT + 1e-9
    gaps = np.diff([t for t, _ in px4.of_type("SET_ACTUATOR_CONTROL_TARGET")])
    assert gaps.max() <= DT + 1e-9                               # steady 100 Hz, no gap
    assert answers and answers[0].success and "ACCEPTED" in answers[0].message


def test_nacked_commands_bounded_retry_and_final_denial(vehicle):
    core, px4 = make(vehicle, command_retries=2, ack_timeout_s=0.2)
    px4.run(1.0)
    arm = []
    core.request("arm", px4.t, on_done=arm.append)
    start = px4.t
    for _ in range(100):                                          # PX4 keeps refusing temporarily
        px4.t = round(px4.t + DT, 9)
        n = len(px4.rx)
        px4.receive(core.tick(px4.t))
        for _, m in px4.rx[n:]:
            if m.get_type() == "COMMAND_LONG":
                px4.ack(m.command, P.MAV_RESULT_TEMPORARILY_REJECTED)
    sent = [m for t, m in px4.of_type("COMMAND_LONG", start) if m.command == P.MAV_CMD_COMPONENT_ARM_DISARM]
    # TEMPORARILY_REJECTED is PX4's answer (its preflight checks), not a lost packet: not resent
    assert len(sent) == 1 and sent[0].param1 == 1.0
    assert arm and not arm[0].success and "rejected" in arm[0].message
    # DENIED is final: one transmission
    land = []
    core.request("land", px4.t, on_done=land.append)
    start = px4.t
    for _ in range(100):
        px4.t = round(px4.t + DT, 9)
        n = len(px4.rx)
        px4.receive(core.tick(px4.t))
        for _, m in px4.rx[n:]:
            if m.get_type() == "COMMAND_LONG":
                px4.ack(m.command, P.MAV_RESULT_DENIED)
    sent = [m for t, m in px4.of_type("COMMAND_LONG", start) if m.command == P.MAV_CMD_NAV_LAND]
    assert len(sent) == 1 and land and not land[0].success and "DENIED" in land[0].message
    # unanswered: resent with increasing confirmation, then given up
    dis = []
    core.request("disarm", px4.t, on_done=dis.append)
    start = px4.t
    px4.run(2.0, ack=False)
    sent = [m for t, m in px4.of_type("COMMAND_LONG", start) if m.command == P.MAV_CMD_COMPONENT_ARM_DISARM]
    assert [m.confirmation for m in sent] == [0, 1, 2] and not dis[0].success
    assert "timeout" in dis[0].message


def test_setpoint_loss_in_offboard_lands(vehicle):
    core, px4 = make(vehicle)
    px4.main, px4.sub, px4.armed = 6, 0, True
    px4.run(1.0, each=lambda t: px4.wrench(t, vehicle.weight_n, [0, 0, 0]))
    assert not [m for _, m in px4.of_type("COMMAND_LONG") if m.command == P.MAV_CMD_NAV_LAND]
    t_stop = px4.t
    px4.run(1.0)
    lands = [(t, m) for t, m in px4.of_type("COMMAND_LONG") if m.command == P.MAV_CMD_NAV_LAND]
    assert len(lands) == 1 and 0.5 <= lands[0][0] - t_stop <= 0.52
    last_sp = max(t for t, _ in px4.of_type("SET_ACTUATOR_CONTROL_TARGET"))
    assert last_sp <= t_stop + 1e-9                                 # nothing after the stop


def test_link_loss_and_return(vehicle):
    core, px4 = make(vehicle, link_timeout_s=1.5)
    px4.main, px4.sub, px4.armed = 6, 0, True
    wrench = lambda t: px4.wrench(t, vehicle.weight_n, [0.0, 0.0, 0.0])  # noqa: E731
    px4.run(1.0, each=wrench)
    t_silent = px4.t
    last_hb = core.link.last_heartbeat_t
    # PX4 goes silent; the controller keeps publishing for 2 s, then stops (no more IMU)
    px4.run(3.0, heartbeat=False, each=lambda t: wrench(t) if t < t_silent + 2.0 else None)
    t_lost = [t for t, m in px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_silent)][-1]
    assert 1.5 - 1e-9 <= t_lost - last_hb <= 1.5 + DT + 1e-9      # link_timeout_s, then silence
    assert core.link.state == P.LINK_LOST
    status = core.status(px4.t)
    assert status[0] == "error" and status[2]["link"] == "lost"
    # lost while PX4 was armed in OFFBOARD: the stream stays off after the return (PX4 v1.14+
    # would go back to OFFBOARD on it), named in the status and logged as an error
    assert "lost while it was armed in OFFBOARD" in status[2]["offboard_failsafe"]
    assert [e for e in core.errors if "offboard failsafe" in e]
    # heard again (PX4 has left OFFBOARD meanwhile): telemetry rates re-requested, no
    # DO_SET_MODE / arming by itself, and no setpoint, fresh or not
    px4.main, px4.sub = 4, 6
    t_back = px4.t
    px4.run(0.05)
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_back) == []          # last wrench is stale
    px4.run(3.0, each=wrench)
    cmds = [m.command for _, m in px4.of_type("COMMAND_LONG", t_back)]
    assert P.MAV_CMD_SET_MESSAGE_INTERVAL in cmds
    assert P.MAV_CMD_DO_SET_MODE not in cmds and P.MAV_CMD_COMPONENT_ARM_DISARM not in cmds
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_back) == []
    level, text, values = core.status(px4.t)
    assert level == "error" and "armed in OFFBOARD" in text and values["streaming"] == "false"
    # the operator asks for OFFBOARD: the stream resumes with fresh setpoints, DO_SET_MODE after pre_stream_s
    t_ask = px4.t
    core.request("offboard", px4.t)
    px4.run(1.5, each=wrench)
    assert len(px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_ask)) > 100
    modes = [t for t, m in px4.of_type("COMMAND_LONG", t_ask) if m.command == P.MAV_CMD_DO_SET_MODE]
    assert modes and modes[0] - t_ask >= 1.0 - 1e-9
    assert core.offboard.failsafe is None and core.status(px4.t)[2]["offboard_failsafe"] == ""


def _armed_in_offboard(core, px4, vehicle):
    """PX4 armed in OFFBOARD with the bridge streaming wrenches; returns the wrench feeder."""
    wrench = lambda t: px4.wrench(t, vehicle.weight_n, [0.0, 0.0, 0.0])  # noqa: E731
    px4.main, px4.sub, px4.armed = 6, 0, True
    px4.run(1.0, each=wrench)
    assert core.offboard.streaming and core.offboard.offboard_believed
    return wrench


def test_px4_leaving_offboard_unasked_stops_the_stream_until_the_operator_asks(vehicle):
    """PX4 v1.14+ clears its offboard-loss failsafe when the offboard signal is back (the user
    intended mode is still OFFBOARD): a stream going on after PX4 left OFFBOARD by itself would put
    it back in OFFBOARD. The bridge stops it, says why, and waits for the operator."""
    core, px4 = make(vehicle)
    wrench = _armed_in_offboard(core, px4, vehicle)
    px4.main, px4.sub = 4, 6                                       # AUTO.LAND: PX4's failsafe, not asked
    t_fs = px4.t
    px4.run(2.0, each=wrench)                                      # fresh setpoints keep coming
    sent = [t for t, _ in px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_fs)]
    assert sent and max(sent) <= t_fs + DT + 1e-9                  # stopped at the heartbeat showing it
    level, text, values = core.status(px4.t)
    assert level == "error" and "left OFFBOARD for AUTO.LAND" in text and "without the bridge asking" in text
    assert values["streaming"] == "false" and "operator asks for OFFBOARD" in values["offboard_failsafe"]
    assert len([e for e in core.errors if "left OFFBOARD for AUTO.LAND" in e]) == 1
    cmds = [m.command for _, m in px4.of_type("COMMAND_LONG", t_fs)]
    assert P.MAV_CMD_DO_SET_MODE not in cmds and P.MAV_CMD_NAV_LAND not in cmds
    # touchdown and disarm do not lift it: only the operator's OFFBOARD request does
    px4.armed = False
    px4.run(2.0, each=wrench)
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_fs + DT + 1e-6) == []
    core.request("arm", px4.t)
    px4.run(0.5, each=wrench)
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_fs + DT + 1e-6) == []
    # an OFFBOARD request that fails (no ACK) puts the stop back
    t_ask = px4.t
    answers = []
    core.request("offboard", px4.t, on_done=answers.append)
    px4.run(4.0, each=wrench, ack=False)
    assert answers and not answers[0].success
    assert core.offboard.failsafe is not None and not core.offboard.streaming
    n = len(px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_ask))
    assert n > 0
    px4.run(1.0, each=wrench)
    assert len(px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_ask)) == n
    # ... one that PX4 accepts lifts it
    core.request("offboard", px4.t, on_done=answers.append)
    px4.run(1.5, each=wrench)
    assert answers[-1].success and core.offboard.failsafe is None and core.offboard.streaming


def test_a_land_the_bridge_asked_for_keeps_the_stream(vehicle):
    """The operator's LAND (accepted) takes PX4 out of OFFBOARD: asked, so no failsafe stop
    (PX4's user intended mode is AUTO.LAND now: a stream cannot bring OFFBOARD back)."""
    core, px4 = make(vehicle)
    wrench = _armed_in_offboard(core, px4, vehicle)
    core.request("land", px4.t)
    px4.run(0.1, each=wrench)
    px4.main, px4.sub = 4, 6
    t_land = px4.t
    px4.run(1.0, each=wrench)
    assert core.offboard.failsafe is None and core.offboard.streaming
    assert len(px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_land)) > 50
    assert core.status(px4.t)[0] != "error"


def test_a_link_loss_while_disarmed_keeps_the_stream_px4_needs_before_offboard(vehicle):
    """Disarmed there is no failsafe to keep: after the link returns the stream resumes (PX4
    accepts OFFBOARD only after it), in OFFBOARD or not."""
    for main in (4, 6):
        core, px4 = make(vehicle, link_timeout_s=1.5)
        wrench = lambda t: px4.wrench(t, vehicle.weight_n, [0.0, 0.0, 0.0])  # noqa: E731
        px4.main, px4.sub, px4.armed = main, 0, False
        px4.run(1.0, each=wrench)
        px4.run(2.0, heartbeat=False)
        assert core.link.state == P.LINK_LOST and core.offboard.failsafe is None
        t_back = px4.t
        px4.run(1.0, each=wrench)
        assert len(px4.of_type("SET_ACTUATOR_CONTROL_TARGET", t_back)) > 50, main


def test_garbage_unknown_and_malformed_messages_do_not_break_the_core(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.2)
    rng = random.Random(5)
    for _ in range(200):
        px4.feed_bytes(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
    # a valid MAVLink 2 frame with an unknown message id
    unknown = bytes([0xFD, 4, 0, 0, 7, 1, 1, 0x50, 0xC3, 0x00, 1, 2, 3, 4, 0x12, 0x34])
    px4.feed_bytes(unknown * 3)
    # a well-formed message with nonsense content
    px4.feed(px4.enc.attitude_quaternion_encode(10, float("nan"), 0, 0, 0, 0, 0, 0, [0] * 4))
    px4.feed(px4.enc.command_ack_encode(65000, 200, 0, 0, 1, 191))
    assert core.counts["bad_mavlink"] > 0 and core.counts["unknown_mavlink"] >= 1
    assert core.att_fc is None                                   # the NaN attitude was not taken
    px4.rx.clear()
    px4.run(0.05, each=lambda t: px4.wrench(t, vehicle.weight_n, [0, 0, 0]))
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET") and core.link.up


def test_telemetry_becomes_imu_and_battery_events(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.1)
    q = Rotation.from_euler("ZYX", [0.4, 0.1, -0.05]).as_quat()
    assert px4.feed(px4.enc.highres_imu_encode(1, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0)) == []
    px4.feed(px4.enc.attitude_quaternion_encode(1, q[3], q[0], q[1], q[2], 0.1, 0.2, 0.3, [0] * 4))
    (kind, (q_out, gyro, acc, stamp)), = px4.feed(px4.enc.highres_imu_encode(2, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03,
                                                                     0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert kind == "imu" and stamp == px4.t                       # a real PX4: stamped on arrival
    assert abs(abs(np.dot(q_out, q)) - 1.0) < 1e-6
    np.testing.assert_allclose(gyro, [0.01, 0.02, 0.03], atol=1e-6)
    np.testing.assert_allclose(acc, [0.1, 0.2, -9.8], atol=1e-5)
    cells = [4000, 4010, 3990, 4000] + [0xFFFF] * 6
    (kind, b), = px4.feed(px4.enc.battery_status_encode(0, 0, 1, 2500, cells, 1500, 800, -1, 76, 0, 0,
                                                        [0] * 4, 0, 0))
    assert kind == "battery" and b["voltage"] == pytest.approx(16.0) and b["current"] == pytest.approx(-15.0)
    assert b["percentage"] == pytest.approx(0.76) and b["temperature"] == pytest.approx(25.0)
    assert b["cell_voltage"] == pytest.approx([4.0, 4.01, 3.99, 4.0])
    # from another system: ignored
    other = mav.MAVLink(None, srcSystem=2, srcComponent=1)
    m = FakePx4.dec_from(other.battery_status_encode(0, 0, 1, 0, cells, 0, 0, -1, 50, 0, 0, [0] * 4, 0, 0).pack(other))
    assert core.on_mavlink(px4.t, m[0]) == []


@pytest.mark.parametrize("output", ["actuator_set", "servo_pwm"])
def test_fold_commands_over_the_fold_range(vehicle, output):
    core, px4 = make(vehicle, fold_output=output, fold_actuator_set=3)
    link = vehicle.linkage.mechanism()
    px4.run(0.1)
    core.on_fold_setpoint(px4.t, math.pi / 2)
    est = []
    for _ in range(150):                                           # 3 s at 50 Hz
        px4.t = round(px4.t + 0.02, 9)
        px4.heartbeat()
        msgs, alpha, rate = core.fold_tick(px4.t)
        px4.receive(msgs)
        est.append(alpha)
    cmds = [m for _, m in px4.of_type("COMMAND_LONG")
            if m.command in (P.MAV_CMD_DO_SET_ACTUATOR, P.MAV_CMD_DO_SET_SERVO)]
    assert len(cmds) > 40
    if output == "actuator_set":
        vals = [m.param3 for m in cmds]
        assert all(math.isnan(getattr(m, f"param{i}")) for m in cmds for i in (1, 2, 4, 5, 6))
        assert all(m.param7 == 0.0 for m in cmds)
        lo, hi = -1.0, 1.0
    else:
        vals = [m.param2 for m in cmds]
        assert all(m.param1 == 9.0 for m in cmds)
        lo, hi = 1000.0, 2000.0
    assert np.all(np.diff(vals) >= 0) and vals[-1] == pytest.approx(hi, abs=(hi - lo) * 3e-3)
    # the commanded alpha is rate-limited: each command's alpha rises at most the fold rate
    frac = (np.array(vals) - lo) / (hi - lo)
    alpha_cmd = np.asarray(lk.forward(link, frac * link.input_range_rad))
    assert np.max(np.diff(alpha_cmd)) <= vehicle.fold.max_rate_rad_s * 0.02 + 1e-6
    # estimate follows, published without an encoder, and reaches the target
    assert est[0] < 0.1 and est[-1] == pytest.approx(math.pi / 2, abs=2e-3)
    assert np.all(np.diff(est) >= -1e-12)
    # an unchanged command is refreshed once a second, not streamed
    n = len(cmds)
    for _ in range(100):
        px4.t = round(px4.t + 0.02, 9)
        px4.heartbeat()
        px4.receive(core.fold_tick(px4.t)[0])
    cmds = [m for _, m in px4.of_type("COMMAND_LONG")
            if m.command in (P.MAV_CMD_DO_SET_ACTUATOR, P.MAV_CMD_DO_SET_SERVO)]
    assert 1 <= len(cmds) - n <= 3


def test_odometry_frame_type_and_rate(vehicle):
    core, px4 = make(vehicle, odometry_rate_hz=50.0)
    core.fold.reset(math.pi / 2)
    px4.run(0.1)
    q_body = Rotation.from_euler("z", 0.3).as_quat()
    core.on_odometry(px4.t, px4.t, [1.0, 2.0, -1.5], q_body, [0.5, 0.0, 0.0], [0, 0, 0.1])
    px4.receive(core.odometry_tick(px4.t))
    px4.receive(core.odometry_tick(px4.t + 0.02))                 # same sample: not sent twice
    (_, m), = px4.of_type("ODOMETRY")
    assert m.frame_id == mav.MAV_FRAME_LOCAL_NED and m.child_frame_id == mav.MAV_FRAME_BODY_FRD
    assert m.estimator_type == mav.MAV_ESTIMATOR_TYPE_VISION
    assert (m.x, m.y, m.z) == pytest.approx((1.0, 2.0, -1.5))
    yaw = Rotation.from_quat([m.q[1], m.q[2], m.q[3], m.q[0]]).as_euler("ZYX")[0]
    assert yaw == pytest.approx(0.3 + math.pi / 4, abs=1e-6)       # the FC's heading
    assert math.hypot(m.vx, m.vy) == pytest.approx(0.5, abs=1e-6)
    assert m.vx == pytest.approx(0.5 * math.cos(0.3 + math.pi / 4), abs=1e-6)
    assert m.pose_covariance[0] == pytest.approx(0.0) or math.isnan(m.pose_covariance[0])
    # a stale sample is not sent
    core.on_odometry(px4.t, px4.t - 0.5, [1.0, 2.0, -1.5], q_body, [0, 0, 0], [0, 0, 0])
    assert core.odometry_tick(px4.t + 0.04) == []


@pytest.mark.parametrize("pos,q,vel,w,why", [
    ([5000.0, 0.0, -1.0], None, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], "beyond the 1000 m volume"),
    ([0.0, 0.0, -1e300], None, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], "beyond the 1000 m volume"),
    ([0.0, 0.0, -1.0], None, [0.0, 1e308, 0.0], [0.0, 0.0, 0.0], "m/s beyond 100 m/s"),
    ([0.0, 0.0, -1.0], [0.0, 0.0, 0.0, 1.5], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], "not a rotation"),
    ([0.0, 0.0, -1.0], None, [0.0, 0.0, 0.0], [1e30, 0.0, 0.0], "deg/s"),
])
def test_implausible_odometry_never_reaches_px4s_ekf(vehicle, pos, q, vel, w, why):
    """EKF2 fuses whatever vision ODOMETRY it gets: an odometry no vehicle has is refused,
    counted, logged, and the status names it; the last plausible one is what goes out."""
    core, px4 = make(vehicle, odometry_rate_hz=50.0)
    core.fold.reset(math.pi / 2)
    px4.run(0.1)
    core.on_odometry(px4.t, px4.t, [1.0, 2.0, -1.5], [0, 0, 0, 1.0], [0, 0, 0], [0, 0, 0])
    assert core.on_odometry(px4.t, px4.t, pos, q or [0, 0, 0, 1.0], vel, w) is False
    assert core.counts["rejected_odometry"] == 1
    px4.receive(core.odometry_tick(px4.t))
    (_, m), = px4.of_type("ODOMETRY")
    assert (m.x, m.y, m.z) == pytest.approx((1.0, 2.0, -1.5))      # the plausible one, not the absurd
    text = core.status(px4.t)[1]
    assert "refusing input: /morpho/odometry" in text and why in text, text
    assert [ln for ln in core.warnings if "not sent to PX4" in ln and why in ln]


@pytest.mark.parametrize("mode,mask", [("attitude", 7), ("attitude_rates", 128)])
def test_attitude_modes_send_set_attitude_target(vehicle, mode, mask):
    core, px4 = make(vehicle, setpoint_mode=mode)
    core.fold.reset(math.pi / 2)
    px4.run(0.1)
    yaw = 0.5
    R_des = Rotation.from_euler("z", yaw).as_matrix()
    px4.run(0.05, each=lambda t: px4.attitude(t, R_des, [0.0, 0.0, -vehicle.gravity_mps2]))
    assert px4.of_type("SET_ATTITUDE_TARGET") == []                # no FC attitude yet
    q_fc = Rotation.from_euler("z", yaw + math.pi / 4 + 0.1).as_quat()     # 0.1 rad yaw error
    for k in range(5):
        px4.feed(px4.enc.attitude_quaternion_encode(k, q_fc[3], q_fc[0], q_fc[1], q_fc[2], 0, 0, 0, [0] * 4))
        px4.run(0.01, each=lambda t: px4.attitude(t, R_des, [0.0, 0.0, -vehicle.gravity_mps2]))
    sp = px4.of_type("SET_ATTITUDE_TARGET")
    assert sp and all(m.type_mask == mask for _, m in sp)
    m = sp[-1][1]
    assert m.thrust == pytest.approx(ActuatorScaling(vehicle).hover_throttle, abs=1e-6)
    if mode == "attitude":
        q = [m.q[1], m.q[2], m.q[3], m.q[0]]
        assert Rotation.from_quat(q).as_euler("ZYX")[0] == pytest.approx(yaw + math.pi / 4, abs=1e-6)
    else:
        assert m.body_yaw_rate == pytest.approx(-2.8 * math.sin(0.1), abs=1e-5)   # P law, kp_yaw
        assert abs(m.body_roll_rate) < 1e-6 and abs(m.body_pitch_rate) < 1e-6


def test_invert_yaw_control_for_the_stock_quad_x_mixer(vehicle):
    core, px4 = make(vehicle, invert_yaw_control=True)
    px4.run(0.1)
    px4.run(0.03, each=lambda t: px4.wrench(t, vehicle.weight_n, [0.1, 0.0, 0.05]))
    expected, _ = ActuatorScaling(vehicle).controls(vehicle.weight_n, [0.1, 0.0, 0.05])
    (_, m), = px4.of_type("SET_ACTUATOR_CONTROL_TARGET")[-1:]
    np.testing.assert_allclose(m.controls[:4], [expected[0], expected[1], -expected[2], expected[3]], atol=1e-6)


# --- finite but absurd (issue 26, item 3) -------------------------------------------------------------

def _fc_attitude(px4):
    px4.feed(px4.enc.attitude_quaternion_encode(1, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3, [0] * 4))


@pytest.mark.parametrize("gyro, acc", [((3.4e38, 0.0, 0.0), (0.0, 0.0, -9.8)),
                                       ((0.0, 0.0, 0.0), (0.0, 1e6, -9.8)),
                                       ((0.0, -1e30, 0.0), (0.0, 0.0, -9.8))])
def test_an_absurd_imu_sample_is_dropped_counted_and_logged_once(vehicle, gyro, acc):
    core, px4 = make(vehicle)
    px4.run(0.1)
    _fc_attitude(px4)
    for k in range(500):                                        # a flood of them
        assert px4.feed(px4.enc.highres_imu_encode(2 + k, *acc, *gyro, 0, 0, 0, 0, 0, 0, 0, 0, 0)) == []
    assert core.counts["implausible_mavlink"] == 500
    lines = [w for w in core.warnings if "HIGHRES_IMU" in w]
    assert len(lines) == 1 and "dropped" in lines[0]
    # a hard manoeuvre is still a measurement: 30 rad/s (1720 deg/s), 15 g
    (kind, (_, g, a, _)), = px4.feed(px4.enc.highres_imu_encode(9, 0.0, 147.0, -9.8, 30.0, 0, 0,
                                                               0, 0, 0, 0, 0, 0, 0, 0, 0))
    assert kind == "imu" and g[0] == pytest.approx(30.0) and a[1] == pytest.approx(147.0)


def test_absurd_fc_rates_are_not_taken_as_the_fc_attitude(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.1)
    px4.feed(px4.enc.attitude_quaternion_encode(1, 1.0, 0.0, 0.0, 0.0, 3.4e38, 0.0, 0.0, [0] * 4))
    assert core.att_fc is None and core.counts["implausible_mavlink"] == 1


def test_a_1e30_wrench_is_refused_with_a_log_line_not_saturated(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.2)
    for thrust, torque in ((1e30, [0, 0, 0]), (vehicle.weight_n, [1e30, 0, 0]), (vehicle.weight_n, [0, 0, -1e30])):
        assert px4.wrench(px4.t, thrust, torque) is None
    assert core.counts["implausible_setpoints"] == 3 and core.counts["rejected_setpoints"] == 3
    assert core.counts["saturated"] == 0 and core.wrench is None
    assert len(core.errors) == 1 and "1e+30" in core.errors[0] and "refused" in core.errors[0]
    # a wrench the rotors cannot quite give (1.3 x the four rotors' thrust) is a saturation:
    # forwarded, clipped and counted, as before
    sat = []
    px4.run(1.5, each=lambda t: sat.append(px4.wrench(t, 1.3 * 4 * vehicle.rotors.thrust_max_n, [0, 0, 0])))
    assert px4.of_type("SET_ACTUATOR_CONTROL_TARGET") and core.counts["saturated"] > 0


def test_an_absurd_attitude_setpoint_acceleration_is_refused(vehicle):
    core, px4 = make(vehicle, setpoint_mode="attitude")
    px4.run(0.2)
    assert px4.attitude(px4.t, np.eye(3), [0.0, 0.0, -1e308]) is None
    assert core.counts["implausible_setpoints"] == 1 and core.attitude_sp is None
    assert any("attitude setpoint refused" in e for e in core.errors)


@pytest.mark.parametrize("cells, remaining, what", [([65534] * 10, 127, "655.3 V"),
                                                     ([65534] * 10, 50, "655.3 V"),
                                                     ([4000] * 4 + [0xFFFF] * 6, 127, "127 %")])
def test_an_implausible_battery_is_rejected(vehicle, cells, remaining, what):
    core, px4 = make(vehicle)
    px4.run(0.1)
    assert px4.feed(px4.enc.battery_status_encode(0, 0, 1, 2500, cells, 1500, 800, -1, remaining, 0, 0,
                                                  [0] * 4, 0, 0)) == []
    assert core.counts["implausible_mavlink"] == 1
    assert any("BATTERY_STATUS" in w and what in w for w in core.warnings), core.warnings


def test_the_docs_bridge_table_is_the_generated_one(vehicle):
    """docs/bad-input.md's "Plausibility of MAVLink and bridge inputs" is what the bridge checks."""
    from pathlib import Path

    from morpho_mavlink_bridge.core import plausibility_markdown

    doc = (Path(__file__).resolve().parents[3] / "docs" / "bad-input.md").read_text(encoding="utf-8")
    section = doc.split("## Plausibility of MAVLink and bridge inputs", 1)[1].split("\n## ", 1)[0]
    table = "".join(line + "\n" for line in section.splitlines() if line.startswith("|"))
    assert table == plausibility_markdown(vehicle), "regenerate with: python -m morpho_mavlink_bridge.core"
