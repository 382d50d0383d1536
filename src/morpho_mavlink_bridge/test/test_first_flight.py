"""What a lab needs from the bridge on its first real flight (issue 25): PX4's STATUSTEXT
relayed and given as the reason of a refusal, the bridge's own pre-arm checks, the kill
service's forced disarm, the fold held on the ground unless PX4 prearms.

PX4's messages are constructed here as PX4 sends them (pymavlink's definitions), packed to
bytes and parsed back; what the core sends is parsed back the same way.
"""
import math
import os

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_mavlink_bridge import protocol as P  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402

DT = 0.01
EKF_OK = mav.ESTIMATOR_ATTITUDE | mav.ESTIMATOR_VELOCITY_HORIZ | mav.ESTIMATOR_POS_HORIZ_REL | mav.ESTIMATOR_POS_VERT_ABS


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


class Px4:
    """A scripted PX4: heartbeats, ACKs by a rule, optional EKF2 telemetry."""

    def __init__(self, core):
        self.core = core
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        self.t = 0.0
        self.rx = []
        self.armed = False
        self.answer = {}                 # command -> (result, [statustexts sent before the ACK])
        self.extra = None                # f(t): telemetry each tick

    def feed(self, msg):
        p = mav.MAVLink(None)
        out = []
        for m in p.parse_buffer(msg.pack(self.enc)) or []:
            out += self.core.on_mavlink(self.t, m)
        return out

    def statustext(self, severity, text, msg_id=0, seq=0):
        return self.feed(self.enc.statustext_encode(severity, text.encode(), msg_id, seq))

    def receive(self, msgs):
        p = mav.MAVLink(None)
        for m in msgs:
            for d in p.parse_buffer(m.pack(self.core.enc)) or []:
                self.rx.append((self.t, d))
                if d.get_type() == "COMMAND_LONG":
                    self._ack(d)

    def _ack(self, m):
        result, texts = self.answer.get(m.command, (0, []))
        if result is None:                                # no answer (lost, or PX4 busy)
            return
        for sev, text in texts:
            self.statustext(sev, text)
        if result == 0 and m.command == P.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = m.param1 == 1.0
        self.feed(self.enc.command_ack_encode(m.command, result, 0, 0, 1, 191))

    def run(self, seconds, each=None):
        for k in range(int(round(seconds / DT))):
            self.t = round(self.t + DT, 9)
            if k % 25 == 0:
                self.feed(self.enc.heartbeat_encode(2, 12, 1 | (128 if self.armed else 0),
                                                    P.encode_custom_mode(4, 3), 3))
            if self.extra:
                self.extra(self.t)
            if each:
                each(self.t)
            self.receive(self.core.tick(self.t))
            msgs, _, _ = self.core.fold_tick(self.t)
            self.receive(msgs)

    def commands(self, command, since=0.0):
        return [m for t, m in self.rx if t >= since and m.get_type() == "COMMAND_LONG" and m.command == command]

    def param_value(self, name, value, ptype=mav.MAV_PARAM_TYPE_INT32):
        import struct
        wire = struct.unpack("<f", struct.pack("<i", int(value)))[0] if ptype == mav.MAV_PARAM_TYPE_INT32 else value
        self.feed(self.enc.param_value_encode(name.encode(), wire, ptype, 1, 0))


def make(vehicle, **cfg):
    cfg.setdefault("setpoint_mode", "actuator_control")
    core = BridgeCore(BridgeConfig(**cfg), vehicle, 0.0)
    return core, Px4(core)


# --- STATUSTEXT ------------------------------------------------------------------------------------

def test_every_statustext_is_relayed_at_its_severity_and_counted(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.1)
    for sev in range(8):                                   # EMERGENCY (0) .. DEBUG (7)
        px4.statustext(sev, f"message {sev}")
    assert [(st.severity, st.text) for st in core.px4_log] == [(s, f"message {s}") for s in range(8)]
    level, text, values = core.status(px4.t)
    assert values["statustext_last"] == "[DEBUG] message 7"
    assert values["statustext_counts"] == " ".join(
        f"{n}=1" for n in sorted(["EMERGENCY", "ALERT", "CRITICAL", "ERROR", "WARNING", "NOTICE", "INFO", "DEBUG"]))


def test_chunked_statustext_is_reassembled_and_a_lost_tail_still_comes_out(vehicle):
    core, px4 = make(vehicle)
    px4.run(0.1)
    long = "Preflight Fail: " + "x" * 60 + " the end"                 # 84 chars: two chunks
    chunks = [long[:50], long[50:]]
    px4.statustext(mav.MAV_SEVERITY_CRITICAL, chunks[0], msg_id=7, seq=0)
    assert core.px4_log == []                                          # waits for the rest
    px4.statustext(mav.MAV_SEVERITY_CRITICAL, chunks[1], msg_id=7, seq=1)
    assert [(st.text, st.complete) for st in core.px4_log] == [(long, True)]
    core.px4_log.clear()
    px4.statustext(mav.MAV_SEVERITY_ERROR, "y" * 50, msg_id=8, seq=0)    # its last chunk is lost
    px4.run(1.5)
    assert [(st.severity, st.text, st.complete) for st in core.px4_log] == [(mav.MAV_SEVERITY_ERROR, "y" * 50, False)]


def test_a_refused_arm_answers_with_px4s_reason_and_is_not_resent(vehicle):
    core, px4 = make(vehicle, prearm_checks="none")
    px4.run(0.5)
    px4.answer[P.MAV_CMD_COMPONENT_ARM_DISARM] = (
        P.MAV_RESULT_TEMPORARILY_REJECTED, [(mav.MAV_SEVERITY_CRITICAL, "Preflight Fail: No valid position estimate")])
    px4.statustext(mav.MAV_SEVERITY_WARNING, "an older warning")        # before the request: not the reason
    px4.run(0.1)
    answers = []
    start = px4.t
    core.request("arm", px4.t, on_done=answers.append)
    px4.run(3.0)
    assert len(px4.commands(P.MAV_CMD_COMPONENT_ARM_DISARM, start)) == 1
    assert len(answers) == 1 and not answers[0].success
    assert answers[0].message.startswith("ARM: rejected by PX4: Preflight Fail: No valid position estimate")
    assert "older" not in answers[0].message


def test_an_offboard_refusal_carries_the_reason_too(vehicle):
    core, px4 = make(vehicle, prearm_checks="none")
    px4.answer[P.MAV_CMD_DO_SET_MODE] = (P.MAV_RESULT_TEMPORARILY_REJECTED,
                                         [(mav.MAV_SEVERITY_CRITICAL, "Switching to Offboard is currently not available")])
    answers = []
    px4.run(0.2)
    core.request("offboard", px4.t, on_done=answers.append)
    px4.run(2.0, each=lambda t: core.on_wrench(t, t, vehicle.weight_n, [0, 0, 0]))
    assert answers and "rejected by PX4: Switching to Offboard is currently not available" in answers[0].message


# --- kill ---------------------------------------------------------------------------------------------

def test_kill_is_a_forced_disarm_and_stops_the_stream_at_once(vehicle):
    core, px4 = make(vehicle, prearm_checks="none")
    sent = []

    def wrench(t):
        out = core.on_wrench(t, t, vehicle.weight_n, [0, 0, 0])
        if out:
            sent.append(t)
            px4.receive(out)

    px4.run(1.5, each=wrench)
    assert sent and core.offboard.streaming
    # an arm still waiting for its ACK must not delay the kill
    px4.answer[P.MAV_CMD_COMPONENT_ARM_DISARM] = (None, [])
    arm = []
    core.request("arm", px4.t, on_done=arm.append)
    px4.run(0.05, each=wrench)
    kill = []
    t_kill = px4.t
    core.request("kill", px4.t, on_done=kill.append)
    n_before = len(sent)
    px4.answer.pop(P.MAV_CMD_COMPONENT_ARM_DISARM)
    px4.run(1.0, each=wrench)
    forced = [m for m in px4.commands(P.MAV_CMD_COMPONENT_ARM_DISARM, t_kill) if m.param2 == 21196.0]
    assert forced and forced[0].param1 == 0.0
    assert px4.rx and min(t for t, m in px4.rx if m.get_type() == "COMMAND_LONG" and m.param2 == 21196.0) <= t_kill + 2 * DT
    assert len(sent) == n_before                     # no setpoint after the kill
    assert kill and kill[0].success and "KILL: ACCEPTED" in kill[0].message
    assert arm and not arm[0].success                # superseded
    assert core.status(px4.t)[2]["killed"] == "true"
    # the operator asks for OFFBOARD again: the stream resumes
    core.request("offboard", px4.t)
    px4.run(0.2, each=wrench)
    assert len(sent) > n_before


# --- pre-arm checks ---------------------------------------------------------------------------------

def ned_quat_xyzw(yaw):
    return Rotation.from_euler("z", yaw).as_quat()


def with_mocap(core, px4, pos=(1.0, 2.0, -0.05), yaw=0.3):
    def feed(t):
        core.on_odometry(t, t, list(pos), list(ned_quat_xyzw(yaw)), [0, 0, 0], [0, 0, 0])
    return feed


def ekf(px4, flags=EKF_OK, pos=(1.0, 2.0, -0.05), yaw_fc=None):
    def send(t):
        px4.feed(px4.enc.estimator_status_encode(int(t * 1e6), flags, 0, 0, 0, 0, 0, 0, 0.01, 0.01))
        px4.feed(px4.enc.local_position_ned_encode(int(t * 1e3), *pos, 0, 0, 0))
        if yaw_fc is not None:
            q = Rotation.from_euler("z", yaw_fc).as_quat()           # xyzw
            px4.feed(px4.enc.attitude_quaternion_encode(int(t * 1e3), q[3], q[0], q[1], q[2], 0, 0, 0, [0] * 4))
    return send


def arm_answer(core, px4, each, seconds=0.5):
    px4.run(seconds, each=each)
    answers = []
    start = px4.t
    core.request("arm", px4.t, on_done=answers.append)
    px4.run(0.3, each=each)
    return answers, px4.commands(P.MAV_CMD_COMPONENT_ARM_DISARM, start)


def test_require_without_px4_estimate_refuses_with_every_reason(vehicle):
    core, px4 = make(vehicle, prearm_checks="require")
    answers, sent = arm_answer(core, px4, with_mocap(core, px4))
    assert sent == [] and answers and not answers[0].success
    msg = answers[0].message
    assert "no ESTIMATOR_STATUS" in msg and "no LOCAL_POSITION_NED" in msg and "no ATTITUDE_QUATERNION" in msg
    assert "no servo output report" in msg


@pytest.mark.parametrize("case, expect", [
    (dict(flags=EKF_OK & ~mav.ESTIMATOR_POS_HORIZ_REL), "EKF2 has no horizontal position"),
    (dict(flags=EKF_OK, pos=(1.08, 2.0, -0.05)), "8.0 cm from the mocap"),
    (dict(flags=EKF_OK, yaw_fc=0.3 + math.radians(8.0)), "yaw is 8.0 deg"),
])
def test_each_check_refuses_arming_with_its_reason(vehicle, case, expect):
    core, px4 = make(vehicle, prearm_checks="available")
    case.setdefault("yaw_fc", 0.3)
    px4.extra = ekf(px4, **case)
    answers, sent = arm_answer(core, px4, with_mocap(core, px4))
    assert sent == [] and answers and expect in answers[0].message, answers


def test_px4s_yaw_is_compared_in_its_own_frame_yawed_by_half_the_fold(vehicle):
    alpha = 1.2                                  # FC frame = body yawed alpha/2 = 34 deg
    core, px4 = make(vehicle, prearm_checks="available", fold_initial_alpha_rad=alpha)
    px4.extra = ekf(px4, yaw_fc=0.3 + alpha / 2)
    answers, sent = arm_answer(core, px4, with_mocap(core, px4))
    assert answers and answers[0].success and sent and sent[0].param1 == 1.0, answers
    # the body yaw itself (what PX4 does not estimate) is 34 deg off: refused
    core, px4 = make(vehicle, prearm_checks="available", fold_initial_alpha_rad=alpha)
    px4.extra = ekf(px4, yaw_fc=0.3)
    answers, sent = arm_answer(core, px4, with_mocap(core, px4))
    assert sent == [] and "yaw is 34.4 deg" in answers[0].message


def test_the_tolerances_are_parameters(vehicle):
    core, px4 = make(vehicle, prearm_checks="available", prearm_pos_tolerance_m=0.1, prearm_yaw_tolerance_deg=10.0)
    px4.extra = ekf(px4, pos=(1.08, 2.0, -0.05), yaw_fc=0.3 + math.radians(8.0))
    answers, sent = arm_answer(core, px4, with_mocap(core, px4))
    assert answers and answers[0].success and sent
    with pytest.raises(ValueError, match="prearm_checks"):
        BridgeConfig(prearm_checks="maybe")


def test_available_checks_let_todays_simulator_arm(vehicle):
    """No EKF2 telemetry, no mocap forwarded (morpho run: odometry_rate_hz 0): nothing to check."""
    core, px4 = make(vehicle, prearm_checks="available", odometry_rate_hz=0.0)
    answers, sent = arm_answer(core, px4, None)
    assert answers and answers[0].success and sent


# --- the fold on the ground -------------------------------------------------------------------------

def servo_output(px4, pwm):
    raw = [0] * 16
    raw[8] = int(pwm)
    px4.feed(px4.enc.servo_output_raw_encode(int(px4.t * 1e6), 0, *raw))


@pytest.mark.parametrize("prearm_mode, sent_disarmed", [(0, False), (1, False), (2, True)])
def test_a_fold_on_the_ground_waits_for_px4_to_prearm(vehicle, prearm_mode, sent_disarmed):
    core, px4 = make(vehicle, prearm_checks="none")
    px4.run(0.1)
    px4.param_value("COM_PREARM_MODE", prearm_mode)
    core.on_fold_setpoint(px4.t, 1.0)
    px4.run(0.5)
    folds = px4.commands(P.MAV_CMD_DO_SET_ACTUATOR)
    assert bool(folds) == sent_disarmed
    values = core.status(px4.t)[2]
    if sent_disarmed:
        assert values["fold_hold"] == ""
    else:
        assert "not prearmed" in values["fold_hold"] and f"COM_PREARM_MODE {prearm_mode}" in values["fold_hold"]
        px4.armed = True                                        # armed: PX4 drives the servo
        px4.run(0.5)
        assert px4.commands(P.MAV_CMD_DO_SET_ACTUATOR) and core.status(px4.t)[2]["fold_hold"] == ""


def test_the_disarmed_pwm_is_no_fold_mismatch_but_blocks_an_arm_that_would_move_the_arms(vehicle):
    core, px4 = make(vehicle, prearm_checks="available")
    px4.run(0.1)
    px4.param_value("COM_PREARM_MODE", 0)
    core.on_fold_setpoint(px4.t, 1.2)
    # PX4 disarmed holds the servo output at its disarmed PWM (here the alpha = 0 end)
    answers, sent = arm_answer(core, px4, lambda t: servo_output(px4, 1000), seconds=2.0)
    values = core.status(px4.t)[2]
    assert values["fold_output_mismatch"] == "false"
    assert sent == [] and "arming would move the arms" in answers[0].message
    assert "fold command held" in answers[0].message


def test_unknown_prearm_mode_holds_the_fold_only_when_checks_are_required(vehicle):
    for checks, held in (("require", True), ("available", False)):
        core, px4 = make(vehicle, prearm_checks=checks)
        core.on_fold_setpoint(0.0, 0.8)
        px4.run(3.0)                                       # COM_PREARM_MODE never answered
        assert bool(px4.commands(P.MAV_CMD_DO_SET_ACTUATOR)) != held, checks
