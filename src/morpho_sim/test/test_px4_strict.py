"""The strict simulated PX4 (SitlConfig.strict): EKF2-like vision estimator, HealthAndArmingChecks,
disarmed servo outputs, the failsafe framework, Onboard streams. Driven by pymavlink-encoded
messages, no sockets, no ROS. Every expected figure comes from PX4's parameters and source rules
(docs/strict-px4.md), not from a run of this model."""
import math
import os

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_model.frames import R_to_quat_xyzw  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_sim.px4_ekf import EV_MAX_INTERVAL_S, VALID_TIMEOUT_S, EkfParams, VisionEkf  # noqa: E402
from morpho_sim.px4_sitl import Px4Sitl, SitlConfig  # noqa: E402

ACCEPTED, TEMP_REJECTED = 0, 1
G = 9.80665
ARM_DENIED = "Arming denied: Resolve system health failures first"


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


class Companion:
    """Bridge-like companion: mocap ODOMETRY at ``odom_hz``, optional attitude setpoints."""

    def __init__(self, sitl, odom_hz=50.0, estimator_type=mav.MAV_ESTIMATOR_TYPE_VISION, latency_s=0.0,
                 noise_m=0.0, seed=3):
        self.s = sitl
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=191)
        self.rx = []                     # (t, message) in arrival order
        self.odom_every = max(1, int(round(1.0 / (odom_hz * sitl.dt))))
        self.estimator_type = estimator_type
        self.vision = True
        self.setpoints = False
        self.thrust_fn = None
        self.q_wxyz = (1.0, 0.0, 0.0, 0.0)
        self.latency_steps = int(round(latency_s / sitl.dt))
        self._past = []
        self.noise_m = noise_m
        self.yaw_offset = 0.0
        self.truth = {}                  # time [ms] -> true position when PX4's step at that time ran
        self.rng = np.random.default_rng(seed)
        self.k = 0

    def send(self, msg):
        p = mav.MAVLink(None)
        for m in p.parse_buffer(msg.pack(self.enc)) or []:
            self.s.handle(m)
        self.collect()

    def collect(self):
        p = mav.MAVLink(None)
        for m in self.s.drain():
            for d in p.parse_buffer(m.pack(self.s.enc)) or []:
                self.rx.append((self.s.t, d))

    def command(self, command, *params):
        p = list(params) + [0.0] * (7 - len(params))
        n = len(self.rx)
        self.send(self.enc.command_long_encode(1, 1, command, 0, *p))
        return self.rx[n:]

    def ack(self, replies):
        acks = [m for _, m in replies if m.get_type() == "COMMAND_ACK"]
        return acks[-1].result if acks else None

    def odometry(self):
        pl = self.s.plant
        st = pl.state
        R = pl.R_fc
        if self.yaw_offset:
            co, so = math.cos(self.yaw_offset), math.sin(self.yaw_offset)
            R = np.array([[co, -so, 0.0], [so, co, 0.0], [0.0, 0.0, 1.0]]) @ R
        x, y, z, w = R_to_quat_xyzw(R)
        pos = st.pos_ned + self.rng.normal(0.0, self.noise_m, 3) if self.noise_m else st.pos_ned
        self._past.append((pos.copy(), (w, x, y, z), pl.R_fc.T @ st.vel_ned))
        if len(self._past) <= self.latency_steps:
            return
        pos, q, v_b = self._past.pop(0) if self.latency_steps else self._past.pop()
        cov = [math.nan] + [0.0] * 20
        self.send(self.enc.odometry_encode(0, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_FRD, *pos, list(q),
                                           *v_b, 0.0, 0.0, 0.0, cov, cov, 0, self.estimator_type, 100))

    def run(self, seconds):
        for _ in range(int(round(seconds / self.s.dt))):
            if self.vision and self.k % self.odom_every == 0:
                self.odometry()
            elif not self.vision:
                self._past.clear()
            if self.setpoints and self.k % 5 == 0:
                thrust = self.thrust_fn() if self.thrust_fn else 0.0
                self.send(self.enc.set_attitude_target_encode(0, 1, 1, 7, list(self.q_wxyz), 0, 0, 0, thrust))
            self.truth[int(round(self.s.t * 1e3))] = self.s.plant.state.pos_ned.copy()
            self.s.step(1)
            self.collect()
            self.k += 1

    def of_type(self, name, since=0.0):
        return [m for t, m in self.rx if m.get_type() == name and t >= since]

    def texts(self, since=0.0):
        return statustexts([(t, m) for t, m in self.rx if t >= since])


def statustexts(replies):
    """STATUSTEXTs as sentences: MAVLink 2 chunks (same non-zero id) joined in chunk_seq order."""
    out, parts = [], {}
    for _, m in replies:
        if m.get_type() != "STATUSTEXT":
            continue
        if m.id == 0:
            out.append(m.text)
            continue
        if m.id not in parts:
            parts[m.id] = []
            out.append(parts[m.id])
        parts[m.id].append((m.chunk_seq, m.text))
    return [o if isinstance(o, str) else "".join(t for _, t in sorted(o)) for o in out]


def strict(vehicle, **cfg):
    cfg.setdefault("sensor_noise", False)
    cfg.setdefault("px4_version", "1.15")
    s = Px4Sitl(vehicle, SitlConfig(strict=True, **cfg), seed=1)
    return s, Companion(s)


def set_mode(c, main, sub=0):
    return c.ack(c.command(mav.MAV_CMD_DO_SET_MODE, 1, main, sub))


def arm(c, forced=False):
    return c.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196 if forced else 0)


def set_origin(c):
    c.send(c.enc.set_gps_global_origin_encode(1, 473977420, 85455940, 488000, 0))


# --- estimator ------------------------------------------------------------------------------------------

def test_no_position_at_start_and_mocap_typed_odometry_is_not_fused(vehicle):
    s, c = strict(vehicle)
    c.estimator_type = mav.MAV_ESTIMATOR_TYPE_MOCAP        # mavlink_receiver: -> vehicle_mocap_odometry
    c.run(2.0)
    assert not s.ekf.local_position_valid and s.ekf.counts["mocap_ignored"] > 0
    assert c.of_type("LOCAL_POSITION_NED") == []           # LOCAL_POSITION_NED.hpp: only while xy_valid
    c.estimator_type = mav.MAV_ESTIMATOR_TYPE_VISION
    t0 = s.t
    c.run(0.1)
    # two samples EV_MAX_INTERVAL apart start EV position fusion
    assert s.ekf.local_position_valid and s.ekf.flags["ev_pos"]
    assert c.of_type("LOCAL_POSITION_NED", since=t0)


def _synthetic(ekf_params, latency_s, seconds=6.0, v_mps=1.0, rate_hz=250.0, ev_hz=50.0):
    """Constant-velocity flight north, level (specific force -g), EV samples ``latency_s`` old."""
    ekf = VisionEkf(ekf_params)
    dt = 1.0 / rate_hz
    every = int(round(rate_hz / ev_hz))
    errs = []

    class Odo:                                           # an ODOMETRY as pymavlink decodes one
        def __init__(self, t_meas):
            self.estimator_type, self.frame_id, self.child_frame_id = 2, 1, 1
            self.x, self.y, self.z = v_mps * t_meas, 0.0, -1.0
            self.q = [1.0, 0.0, 0.0, 0.0]
            self.vx, self.vy, self.vz = v_mps, 0.0, 0.0
            self.pose_covariance = [math.nan] + [0.0] * 20
            self.velocity_covariance = [math.nan] + [0.0] * 20
            self.quality, self.reset_counter = 100, 0

    ekf.pos_ned[:] = (0.0, 0.0, -1.0)
    ekf.vel_ned[:] = (v_mps, 0.0, 0.0)
    for k in range(int(seconds * rate_hz)):
        t = k * dt
        if k % every == 0 and t >= latency_s:
            ekf.odometry(t, Odo(t - latency_s))
        ekf.update(t, np.eye(3), np.array([0.0, 0.0, -G]), 1.0, 0.0, 0.0)
        if t > seconds / 2:
            errs.append(ekf.pos_ned[0] - v_mps * t)
    return ekf, float(np.mean(errs))


def test_ev_delay_is_compensated_only_when_configured(vehicle):
    latency = 0.1
    # EV velocity off: the position is the only aiding, its lag shows as v * latency
    _, err_right = _synthetic(EkfParams(ev_delay_s=latency, ev_ctrl=1 | 2 | 8), latency)
    _, err_wrong = _synthetic(EkfParams(ev_delay_s=0.0, ev_ctrl=1 | 2 | 8), latency)
    lag = 1.0 * latency
    assert abs(err_right) < 0.2 * lag
    assert err_wrong < -0.5 * lag            # behind the truth by a good part of v * latency


def test_position_validity_after_vision_stops_follows_ekf2_timeouts(vehicle):
    for noaid_s in (5.0, 1.0):
        s, c = strict(vehicle)
        s.params.set("EKF2_NOAID_TOUT", int(noaid_s * 1e6))
        s.ekf.p.noaid_tout_s = noaid_s
        c.run(6.0)                  # past VALID_TIMEOUT after boot (EKF2 holds the aiding time >= 0)
        assert s.ekf.local_position_valid
        c.vision = False
        # EV fusion stops after 2 x EV_MAX_INTERVAL without data; dead reckoning is exceeded
        # VALID_TIMEOUT - EKF2_NOAID_TOUT after that
        expect = 2 * EV_MAX_INTERVAL_S + max(0.0, VALID_TIMEOUT_S - noaid_s)
        c.run(expect - 0.1)
        assert s.ekf.local_position_valid, noaid_s
        c.run(0.3)
        assert not s.ekf.local_position_valid, noaid_s
        n = len(c.of_type("LOCAL_POSITION_NED"))
        c.run(1.0)
        assert len(c.of_type("LOCAL_POSITION_NED")) == n      # the stream stops with the position


def test_vision_after_a_long_dead_reckoning_resets_to_the_mocap(vehicle):
    """The bridge starts sending ODOMETRY long after boot: EKF2 has dead-reckoned (IMU noise and
    bias) with a covariance of metres; starting EV fusion resets velocity and position to the
    vision data (ev_vel_control.cpp / ev_pos_control.cpp) instead of fusing against the drifted
    state, so no sample is rejected and the estimate is the mocap's at once."""
    s = Px4Sitl(vehicle, SitlConfig(strict=True, px4_version="1.15", sensor_noise=True), seed=0)
    c = Companion(s, latency_s=0.01)
    s.params.set("EKF2_EV_DELAY", 10)
    s.ekf.p.ev_delay_s = 0.01
    c.vision = False
    c.run(12.0)
    assert s.ekf.pos_std_m()[0] > 1.0                      # dead-reckoned: metres of uncertainty
    c.vision = True
    c.run(0.5)
    assert s.ekf.local_position_valid and s.ekf.counts["rejected"] == 0
    err = np.abs(s.ekf.pos_ned - s.plant.state.pos_ned)
    assert np.all(err < 3.0 * float(s.params["EKF2_EVP_NOISE"])), err
    n = len(c.rx)
    c.run(0.5)
    m = [m for _, m in c.rx[n:] if m.get_type() == "LOCAL_POSITION_NED"][-1]
    assert np.hypot(m.x - s.plant.state.pos_ned[0], m.y - s.plant.state.pos_ned[1]) < 0.05


def test_heading_from_the_magnetometer_when_ev_yaw_is_not_fused(vehicle):
    err = 0.6
    s, c = strict(vehicle, mag_yaw_error_rad=err)
    s.params.set("EKF2_EV_CTRL", 1 | 2 | 4)                 # no yaw bit
    s.ekf.p.ev_ctrl = 1 | 2 | 4
    c.run(2.0)
    yaw_true = math.atan2(s.plant.R_fc[1, 0], s.plant.R_fc[0, 0])
    assert s.ekf.local_position_valid and not s.ekf.flags["ev_yaw"]
    assert abs(s.ekf.yaw_rad - yaw_true - err) < 0.05        # the wrong heading is kept, silently
    assert not s.ekf.pre_flt_fail_innov_heading
    # with the yaw bit and a small mag error, EV yaw takes over and the heading is the mocap's
    s2, c2 = strict(vehicle, mag_yaw_error_rad=0.1)
    c2.run(3.0)
    assert s2.ekf.flags["ev_yaw"] and abs(s2.ekf.yaw_rad - yaw_true) < 0.02


def test_ev_yaw_jump_fails_the_heading_check_until_ekf2_resets(vehicle):
    s, c = strict(vehicle)
    set_origin(c)
    c.run(2.0)
    assert s.ekf.flags["ev_yaw"]
    c.yaw_offset = 0.5                                     # > gate: rejected, then reset after NOAID_TOUT
    c.run(1.5)
    assert s.ekf.pre_flt_fail_innov_heading
    n = len(c.rx)
    assert c.ack(arm(c)) == TEMP_REJECTED
    assert statustexts(c.rx[n:]) == ["Preflight Fail: heading estimate not stable", ARM_DENIED]
    c.run(float(s.params["EKF2_NOAID_TOUT"]) * 1e-6)      # ev_yaw_control: fusion failing -> reset
    assert not s.ekf.pre_flt_fail_innov_heading
    assert any("resetting" in e for _, e in s.ekf.events)


# --- arming ------------------------------------------------------------------------------------------------

def test_arming_in_hold_needs_local_and_global_position(vehicle):
    s, c = strict(vehicle)
    r = arm(c)
    types = [m.get_type() for _, m in r]
    assert c.ack(r) == TEMP_REJECTED and not s.armed
    assert statustexts(r) == [ARM_DENIED]
    assert types.index("STATUSTEXT") < types.index("COMMAND_ACK")    # text before the ACK
    c.run(2.0)                                             # vision, but no global origin: Hold cannot run
    assert c.ack(arm(c)) == TEMP_REJECTED
    set_origin(c)
    c.run(0.1)
    assert c.ack(arm(c)) == ACCEPTED and s.armed


def test_position_becomes_valid_for_commander_one_second_after_ekf2(vehicle):
    s, c = strict(vehicle)
    set_origin(c)
    c.run(0.1)
    assert s.ekf.local_position_valid
    c.run(0.8)                                             # checkPosVelValidity: 1 s probation
    assert s.flags.local_position_invalid and c.ack(arm(c)) == TEMP_REJECTED
    c.run(0.3)
    assert not s.flags.local_position_invalid and c.ack(arm(c)) == ACCEPTED


def test_offboard_attitude_arms_without_vision_and_land_never_arms(vehicle):
    s, c = strict(vehicle)
    c.vision = False
    c.setpoints = True
    c.run(1.0)
    assert set_mode(c, 4, 6) == TEMP_REJECTED              # AUTO.LAND needs a local position
    assert set_mode(c, 6) == ACCEPTED
    assert c.ack(arm(c)) == ACCEPTED and s.armed            # OFFBOARD (attitude) needs no position


# --- servo outputs -------------------------------------------------------------------------------------------

def _fold(c, value):
    return c.ack(c.command(mav.MAV_CMD_DO_SET_ACTUATOR, *([math.nan] * 6), 0.0)) if value is None else \
        c.ack(c.command(mav.MAV_CMD_DO_SET_ACTUATOR, value, math.nan, math.nan, math.nan, math.nan, math.nan, 0.0))


def _servo_raw(c, s, since):
    n = s.cfg.fold_servo_output
    return [getattr(m, f"servo{n}_raw") for m in c.of_type("SERVO_OUTPUT_RAW", since)]


@pytest.mark.parametrize("prearm_mode,button,moves_after_5s", [(0, "none", False), (1, "none", False),
                                                                 (1, "off", True), (2, "none", True)])
def test_fold_output_disarmed_and_prearmed(vehicle, prearm_mode, button, moves_after_5s):
    s, c = strict(vehicle, safety_button=button)
    s.params.set("COM_PREARM_MODE", prearm_mode)
    dis = s._disarmed_us()
    assert dis == 900
    servo0 = s.plant.fold.servo_rad
    c.run(0.5)
    servo_dis = s.plant.fold.servo_rad                     # where a 900 us pulse puts the servo
    assert _fold(c, 1.0) == ACCEPTED                       # command the far end (2000 us)
    c.run(2.0)
    if prearm_mode == 1 and button == "off":               # safety off: prearmed from boot
        assert s.plant.fold.servo_rad != pytest.approx(servo_dis, abs=1e-6)
        return
    assert set(_servo_raw(c, s, 0.0)) == {900}              # SERVO_OUTPUT_RAW: the real (disarmed) output
    assert s.plant.fold.servo_rad == pytest.approx(servo_dis, abs=1e-9)
    assert abs(servo_dis - servo0) <= abs(s._servo_cal.servo_from_pwm(900.0) - servo0) + 1e-9
    c.run(3.5)                                             # past COM_PREARM_MODE 2's 5 s after boot
    moved = s.plant.fold.servo_rad > servo_dis + 0.1
    assert moved == moves_after_5s
    assert (_servo_raw(c, s, s.t - 0.5)[-1] == 2000) == moves_after_5s


def test_fold_output_follows_the_command_once_armed(vehicle):
    s, c = strict(vehicle)
    c.vision = False
    c.setpoints = True
    c.run(1.0)
    _fold(c, 1.0)
    c.run(0.5)
    servo_dis = s.plant.fold.servo_rad
    set_mode(c, 6)
    assert c.ack(arm(c)) == ACCEPTED
    c.run(1.0)
    assert s.plant.fold.servo_rad > servo_dis + 0.1 and _servo_raw(c, s, s.t - 0.3)[-1] == 2000


# --- failsafes ------------------------------------------------------------------------------------------------

def _take_off(s, c, alt_m=2.0, seconds=5.0):
    """The companion flies OFFBOARD level attitude with its own altitude loop on the mocap."""
    hover = s.hover_throttle

    def thrust():
        st = s.plant.state
        return float(np.clip(hover + 0.08 * (alt_m + st.pos_ned[2]) + 0.12 * st.vel_ned[2], 0.0, 1.0))
    c.thrust_fn = thrust
    c.setpoints = True
    c.run(1.2)
    assert set_mode(c, 6) == ACCEPTED and c.ack(arm(c)) == ACCEPTED
    c.run(seconds)
    assert -s.plant.state.pos_ned[2] > 0.7 * alt_m


def test_vision_loss_in_offboard_keeps_offboard_then_offboard_loss_descends(vehicle):
    s, c = strict(vehicle)
    _take_off(s, c)
    c.vision = False
    c.run(3.0)
    assert not s.ekf.local_position_valid and s.flags.local_position_invalid
    assert s.mode_name == "OFFBOARD" and not s.failsafe    # attitude offboard needs no position
    t_cut = s.t
    c.setpoints = False
    assert int(s.params["COM_OBL_RC_ACT"]) == 4            # the bench set-up (offboard_loss_action land)
    assert float(s.params["COM_FAIL_ACT_T"]) >= 1.0
    c.run(s.com_of_loss_t_s - 0.05)
    assert s.mode_name == "OFFBOARD"
    c.run(0.1)
    # COM_OBL_RC_ACT 4 (Land) -> Land needs a local position: checkModeFallback makes it RTL ->
    # RTL needs a global position, Land a local one -> Descend. The mode fallback starts no
    # COM_FAIL_ACT_T hold (UserTakeoverAllowed::Always): the switch is at COM_OF_LOSS_T
    assert s.mode_name == "DESCEND" and s.failsafe
    assert "Failsafe activated" in c.texts(since=t_cut)
    hb = c.of_type("HEARTBEAT", since=s.t - 1.1)
    c.run(1.1)
    hb = c.of_type("HEARTBEAT", since=s.t - 1.1)[-1]
    assert hb.custom_mode == (4 << 16) | (6 << 24)          # DESCEND reports as AUTO.LAND
    ess = c.of_type("EXTENDED_SYS_STATE", since=s.t - 0.5)[-1]
    assert ess.landed_state == mav.MAV_LANDED_STATE_LANDING
    c.run(8.0)
    touch = [e for t, e in s.events if t > t_cut and e.startswith("touchdown")]
    assert touch, s.events[-10:]
    speed = float(touch[0].split()[2])
    land = float(s.params["MPC_LAND_SPEED"])
    print(f"descend touchdown {speed:.2f} m/s (MPC_LAND_SPEED {land})")
    assert 0.5 * land < speed < 1.5 * land                 # FlightTaskDescend: land speed on baro vz


@pytest.mark.parametrize("obl_rc_act,origin,mode", [(4, False, "AUTO.LAND"), (5, True, "AUTO.LOITER"),
                                                    (5, False, "AUTO.LAND")])
def test_offboard_loss_with_vision_follows_com_obl_rc_act(vehicle, obl_rc_act, origin, mode):
    """With vision the local position is valid: Land (4) lands; Hold (5) holds if there is a
    global position (a global origin), else Hold cannot run on a multicopter -> RTL (needs it
    too) -> Land. On the EKF's position, at COM_OF_LOSS_T (no COM_FAIL_ACT_T hold)."""
    s, c = strict(vehicle)
    s.params.set("COM_OBL_RC_ACT", obl_rc_act)             # read by the commander at run time
    if origin:
        set_origin(c)
    _take_off(s, c)
    c.setpoints = False
    c.run(s.com_of_loss_t_s + 0.1)
    assert s.mode_name == mode and s.failsafe
    xy0 = s.plant.state.pos_ned[:2].copy()
    c.run(6.0)
    assert np.hypot(*(s.plant.state.pos_ned[:2] - xy0)) < 0.5


def test_px4_default_offboard_loss_without_rc_is_altitude_or_position_mode_not_a_landing(vehicle):
    """COM_OBL_RC_ACT 0 (PX4's default) on v1.15 without RC: Position mode with centred sticks
    (holds the position) with vision; without vision Position cannot run -> Altitude mode
    (COM_POSCTL_NAVL 0): altitude held on the barometer, no landing."""
    s, c = strict(vehicle)
    s.params.set("COM_OBL_RC_ACT", 0)
    _take_off(s, c)
    c.setpoints = False
    c.run(s.com_of_loss_t_s + 0.1)
    assert s.mode_name == "POSCTL" and s.failsafe
    xy0 = s.plant.state.pos_ned[:2].copy()
    c.run(3.0)
    assert np.hypot(*(s.plant.state.pos_ned[:2] - xy0)) < 0.5 and s.plant.state.pos_ned[2] < -1.0
    hb = c.of_type("HEARTBEAT", since=s.t - 1.1)[-1]
    assert hb.custom_mode == 3 << 16                        # POSCTL main mode 3

    s, c = strict(vehicle)
    s.params.set("COM_OBL_RC_ACT", 0)
    _take_off(s, c)
    c.vision = False
    c.run(2.0)
    c.setpoints = False
    c.run(s.com_of_loss_t_s + 0.1)
    assert s.mode_name == "ALTCTL" and s.failsafe
    z0 = float(s.plant.state.pos_ned[2])
    c.run(5.0)
    hb = c.of_type("HEARTBEAT", since=s.t - 1.1)[-1]
    assert hb.custom_mode == 2 << 16 and s.armed            # ALTCTL main mode 2, still flying
    assert abs(float(s.plant.state.pos_ned[2]) - z0) < 0.5 and not s.plant.on_ground
    s.params.set("COM_POSCTL_NAVL", 1)                       # Land/Descend instead
    c.run(0.1)
    assert s.mode_name == "DESCEND"


# --- telemetry ---------------------------------------------------------------------------------------------------

def test_local_position_ned_matches_the_plant_within_the_filters_uncertainty(vehicle):
    s, c = strict(vehicle)
    c.noise_m = 0.02
    _take_off(s, c, seconds=3.0)
    worst = []
    for _ in range(40):
        c.run(0.05)
        m = c.of_type("LOCAL_POSITION_NED", since=s.t - 0.04)[-1]
        err = np.array([m.x, m.y, m.z]) - c.truth[m.time_boot_ms]
        worst.append(np.abs(err) / (4.0 * s.ekf.pos_std_m() + 0.01))
    assert np.max(worst) < 1.0


def test_sys_status_and_estimator_status_bits(vehicle):
    s, c = strict(vehicle)
    c.vision = False
    c.run(1.0)
    F = mav
    est = c.of_type("ESTIMATOR_STATUS")[-1].flags
    assert est & F.ESTIMATOR_ATTITUDE and est & F.ESTIMATOR_VELOCITY_VERT and est & F.ESTIMATOR_POS_VERT_ABS
    assert est & F.ESTIMATOR_CONST_POS_MODE and not est & F.ESTIMATOR_POS_HORIZ_REL
    ss = c.of_type("SYS_STATUS")[-1]
    for bit in (F.MAV_SYS_STATUS_SENSOR_3D_GYRO, F.MAV_SYS_STATUS_SENSOR_3D_ACCEL, F.MAV_SYS_STATUS_SENSOR_3D_MAG,
                F.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, F.MAV_SYS_STATUS_AHRS,
                F.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL):
        assert ss.onboard_control_sensors_present & bit and ss.onboard_control_sensors_enabled & bit
    assert not ss.onboard_control_sensors_health & F.MAV_SYS_STATUS_PREARM_CHECK    # Hold cannot arm
    assert c.of_type("EXTENDED_SYS_STATE")[-1].landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    c.vision = True
    set_origin(c)
    c.run(1.5)
    est = c.of_type("ESTIMATOR_STATUS")[-1].flags
    assert est & F.ESTIMATOR_POS_HORIZ_REL and est & F.ESTIMATOR_VELOCITY_HORIZ
    assert not est & F.ESTIMATOR_CONST_POS_MODE
    assert c.of_type("SYS_STATUS")[-1].onboard_control_sensors_health & F.MAV_SYS_STATUS_PREARM_CHECK


def test_onboard_default_rates_and_highres_imu_capped_at_imu_integ_rate(vehicle):
    s, c = strict(vehicle)
    c.vision = False
    c.run(2.0)
    n = {k: len([m for t, m in c.rx if m.get_type() == k and t > 1.0 + 1e-9]) for k in
         ("ATTITUDE", "HIGHRES_IMU", "SYS_STATUS", "EXTENDED_SYS_STATE", "ESTIMATOR_STATUS")}
    assert n == {"ATTITUDE": 100, "HIGHRES_IMU": 50, "SYS_STATUS": 5, "EXTENDED_SYS_STATE": 5,
                 "ESTIMATOR_STATUS": 1}
    c.ack(c.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU, 4000))   # ask 250 Hz
    t0 = s.t
    c.run(1.0)
    got = len(c.of_type("HIGHRES_IMU", since=t0 + 1e-9))
    assert abs(got - int(s.params["IMU_INTEG_RATE"])) <= 1          # 250 Hz asked, 200 Hz integrated
    k, ck = Px4Sitl(vehicle, SitlConfig(px4_version="1.15", sensor_noise=False), seed=1), None
    ck = Companion(k)
    ck.vision = False
    ck.ack(ck.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU, 4000))
    ck.run(1.0)
    assert len(ck.of_type("HIGHRES_IMU", since=1e-9)) >= 249        # the kind stand-in: no cap
