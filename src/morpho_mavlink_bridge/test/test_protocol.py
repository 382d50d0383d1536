"""Pure protocol logic: PX4 modes, fcu_url, link tracking, COMMAND_ACK bookkeeping, offboard rules."""
import math

import pytest

from morpho_mavlink_bridge import protocol as P


# --- PX4 custom mode ------------------------------------------------------------------------------

def test_custom_mode_bits_are_main_16_23_and_sub_24_31():
    assert P.encode_custom_mode(6, 0) == 6 << 16
    assert P.encode_custom_mode(4, 6) == (4 << 16) | (6 << 24)
    assert P.decode_custom_mode((4 << 16) | (6 << 24)) == (4, 6)
    assert P.decode_custom_mode(0x00060000) == (6, 0)
    for main in range(9):
        for sub in range(10):
            assert P.decode_custom_mode(P.encode_custom_mode(main, sub)) == (main, sub)
    # bits 0-15 are not part of PX4's mode
    assert P.decode_custom_mode((6 << 16) | 0xFFFF) == (6, 0)


def test_mode_names():
    assert P.px4_mode_name(6) == "OFFBOARD"
    assert P.px4_mode_name(4, 6) == "AUTO.LAND"
    assert P.px4_mode_name(4, 3) == "AUTO.LOITER"
    assert P.px4_mode_name(42) == "UNKNOWN(42)"
    assert P.result_name(1) == "TEMPORARILY_REJECTED"
    assert P.result_name(None) == "NO_ACK"


def test_offboard_command_params_are_what_px4_reads():
    assert P.set_mode_offboard()[:3] == (1.0, 6.0, 0.0)      # param2 = main mode 6, not the packed word
    assert P.arm_disarm(True)[0] == 1.0 and P.arm_disarm(False)[0] == 0.0
    assert P.message_interval(105, 250.0)[:2] == (105.0, 4000.0)
    assert P.message_interval(105, 0.0)[1] == -1.0
    assert all(math.isnan(x) for x in P.nav_land()[3:])


# --- fcu_url ----------------------------------------------------------------------------------------

@pytest.mark.parametrize("url,kind,dev,loop", [
    ("udpin:127.0.0.1:14540", "udpin", "udpin:127.0.0.1:14540", True),
    ("udpout:192.168.1.5:14550", "udpout", "udpout:192.168.1.5:14550", False),
    ("tcp:localhost:5760", "tcp", "tcp:localhost:5760", True),
    ("serial:/dev/ttyAMA0:921600", "serial", "/dev/ttyAMA0", False),
])
def test_fcu_url_parsing(url, kind, dev, loop):
    u = P.parse_fcu_url(url)
    assert u.kind == kind and u.pymavlink_device == dev and u.is_loopback == loop


def test_fcu_url_serial_default_baud_and_errors():
    assert P.parse_fcu_url("serial:/dev/ttyUSB0").baud == 921600
    assert P.parse_fcu_url("serial:/dev/ttyAMA0:57600").baud == 57600
    for bad in ("", "udp:1.2.3.4", "udpin:127.0.0.1:99999", "serial:ttyAMA0", "serial:/dev/x:fast",
                "http://px4"):
        with pytest.raises(ValueError):
            P.parse_fcu_url(bad)


# --- link -------------------------------------------------------------------------------------------

def hb(link, t, sysid=1, compid=1, mav_type=2, base_mode=0, custom_mode=0):
    return link.on_heartbeat(t, sysid, compid, mav_type, 12, base_mode, custom_mode, 3)


def test_link_found_lost_found_and_state_decoded():
    link = P.LinkMonitor(1.5, 1, 1)
    assert link.state == P.LINK_NEVER and not link.up
    assert hb(link, 0.0, base_mode=128 | 1, custom_mode=P.encode_custom_mode(6)) == ["found"]
    assert link.vehicle.armed and link.vehicle.in_offboard and link.vehicle.mode_name == "OFFBOARD"
    assert hb(link, 1.0) == []
    assert not link.vehicle.armed
    assert link.update(2.4) == []
    assert link.update(2.6) == ["lost"]
    assert link.update(3.0) == []                      # reported once
    assert hb(link, 5.0) == ["found"]


def test_link_ignores_other_systems_gcs_and_companions():
    link = P.LinkMonitor(1.5, 1, 1)
    assert hb(link, 0.0, sysid=2) == []
    assert hb(link, 0.0, compid=191) == []
    assert hb(link, 0.0, mav_type=P.MAV_TYPE_GCS) == []
    assert hb(link, 0.0, mav_type=P.MAV_TYPE_ONBOARD_CONTROLLER) == []
    assert link.state == P.LINK_NEVER


# --- commands ---------------------------------------------------------------------------------------

def cmd(command=P.MAV_CMD_COMPONENT_ARM_DISARM, reliable=True, done=None):
    return P.CommandRequest(command, P.arm_disarm(True), reliable=reliable, on_done=done)


def test_command_accepted_on_first_ack():
    tr = P.CommandTracker(0.5, 4)
    finished = []
    r = tr.submit(cmd(done=finished.append), 0.0)
    send, _ = tr.poll(0.0)
    assert [(s.request, s.confirmation) for s in send] == [(r, 0)]
    assert tr.on_ack(0.1, r.command, P.MAV_RESULT_ACCEPTED) == [r]
    assert r.ok and r.outcome == "accepted" and finished == [r]
    assert tr.poll(5.0) == ([], [])


def test_command_without_ack_is_resent_with_confirmation_and_gives_up():
    tr = P.CommandTracker(0.5, 4)
    r = tr.submit(cmd(), 0.0)
    confirmations = []
    t = 0.0
    done = []
    while t < 5.0:
        send, d = tr.poll(t)
        confirmations += [s.confirmation for s in send]
        done += d
        t += 0.1
    assert confirmations == [0, 1, 2, 3]
    assert done == [r] and r.outcome == "timeout" and r.transmissions == 4


def test_temporarily_rejected_is_retried_a_bounded_number_of_times():
    tr = P.CommandTracker(0.5, 3)
    r = tr.submit(cmd(), 0.0)
    sent = 0
    t = 0.0
    while t < 10.0 and r.state != "done":
        send, _ = tr.poll(t)
        for _ in send:
            sent += 1
            tr.on_ack(t + 0.01, r.command, P.MAV_RESULT_TEMPORARILY_REJECTED)
        t += 0.05
    assert sent == 3 and r.outcome == "rejected" and not r.ok


@pytest.mark.parametrize("result", [P.MAV_RESULT_DENIED, P.MAV_RESULT_UNSUPPORTED, P.MAV_RESULT_FAILED])
def test_final_rejections_are_not_retried(result):
    tr = P.CommandTracker(0.5, 4)
    r = tr.submit(cmd(), 0.0)
    tr.poll(0.0)
    tr.on_ack(0.1, r.command, result)
    assert r.outcome == "rejected" and r.result == result
    assert tr.poll(2.0) == ([], [])


def test_in_progress_extends_the_wait():
    tr = P.CommandTracker(0.5, 4, in_progress_timeout_s=3.0)
    r = tr.submit(cmd(), 0.0)
    tr.poll(0.0)
    tr.on_ack(0.1, r.command, P.MAV_RESULT_IN_PROGRESS)
    assert tr.poll(1.0) == ([], [])                       # no resend while in progress
    tr.on_ack(2.0, r.command, P.MAV_RESULT_ACCEPTED)
    assert r.outcome == "accepted" and r.transmissions == 1


def test_one_command_of_an_id_in_flight_others_queue():
    tr = P.CommandTracker(0.5, 4)
    a = tr.submit(P.CommandRequest(511, P.message_interval(31, 250)), 0.0)
    b = tr.submit(P.CommandRequest(511, P.message_interval(105, 250)), 0.0)
    c = tr.submit(P.CommandRequest(176, P.set_mode_offboard()), 0.0)
    send, _ = tr.poll(0.0)
    assert {s.request.command for s in send} == {511, 176} and len(send) == 2
    assert send[0].request is a or send[1].request is a
    tr.on_ack(0.1, 511, 0)
    send, _ = tr.poll(0.1)
    assert [s.request for s in send] == [b]
    assert a.ok and not b.ok and c.state == "in_flight"


def test_unreliable_commands_are_sent_once_and_acks_only_recorded():
    tr = P.CommandTracker(0.5, 4)
    r = tr.submit(cmd(P.MAV_CMD_DO_SET_ACTUATOR, reliable=False), 0.0)
    send, done = tr.poll(0.0)
    assert [s.request for s in send] == [r] and done == [r] and r.outcome == "sent"
    assert tr.on_ack(0.1, P.MAV_CMD_DO_SET_ACTUATOR, 0) == []
    assert tr.last_acks[P.MAV_CMD_DO_SET_ACTUATOR][0] == 0
    assert tr.poll(3.0) == ([], [])


def test_cancel_all_finishes_pending_requests():
    tr = P.CommandTracker(0.5, 4)
    done = []
    tr.submit(cmd(done=done.append), 0.0)
    tr.poll(0.0)
    tr.submit(cmd(done=done.append), 0.0)
    tr.cancel_all("link lost")
    assert [r.outcome for r in done] == ["cancelled", "cancelled"]
    assert tr.pending() == []


# --- offboard rules ---------------------------------------------------------------------------------

class Harness:
    """OffboardManager + CommandTracker with a scripted vehicle (ACKs everything by default)."""

    def __init__(self, **cfg):
        self.mgr = P.OffboardManager(P.OffboardConfig(**cfg))
        self.tr = P.CommandTracker(0.2, 3)
        self.vehicle = P.VehicleState()
        self.hb_t = None
        self.sent = []
        self.answer = {}

    def step(self, t, link_up=True, fresh=True, age=0.0):
        for c in self.mgr.update(t, link_up, self.vehicle, self.hb_t, fresh, age):
            self.tr.submit(c, t)
        send, _ = self.tr.poll(t)
        for s in send:
            self.sent.append((t, s.request.command, s.request.params))
            result = self.answer.get(s.request.command, P.MAV_RESULT_ACCEPTED)
            if result is not None:
                self.tr.on_ack(t, s.request.command, result)
                if result == 0 and s.request.command == P.MAV_CMD_DO_SET_MODE:
                    self.vehicle.main_mode = 6
                if result == 0 and s.request.command == P.MAV_CMD_COMPONENT_ARM_DISARM:
                    self.vehicle.armed = s.request.params[0] == 1.0

    def commands(self, command):
        return [(t, p) for t, c, p in self.sent if c == command]


def test_offboard_request_waits_for_one_second_of_stream():
    h = Harness()
    answers = []
    h.mgr.request("offboard", 0.0, on_done=answers.append)
    for k in range(0, 200):
        t = k * 0.01
        h.step(t, fresh=t >= 0.3)                 # stream starts at 0.3 s
    sent = h.commands(P.MAV_CMD_DO_SET_MODE)
    assert len(sent) == 1
    t_sent, params = sent[0]
    assert t_sent >= 1.3 - 1e-9 and params[:2] == (1.0, 6.0)
    assert answers and answers[0].success


def test_offboard_request_fails_without_stream_and_nothing_is_sent():
    h = Harness(request_timeout_s=2.0)
    answers = []
    h.mgr.request("offboard", 0.0, on_done=answers.append)
    for k in range(300):
        h.step(k * 0.01, fresh=False)
    assert h.commands(P.MAV_CMD_DO_SET_MODE) == []
    assert answers and not answers[0].success and "setpoint stream" in answers[0].message


def test_stream_interruption_restarts_the_one_second_count():
    h = Harness()
    h.mgr.request("offboard", 0.0)
    for k in range(300):
        t = k * 0.01
        h.step(t, fresh=not (0.8 <= t < 0.9))     # a gap just before 1 s
    (t_sent, _), = h.commands(P.MAV_CMD_DO_SET_MODE)
    assert t_sent >= 1.9 - 1e-9


def test_requests_fail_at_once_without_link():
    h = Harness()
    answers = []
    for kind in ("arm", "disarm", "land", "offboard"):
        h.mgr.request(kind, 0.0, on_done=answers.append)
    h.step(0.0, link_up=False)
    assert len(answers) == 4 and not any(a.success for a in answers)
    assert h.sent == []


def test_setpoint_loss_in_offboard_commands_land_once():
    h = Harness(setpoint_timeout_s=0.5)
    h.vehicle.main_mode, h.vehicle.armed = 6, True
    h.hb_t = 0.0
    for k in range(100):
        h.step(k * 0.01, fresh=True, age=0.0)
    assert h.commands(P.MAV_CMD_NAV_LAND) == []
    for k in range(100, 300):                     # setpoints stop at t = 1.0
        t = k * 0.01
        h.step(t, fresh=False, age=t - 1.0)
    lands = h.commands(P.MAV_CMD_NAV_LAND)
    assert len(lands) == 1 and 1.5 <= lands[0][0] <= 1.52


def test_link_loss_abandons_requests_and_never_reenters_offboard():
    h = Harness()
    answers = []
    h.mgr.request("offboard", 0.0, on_done=answers.append)
    for k in range(50):
        h.step(k * 0.01)
    h.mgr.on_link_lost(0.5)
    assert answers and not answers[0].success
    for k in range(50, 500):                      # link back, fresh stream for 4.5 s
        h.step(k * 0.01)
    assert h.commands(P.MAV_CMD_DO_SET_MODE) == []
    assert h.commands(P.MAV_CMD_COMPONENT_ARM_DISARM) == []


def test_auto_arm_enters_offboard_then_arms_exactly_once():
    h = Harness(auto_arm=True)
    for k in range(400):
        t = k * 0.01
        if k == 200:                               # vehicle leaves OFFBOARD (failsafe)
            h.vehicle.main_mode = 4
            h.hb_t = t
        h.step(t)
    modes = h.commands(P.MAV_CMD_DO_SET_MODE)
    arms = h.commands(P.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(modes) == 1 and modes[0][0] >= 1.0 - 1e-9
    assert len(arms) == 1 and arms[0][1][0] == 1.0 and arms[0][0] >= modes[0][0]


def test_auto_arm_says_why_it_waits_once_per_kind_of_blocker():
    """auto_arm blocked by the bridge's own checks: the reason is logged (not only in the status),
    again when its kind changes, the full text again only every AUTO_ARM_WAIT_LOG_S."""
    h = Harness(auto_arm=True)
    blockers = [(0.0, "PX4's parameters are still being read"),
                (3.0, "pre-arm check failed: PX4's yaw is 30.0 deg from the mocap's (> 5.0 deg)"),
                (4.0, "pre-arm check failed: PX4's yaw is 29.0 deg from the mocap's (> 5.0 deg)"),
                (20.0, None)]
    for k in range(2200):
        t = k * 0.01
        h.mgr.arm_blocker = [b for t0, b in blockers if t >= t0 - 1e-9][-1]
        h.step(t)
    waits = [(round(t, 2), text) for t, text in h.mgr.events if text.startswith("auto_arm: waiting to arm")]
    assert [w[0] for w in waits] == [1.0, 3.0, 13.0], waits        # after pre_stream_s; kind change; 10 s on
    assert "still being read" in waits[0][1] and "30.0 deg" in waits[1][1] and "29.0 deg" in waits[2][1]
    arms = h.commands(P.MAV_CMD_COMPONENT_ARM_DISARM)
    assert len(arms) == 1 and arms[0][0] >= 20.0 - 1e-9


def test_offboard_config_enforces_px4_rules():
    with pytest.raises(ValueError):
        P.OffboardConfig(pre_stream_s=0.5)
    with pytest.raises(ValueError):
        P.OffboardConfig(setpoint_timeout_s=1.2)       # PX4's failsafe would act first
