"""The simulated PX4's semantics, driven message by message (no sockets, no ROS)."""
import os
import random

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_sim.px4_sitl import NAV_LAND, NAV_LOITER, NAV_OFFBOARD, Px4Sitl, SitlConfig  # noqa: E402

ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED = 0, 1, 2, 3, 4


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


class Gcs:
    """A companion talking to the simulated PX4 through packed bytes."""

    def __init__(self, sitl, sysid=1, compid=191):
        self.sitl = sitl
        self.enc = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = []

    def send(self, msg):
        p = mav.MAVLink(None)
        p.robust_parsing = True
        for m in p.parse_buffer(msg.pack(self.enc)) or []:
            self.sitl.handle(m)
        self.collect()

    def collect(self):
        p = mav.MAVLink(None)
        for m in self.sitl.drain():
            for d in p.parse_buffer(m.pack(self.sitl.enc)) or []:
                self.rx.append((self.sitl.t, d))

    def command(self, command, *params, target=(1, 1)):
        p = list(params) + [0.0] * (7 - len(params))
        n = len(self.rx)
        self.send(self.enc.command_long_encode(target[0], target[1], command, 0, *p))
        acks = [m for _, m in self.rx[n:] if m.get_type() == "COMMAND_ACK"]
        return acks[-1].result if acks else None

    def actuator(self, controls):
        self.send(self.enc.set_actuator_control_target_encode(0, 0, 1, 1, list(controls) + [0.0] * (8 - len(controls))))

    def attitude(self, q_wxyz=(1.0, 0.0, 0.0, 0.0), thrust=0.5, mask=7):
        self.send(self.enc.set_attitude_target_encode(0, 1, 1, mask, list(q_wxyz), 0.0, 0.0, 0.0, thrust))

    def run(self, seconds, each=None):
        for _ in range(int(round(seconds / self.sitl.dt))):
            if each is not None:
                each()
            self.sitl.step(1)
        self.collect()

    def of_type(self, name, since=0.0):
        return [m for t, m in self.rx if m.get_type() == name and t >= since]


def sitl(vehicle, **cfg):
    cfg.setdefault("sensor_noise", False)
    s = Px4Sitl(vehicle, SitlConfig(**cfg), seed=1)
    return s, Gcs(s)


def test_heartbeat_and_default_telemetry_rates(vehicle):
    s, g = sitl(vehicle)
    g.run(1.0)
    hb = g.of_type("HEARTBEAT")
    assert len(hb) in (1, 2)                     # at t = 0 and, on the edge, at t = 1 s
    h = hb[0]
    assert (h.type, h.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
    assert h.custom_mode == (4 << 16) | (3 << 24) and not h.base_mode & 128 and h.base_mode & 1
    assert h.system_status == mav.MAV_STATE_STANDBY
    assert len(g.of_type("ATTITUDE_QUATERNION")) == 250 and len(g.of_type("HIGHRES_IMU")) == 250
    assert len(g.of_type("BATTERY_STATUS")) in (1, 2)
    imu = g.of_type("HIGHRES_IMU")[-1]
    assert imu.zacc == pytest.approx(-vehicle.gravity_mps2, abs=1e-6)      # resting on the ground
    b = g.of_type("BATTERY_STATUS")[-1]
    assert all(abs(v - 4200) <= 5 for v in b.voltages[:4]) and b.voltages[4] == 0xFFFF
    assert b.battery_remaining == 100 and b.current_battery == 50      # 0.5 A avionics, disarmed


def test_set_message_interval(vehicle):
    s, g = sitl(vehicle)
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 105, 20000) == ACCEPTED      # 50 Hz
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 31, -1) == ACCEPTED          # off
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 33, 10000) == FAILED         # not emulated
    t0 = s.t
    g.run(1.0)
    assert abs(len(g.of_type("HIGHRES_IMU", t0 + 0.01)) - 50) <= 1
    assert g.of_type("ATTITUDE_QUATERNION", t0 + 0.01) == []
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 31, 0) == ACCEPTED           # default again
    t1 = s.t
    g.run(0.2)
    assert len(g.of_type("ATTITUDE_QUATERNION", t1 + 0.001)) >= 49


def test_offboard_needs_a_fresh_setpoint(vehicle):
    s, g = sitl(vehicle)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == TEMP_REJECTED
    assert any("Offboard" in m.text for m in g.of_type("STATUSTEXT"))
    g.attitude(thrust=0.0)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 0, 6) == TEMP_REJECTED     # custom-mode flag missing
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
    assert s.nav == NAV_OFFBOARD
    g.run(1.5)                                   # no more setpoints: signal lost after COM_OF_LOSS_T
    assert s.nav == NAV_LAND
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == TEMP_REJECTED
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 1) == TEMP_REJECTED     # MANUAL needs RC
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 4, 3) == ACCEPTED       # AUTO.LOITER
    assert s.nav == NAV_LOITER


def test_arming_rules(vehicle):
    s, g = sitl(vehicle)
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    assert s.armed
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED      # already armed
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 3) == DENIED        # not 0 or 1
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED      # on the ground
    assert not s.armed
    # in the air: disarm refused unless forced
    s2, g2 = sitl(vehicle)
    g2.attitude(thrust=0.0)
    assert g2.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
    assert g2.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    g2.run(1.5, each=lambda: g2.attitude(thrust=0.62))
    assert s2.plant.state.pos_ned[2] < -0.3
    assert g2.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == TEMP_REJECTED
    assert s2.armed
    assert g2.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == ACCEPTED
    assert not s2.armed


def test_commands_for_others_are_not_answered_and_unknown_ones_are_unsupported(vehicle):
    s, g = sitl(vehicle)
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(5, 1)) is None
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(1, 50)) is None
    assert not s.armed
    assert g.command(mav.MAV_CMD_DO_SET_HOME, 1) == UNSUPPORTED
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, target=(0, 0)) == ACCEPTED   # broadcast
    ack = g.of_type("COMMAND_ACK")[-1]
    assert (ack.target_system, ack.target_component) == (1, 191)


def test_actuator_control_flies_on_113_and_is_ignored_on_114(vehicle):
    s, g = sitl(vehicle)
    thr = s.hover_throttle
    g.actuator([0, 0, 0, 0])
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    g.run(1.0, each=lambda: g.actuator([0, 0, 0, thr * 1.1]))
    st = s.plant.state
    assert st.pos_ned[2] < -0.2 and abs(st.pos_ned[0]) < 0.01 and not st.crashed
    np.testing.assert_allclose(s.last_controls, [0, 0, 0, thr * 1.1], atol=1e-6)
    # PX4 v1.14 removed SET_ACTUATOR_CONTROL_TARGET: no offboard signal from it
    s4, g4 = sitl(vehicle, px4_version="1.14")
    g4.actuator([0, 0, 0, thr])
    assert s4.counts["ignored_setpoints"] == 1
    assert g4.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == TEMP_REJECTED
    assert g4.command(mav.MAV_CMD_DO_SET_SERVO, 9, 1500) == UNSUPPORTED


def test_bad_setpoints_are_ignored(vehicle):
    s, g = sitl(vehicle)
    nan = float("nan")
    g.actuator([0, 0, nan, 0.5])
    g.attitude(q_wxyz=(nan, 0, 0, 0))
    g.attitude(q_wxyz=(0, 0, 0, 0))
    g.attitude(thrust=nan)
    g.send(g.enc.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], nan, 0, 0, 0.5))
    g.send(g.enc.set_attitude_target_encode(0, 1, 1, 128 | 1, [1, 0, 0, 0], 0, 0, 0, 0.5))   # no roll rate
    g.send(g.enc.set_actuator_control_target_encode(0, 0, 7, 1, [0] * 8))                    # other system
    assert s.setpoint is None and s.counts["ignored_setpoints"] == 7
    rng = random.Random(3)
    p = mav.MAVLink(None)
    p.robust_parsing = True
    for _ in range(100):
        for m in p.parse_buffer(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200)))) or []:
            s.handle(m)
    assert s.counts["bad"] > 0
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED      # still answering


def climb(g, s):
    """Open-loop climb to ~1.8 m in OFFBOARD attitude mode (level, PX4's attitude loop)."""
    g.attitude(thrust=0.0)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    g.run(1.0, each=lambda: g.attitude(thrust=1.15 * s.hover_throttle))
    g.run(1.0, each=lambda: g.attitude(thrust=0.88 * s.hover_throttle))
    g.run(0.5, each=lambda: g.attitude(thrust=s.hover_throttle))


def test_offboard_loss_lands_and_disarms(vehicle):
    s, g = sitl(vehicle)
    climb(g, s)
    z0 = s.plant.state.pos_ned[2]
    assert -2.5 < z0 < -1.0
    t_last = s.t
    vz = []
    g.run(8.0, each=lambda: vz.append(s.plant.state.vel_ned[2]) if s.nav == NAV_LAND and not s.plant.on_ground else None)
    assert s.nav == NAV_LAND
    texts = [m.text for m in g.of_type("STATUSTEXT", t_last)]
    assert any("no offboard signal" in t for t in texts)
    hb = g.of_type("HEARTBEAT", t_last)
    assert any(h.custom_mode == (4 << 16) | (6 << 24) for h in hb)
    assert np.median(vz) == pytest.approx(0.7, abs=0.1)                    # MPC_LAND_SPEED
    st = s.plant.state
    assert st.on_ground and not st.crashed and not s.armed
    assert any("Disarmed (landed)" in t for _, t in s.events)


def test_offboard_loss_can_hold_instead(vehicle):
    s, g = sitl(vehicle, offboard_loss_action="hold")
    climb(g, s)
    p0 = s.plant.state.pos_ned.copy()
    g.run(4.0)
    assert s.nav == NAV_LOITER and s.armed
    assert np.linalg.norm(s.plant.state.pos_ned - p0) < 0.5


def test_fold_servo_from_do_set_actuator_and_servo(vehicle):
    s, g = sitl(vehicle, fold_actuator_set=2)
    assert g.command(mav.MAV_CMD_DO_SET_ACTUATOR, 0.7, 1.0, 0, 0, 0, 0, 0) == ACCEPTED
    g.run(3.0)
    assert s.plant.state.alpha_rad == pytest.approx(vehicle.fold.alpha_max_rad, abs=2e-3)
    nan = float("nan")
    assert g.command(mav.MAV_CMD_DO_SET_ACTUATOR, 0.0, nan, 0, 0, 0, 0, 0) == ACCEPTED   # NaN: leave
    assert g.command(mav.MAV_CMD_DO_SET_ACTUATOR, 0.0, -1.0, 0, 0, 0, 0, 1) == ACCEPTED  # other set index
    g.run(0.5)
    assert s.plant.state.alpha_rad == pytest.approx(vehicle.fold.alpha_max_rad, abs=2e-3)
    assert g.command(mav.MAV_CMD_DO_SET_SERVO, 9, 1000) == ACCEPTED                      # PWM, v1.13
    g.run(3.0)
    assert s.plant.state.alpha_rad == pytest.approx(0.0, abs=2e-3)
    # the servo takes the linkage's time: not there after 0.5 s
    assert g.command(mav.MAV_CMD_DO_SET_ACTUATOR, nan, 1.0, 0, 0, 0, 0, 0) == ACCEPTED
    g.run(0.5)
    assert 0.05 < s.plant.state.alpha_rad < 1.4


def test_nav_land_and_preflight_disarm(vehicle):
    s, g = sitl(vehicle, disarm_preflight_s=3.0)
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    g.run(3.5)
    assert not s.armed and any("no takeoff" in t for _, t in s.events)
    s2, g2 = sitl(vehicle)
    climb(g2, s2)
    assert g2.command(mav.MAV_CMD_NAV_LAND) == ACCEPTED
    g2.run(6.0, each=lambda: g2.attitude(thrust=0.9))          # LAND ignores offboard setpoints
    assert s2.nav == NAV_LAND and s2.plant.state.on_ground and not s2.armed


# --- the fold servo's output, as PX4 reports it ------------------------------------------------

def _pwm_of_servo(vehicle, servo_rad):
    """The default calibration written out: 1000 us at the alpha = 0 toggle, 2000 us at the
    far end of the linkage's input range."""
    return 1000.0 + 1000.0 * servo_rad / vehicle.linkage.mechanism().input_range_rad


def test_servo_outputs_at_the_requested_rate(vehicle):
    s, g = sitl(vehicle)
    g.run(2.0)
    assert len(g.of_type("SERVO_OUTPUT_RAW")) in (2, 3)          # default 1 Hz (t = 0, 1, and 2 on the edge)
    assert g.of_type("ACTUATOR_OUTPUT_STATUS") == []             # off until requested
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50000) == ACCEPTED
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS,
                     20000) == ACCEPTED
    t0 = s.t
    g.run(1.0)
    assert abs(len(g.of_type("SERVO_OUTPUT_RAW", t0 + 0.001)) - 20) <= 1
    assert abs(len(g.of_type("ACTUATOR_OUTPUT_STATUS", t0 + 0.001)) - 50) <= 1
    raw = g.of_type("SERVO_OUTPUT_RAW")[-1]
    assert raw.port == 0 and raw.servo9_raw == 1000 and raw.servo1_raw == 0   # at rest at alpha = 0
    aos = g.of_type("ACTUATOR_OUTPUT_STATUS")[-1]
    assert aos.active == 16 and aos.actuator[8] == 1000.0


@pytest.mark.parametrize("how", ["actuator_set", "servo_pwm"])
def test_servo_output_is_what_px4_drives_the_servo_with(vehicle, how):
    s, g = sitl(vehicle, fold_actuator_set=2)
    g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS, 20000)
    if how == "actuator_set":
        assert g.command(mav.MAV_CMD_DO_SET_ACTUATOR, 0.0, 0.5, 0, 0, 0, 0, 0) == ACCEPTED
        expect = 1500.0 + 500.0 * 0.5                      # PX4: [-1, 1] onto 1000..2000 us
    else:
        assert g.command(mav.MAV_CMD_DO_SET_SERVO, 9, 1730) == ACCEPTED
        expect = 1730.0
    t0 = s.t
    g.run(0.1)
    # the output jumps at once, the servo (and the arm) take the linkage's time
    aos = g.of_type("ACTUATOR_OUTPUT_STATUS", t0 + 0.001)[0]
    assert aos.actuator[8] == pytest.approx(expect)
    assert _pwm_of_servo(vehicle, s.plant.state.servo_rad) < expect - 100.0
    g.run(3.0)
    assert _pwm_of_servo(vehicle, s.plant.state.servo_rad) == pytest.approx(expect, abs=0.5)
    assert g.of_type("SERVO_OUTPUT_RAW")[-1].servo9_raw == int(expect)


def test_a_stuck_servo_does_not_stop_px4s_output(vehicle):
    """fold_stuck is the servo's fault: PX4 still drives the output, the arm does not move."""
    from morpho_sim.faults import FaultInjector, FaultSchedule, parse_fault_spec

    faults = FaultInjector(FaultSchedule((parse_fault_spec("fold_stuck@0"),)), epoch_s=0.0)
    s = Px4Sitl(vehicle, SitlConfig(sensor_noise=False, fault_clock="sim"), seed=1, faults=faults)
    g = Gcs(s)
    g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 20000)
    g.command(mav.MAV_CMD_DO_SET_ACTUATOR, 1.0, 0, 0, 0, 0, 0, 0)
    g.run(3.0)
    assert g.of_type("SERVO_OUTPUT_RAW")[-1].servo9_raw == 2000
    assert s.plant.state.alpha_rad == pytest.approx(0.0, abs=1e-6)


def test_initial_output_is_the_servos_start_and_streams_can_be_absent(vehicle):
    s, g = sitl(vehicle, initial_alpha_rad=1.0, fold_servo_output=11)
    g.run(0.01)
    raw = g.of_type("SERVO_OUTPUT_RAW")[0]
    assert raw.servo11_raw == int(_pwm_of_servo(vehicle, s.plant.state.servo_rad)) and raw.servo9_raw == 0
    s, g = sitl(vehicle, servo_output_telemetry=False)             # a PX4 without the streams
    assert g.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, 50000) == FAILED
    g.run(2.0)
    assert g.of_type("SERVO_OUTPUT_RAW") == [] and g.of_type("ACTUATOR_OUTPUT_STATUS") == []


def test_configurations_share_the_wiring():
    """The bridge and the simulated PX4 read the same fold_* fields into one ServoWiring."""
    from morpho_mavlink_bridge.core import BridgeConfig
    from morpho_model.fold_servo import ServoWiring
    from morpho_sim.px4_sitl import SitlConfig

    for cfg_type in (BridgeConfig, SitlConfig):
        assert ServoWiring.of(cfg_type()) == ServoWiring()
        with pytest.raises(ValueError, match="fold_value_at_alpha_max"):
            cfg_type(fold_value_at_alpha_min=0.5, fold_value_at_alpha_max=0.5)
