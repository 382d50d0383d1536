"""The simulated PX4's v1.14/v1.15 mode: AUTOPILOT_VERSION, the parameter protocol, PX4's rate
controller and control allocator (no sockets, no ROS; the last test starts the `sim` node)."""
import math
import os
import struct

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_mavlink_bridge.px4_info import info_from_msg  # noqa: E402
from morpho_model.geometry import effectiveness_matrix  # noqa: E402
from morpho_model.px4_airframe import ca_rotor_params, px4_mix  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_sim.px4_allocation import ControlAllocator  # noqa: E402
from morpho_sim.px4_params import (INT32, REAL32, MORPHOCOPTER_TUNE, airframe_file_text, airframe_path,  # noqa: E402
                                   f32, float_as_int32, int32_as_float, read_params_file)
from morpho_sim.px4_sitl import NAV_OFFBOARD, Px4Sitl, SitlConfig  # noqa: E402

from .test_px4_loop import Loop  # noqa: E402  (BridgeCore + the stand-in through MAVLink bytes)

ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED = 0, 1, 2, 3


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


class Gcs:
    """A companion talking to the simulated PX4 through packed bytes."""

    def __init__(self, sitl):
        self.sitl = sitl
        self.enc = mav.MAVLink(None, srcSystem=1, srcComponent=191)
        self.rx = []

    def send(self, msg):
        p = mav.MAVLink(None)
        for m in p.parse_buffer(msg.pack(self.enc)) or []:
            self.sitl.handle(m)
        self.collect()

    def collect(self):
        p = mav.MAVLink(None)
        for m in self.sitl.drain():
            for d in p.parse_buffer(m.pack(self.sitl.enc)) or []:
                self.rx.append(d)

    def since(self, n, name=None):
        return [m for m in self.rx[n:] if name is None or m.get_type() == name]

    def command(self, command, *params, target=(1, 1)):
        n = len(self.rx)
        self.send(self.enc.command_long_encode(target[0], target[1], command, 0,
                                               *(list(params) + [0.0] * (7 - len(params)))))
        acks = self.since(n, "COMMAND_ACK")
        return acks[-1].result if acks else None

    def param_set(self, name, value, ptype=REAL32, target=(1, 1)):
        n = len(self.rx)
        wire = int32_as_float(value) if ptype == INT32 else value
        self.send(self.enc.param_set_encode(target[0], target[1], name.encode(), wire, ptype))
        return self.since(n, "PARAM_VALUE")

    def param_read(self, name="", index=-1):
        n = len(self.rx)
        self.send(self.enc.param_request_read_encode(1, 1, name.encode(), index))
        return self.since(n, "PARAM_VALUE")

    def rates(self, r=(0.0, 0.0, 0.0), thrust=0.0):
        self.send(self.enc.set_attitude_target_encode(0, 1, 1, 128, [1, 0, 0, 0], *r, thrust))

    def run(self, seconds, each=None):
        for _ in range(int(round(seconds / self.sitl.dt))):
            if each is not None:
                each()
            self.sitl.step(1)
        self.collect()


def sitl(vehicle, **cfg):
    cfg.setdefault("sensor_noise", False)
    s = Px4Sitl(vehicle, SitlConfig(**cfg), seed=1)
    return s, Gcs(s)


def value_of(m):
    return float_as_int32(m.param_value) if m.param_type == INT32 else m.param_value


# --- AUTOPILOT_VERSION ----------------------------------------------------------------------------

@pytest.mark.parametrize("version,packed", [("1.13", 0x010D03FF), ("1.14", 0x010E03FF), ("1.15", 0x010F04FF)])
def test_autopilot_version_per_version(vehicle, version, packed):
    s, g = sitl(vehicle, px4_version=version)
    n = len(g.rx)
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    types = [m.get_type() for m in g.since(n)]
    assert types.index("AUTOPILOT_VERSION") < types.index("COMMAND_ACK")       # PX4 sends it first
    av = g.since(n, "AUTOPILOT_VERSION")[0]
    assert av.flight_sw_version == packed and av.middleware_sw_version == packed
    assert struct.pack(">I", av.flight_sw_version)[-1] == mav.FIRMWARE_VERSION_TYPE_OFFICIAL
    info = info_from_msg(av)                                      # the bridge reads it the same way
    assert info.version == tuple(int(x) for x in (version + (".3" if version != "1.15" else ".4")).split("."))
    caps = av.capabilities
    for bit in (mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT, mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
                mav.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
                mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2):
        assert caps & bit
    assert bool(caps & 1024) == (version in ("1.13", "1.14"))     # SET_ACTUATOR_TARGET (now RESERVED3)
    assert bool(caps & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) == (version != "1.13")
    # the legacy command, any target component (PX4 ignores it for this one)
    n = len(g.rx)
    assert g.command(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1, target=(1, 77)) == ACCEPTED
    assert g.since(n, "AUTOPILOT_VERSION")[0].flight_sw_version == packed
    # a message the stand-in has no stream for: DENIED, nothing sent
    n = len(g.rx)
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT) == DENIED
    assert g.since(n, "GLOBAL_POSITION_INT") == []
    # one it streams: sent once, ACCEPTED; another system: not answered
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_BATTERY_STATUS) == ACCEPTED
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, target=(7, 1)) is None


# --- parameter protocol -------------------------------------------------------------------------------

def test_param_set_read_and_int32_bytewise(vehicle):
    s, g = sitl(vehicle, px4_version="1.15")
    count = len(s.params)
    (pv,) = g.param_set("MC_ROLLRATE_P", 0.123)
    assert pv.param_id == "MC_ROLLRATE_P" and pv.param_type == REAL32
    assert pv.param_value == pytest.approx(f32(0.123), abs=0) and s.params["MC_ROLLRATE_P"] == f32(0.123)
    assert pv.param_count == count and pv.param_index == s.params.index("MC_ROLLRATE_P")
    (rd,) = g.param_read("MC_ROLLRATE_P")
    assert (rd.param_value, rd.param_index) == (pv.param_value, pv.param_index)
    (by_index,) = g.param_read(index=pv.param_index)
    assert by_index.param_id == "MC_ROLLRATE_P" and by_index.param_value == pv.param_value
    # INT32 travels bytewise in the float field: 4 -> a denormal, -1 -> a NaN pattern
    (ci,) = g.param_read("CA_ROTOR_COUNT")
    assert ci.param_type == INT32 and float_as_int32(ci.param_value) == 4 and 0.0 < ci.param_value < 1e-40
    for v in (3, -1, 2**31 - 1):
        (pv,) = g.param_set("MC_AIRMODE", v, INT32)
        assert pv.param_type == INT32 and value_of(pv) == v == s.params["MC_AIRMODE"]
    (pv,) = g.param_set("MC_AIRMODE", 0, INT32)
    # what PX4 drops without a word: unknown name, the wrong type, another system; a NaN is stored
    assert g.param_set("MC_NO_SUCH_PARAM", 1.0) == []
    assert g.param_set("CA_ROTOR_COUNT", 4.0, REAL32) == [] and s.params["CA_ROTOR_COUNT"] == 4
    assert g.param_set("MC_ROLLRATE_P", 0.2, target=(9, 1)) == [] and s.params["MC_ROLLRATE_P"] == f32(0.123)
    assert g.param_read("MC_NO_SUCH_PARAM") == [] and g.param_read(index=count) == []
    (nan,) = g.param_set("MC_ROLLRATE_FF", math.nan)
    assert math.isnan(nan.param_value) and math.isnan(s.params["MC_ROLLRATE_FF"])
    assert s.param_protocol.refused == 2


@pytest.mark.parametrize("version", ["1.13", "1.15"])
def test_param_list(vehicle, version):
    s, g = sitl(vehicle, px4_version=version)
    n = len(g.rx)
    g.send(g.enc.param_request_list_encode(1, 1))
    values = g.since(n, "PARAM_VALUE")
    assert values[0].param_id == "_HASH_CHECK" and values[0].param_index == 0xFFFF  # PX4's first one (-1)
    listed = [m for m in values if m.param_index != 0xFFFF]
    names = [m.param_id for m in listed]
    assert len(listed) == listed[0].param_count == len(s.params)
    assert len(set(names)) == len(names) and sorted(m.param_index for m in listed) == list(range(len(names)))
    assert all(m.param_count == len(names) for m in values)
    for needed in ("MC_ROLLRATE_K", "MC_RR_INT_LIM", "MC_YAWRATE_MAX", "COM_OF_LOSS_T", "MPC_LAND_SPEED"):
        assert needed in names
    if version == "1.13":
        assert "SYS_CTRL_ALLOC" in names and not [x for x in names if x.startswith("CA_")]
        assert s.params["MC_ROLLRATE_P"] == f32(s.rate_ctrl.kp[0])       # the gains the 1.13 stand-in flies
    else:
        assert "CA_ROTOR3_KM" in names and "CA_ROTOR11_PX" in names and "SYS_CTRL_ALLOC" not in names


def test_sitl_config_values_are_mirrored_and_followed(vehicle):
    s, g = sitl(vehicle, px4_version="1.15", com_of_loss_t_s=0.5, land_speed_mps=0.9)
    assert g.param_read("COM_OF_LOSS_T")[0].param_value == f32(0.5)
    assert g.param_read("MPC_LAND_SPEED")[0].param_value == f32(0.9)
    g.run(1.1)
    g.param_set("COM_OF_LOSS_T", 3.0)
    g.rates(thrust=0.0)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
    g.run(2.0)
    assert s.nav == NAV_OFFBOARD and s.offboard_signal()        # 2 s without setpoints: still within 3 s


def test_parameter_updates_reach_a_module_at_most_once_a_second(vehicle):
    s, g = sitl(vehicle, px4_version="1.15")
    g.run(1.2)
    g.param_set("MC_ROLLRATE_P", 0.2)
    g.run(0.008)
    assert s.rate_ctrl.p[0] == pytest.approx(f32(0.2))            # after a quiet second: the next cycle
    g.param_set("MC_ROLLRATE_P", 0.3)
    g.run(0.5)
    assert s.rate_ctrl.p[0] == pytest.approx(f32(0.2))            # PX4's 1 s SubscriptionInterval
    g.run(0.6)
    assert s.rate_ctrl.p[0] == pytest.approx(f32(0.3))


def test_airframe_file_is_the_generated_one(vehicle):
    path = airframe_path()
    assert path.read_text() == airframe_file_text(vehicle)       # regenerate: python -m morpho_sim.px4_params --write
    values = {name: v for _, (name, v, _) in read_params_file(path)}
    ca = ca_rotor_params(0.0, vehicle)
    assert values["CA_ROTOR_COUNT"] == 4
    for k, v in ca.items():
        assert f32(values[k]) == f32(v), k
    for k, v in MORPHOCOPTER_TUNE.items():
        assert values[k] == pytest.approx(v)
    s, _ = sitl(vehicle, px4_version="1.15")
    for k, v in values.items():
        assert s.params[k] == (v if isinstance(v, int) else f32(v)), k


# --- flight control -----------------------------------------------------------------------------------------

def armed_on_ground(vehicle, thrust=0.3, rate_sp=(0.0, 0.0, 0.0), **cfg):
    """Armed in OFFBOARD body-rate mode, 1.2 s after boot (past PX4's first parameter interval),
    with a collective too low to lift off."""
    cfg.setdefault("px4_version", "1.15")
    s, g = sitl(vehicle, **cfg)
    each = lambda: g.rates(rate_sp, thrust)  # noqa: E731
    g.rates(rate_sp, thrust)
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
    assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
    g.run(1.2, each)
    assert s.plant.on_ground and s.armed
    return s, g, each


@pytest.mark.parametrize("apply_armed", [False, True])
def test_ca_rotor_change_while_armed_waits_for_disarm(vehicle, apply_armed):
    s, g, each = armed_on_ground(vehicle, ca_apply_armed=apply_armed)
    before = s.last_outputs.copy()
    np.testing.assert_allclose(before, 0.3, atol=1e-9)           # thrust column -1 per rotor
    (pv,) = g.param_set("CA_ROTOR0_CT", 5.0)                      # rotor 0 modelled half as strong
    assert pv.param_value == 5.0                                  # the store has it at once ...
    g.run(0.5, each)
    if not apply_armed:
        np.testing.assert_array_equal(s.last_outputs, before)     # ... stock PX4 flies the old matrix
        assert s.ca_pending and s.ca_applied == []
        assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == ACCEPTED
        g.run(0.1)
        assert not s.ca_pending and s.ca_applied and s.ca_applied[-1][1] is False   # taken while disarmed
        assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        g.run(0.1, each)
    else:
        assert s.ca_applied and s.ca_applied[-1][1] is True
    after = s.last_outputs
    assert after[0] > before[0] + 0.1                             # the weak rotor now gets more
    assert np.abs(after - before).max() > 0.1


def test_px4_116_applies_the_geometry_armed(vehicle):
    s, g, each = armed_on_ground(vehicle, px4_version="1.16")
    before = s.last_outputs.copy()
    g.param_set("CA_ROTOR0_CT", 5.0)
    g.run(0.1, each)
    assert s.ca_applied and s.ca_applied[-1][1] is True and s.last_outputs[0] > before[0] + 0.1
    n = len(g.rx)
    assert g.command(mav.MAV_CMD_REQUEST_MESSAGE, mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION) == ACCEPTED
    assert g.since(n, "AUTOPILOT_VERSION")[0].flight_sw_version == 0x011000FF


def test_doubling_rollrate_k_doubles_the_roll_torque_at_once(vehicle):
    s, g, each = armed_on_ground(vehicle, rate_sp=(1.0, 0.0, 0.0))
    tau = s.last_controls[0]
    p = s.params["MC_ROLLRATE_P"]
    assert tau == pytest.approx(p * 1.0, rel=0.02)                 # K P e with e = 1 rad/s, at rest
    integral = s.rate_ctrl.integral.copy()
    g.param_set("MC_ROLLRATE_K", 2.0)
    g.run(s.dt, each)
    assert s.last_controls[0] == pytest.approx(2.0 * tau, rel=0.02)
    np.testing.assert_array_equal(s.rate_ctrl.integral, integral)  # kept (and frozen on the ground)


def test_pure_roll_command_allocates_to_roll_and_matches_px4_mix(vehicle):
    """Two independent models of PX4's allocation agree (the stand-in's ControlAllocator with
    all six rows, morpho_model.px4_airframe.px4_mix), and on the airframe's equivalent
    vertical geometry a roll command is pure roll torque on the true vehicle."""
    ca = ca_rotor_params(0.0, vehicle)
    alloc = ControlAllocator(ca)
    np.testing.assert_allclose(alloc.mix[:, [0, 1, 2, 5]], px4_mix(ca), atol=1e-6)
    np.testing.assert_allclose(alloc.mix[:, 5], -1.0, atol=1e-6)  # collective: every rotor alike
    span = vehicle.rotors.thrust_max_n - vehicle.rotors.thrust_min_n
    B = effectiveness_matrix(0.0, vehicle)                        # the true (tilted) vehicle: [T, tau]
    base = alloc.allocate([0, 0, 0, 0, 0, -0.5]).copy()
    u = alloc.allocate([0.1, 0, 0, 0, 0, -0.5])
    w = B @ ((u - base) * span)
    assert w[1] > 0.3                                             # roll torque ...
    np.testing.assert_allclose(w[[0, 2, 3]], 0.0, atol=1e-6 * w[1])  # ... and nothing else
    pos, neg = alloc.status(0.0)
    assert alloc.torque_achieved and not pos[0] and not neg[0]


def test_tilted_axes_in_the_allocator_would_freeze_the_rate_integrators(vehicle):
    """Why the airframe gives PX4 vertical equivalent axes: with the rotors' true 25 deg
    tilt in CA_ROTORn_AX/AY/AZ, PX4's multirotor allocation (3-D thrust kept) trades torque
    against lateral force and reports the roll torque as unallocated."""
    from morpho_model.geometry import rotor_positions_frd, rotor_thrust_axes_frd

    tilted = dict(ca_rotor_params(0.0, vehicle))
    pos, axes = rotor_positions_frd(0.0, vehicle), rotor_thrust_axes_frd(0.0, vehicle)
    for i in range(4):
        for k, f in enumerate("XYZ"):
            tilted[f"CA_ROTOR{i}_P{f}"], tilted[f"CA_ROTOR{i}_A{f}"] = float(pos[i, k]), float(axes[i, k])
        tilted[f"CA_ROTOR{i}_CT"] = float(vehicle.rotors.thrust_max_n)
    alloc = ControlAllocator(tilted)
    alloc.allocate([0, 0, 0, 0, 0, -0.5])
    alloc.allocate([0.1, 0, 0, 0, 0, -0.5])
    up, down = alloc.status(0.0)
    assert not alloc.torque_achieved and up[0] and not down[0]


def test_attitude_steps_are_well_damped_at_alpha_0(vehicle):
    """The tune: 10 deg roll and pitch steps, 20 deg yaw, hovering at 2 m, no noise."""
    for axis, step_deg in ((0, 10.0), (1, 10.0), (2, 20.0)):
        s, g = sitl(vehicle, px4_version="1.15", initial_pos_ned=(0.0, 0.0, -2.0))
        ang = [0.0]

        def each():
            half = 0.5 * ang[0]
            q = [math.cos(half), 0.0, 0.0, 0.0]
            q[1 + axis] = math.sin(half)
            c = math.cos(ang[0]) if axis < 2 else 1.0
            g.send(g.enc.set_attitude_target_encode(0, 1, 1, 7, q, 0, 0, 0, s.hover_throttle / c))

        each()
        assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == ACCEPTED
        assert g.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == ACCEPTED
        g.run(0.5, each)
        ang[0] = math.radians(step_deg)
        trace = []
        for _ in range(int(1.5 / s.dt)):
            each()
            s.step(1)
            R = s.plant.R_fc
            e = (math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0]), math.atan2(R[1, 0], R[0, 0]))[axis]
            trace.append(math.degrees(e))
        y = np.array(trace)
        t90 = np.argmax(y >= 0.9 * step_deg) * s.dt
        assert y.max() < 1.08 * step_deg, (axis, y.max())          # overshoot < 8 %
        assert t90 < (0.35 if axis < 2 else 0.8), (axis, t90)       # 90 % within MC_*_P's first-order time
        assert np.all(np.abs(y[int(1.0 / s.dt):] - step_deg) < 0.05 * step_deg)   # settled after 1 s
        assert not s.plant.crashed


# --- the bridge flying the 1.15 stand-in ------------------------------------------------------------------

def test_bridge_hovers_on_px4_115_in_attitude_rates():
    """Hover bound: the stack's position loop has kp = 4 s^-2, so a horizontal error e needs a
    sustained acceleration error of 4 e -- 2 cm is a 0.08 m/s^2 (0.5 deg) attitude-loop error on
    average. The z error is the take-off overshoot (1 m climb) still decaying under the stack's
    integrator, as on 1.13 (test_px4_loop): < 0.12 m."""
    L = Loop("attitude_rates", SitlConfig(px4_version="1.15"))
    L.run(0.3)
    L.request("offboard")
    L.run(1.5)
    assert L.answers["offboard"].success, L.answers["offboard"].message
    L.request("arm")
    L.run(0.2)
    assert L.answers["arm"].success and L.sitl.armed and L.sitl.nav == NAV_OFFBOARD
    L.run(4.0)
    errs, tilt, yaw = [], [], []

    def each(L):
        e = L.sitl.plant.state.pos_ned - L.target
        errs.append(e)
        R = L.sitl.plant.R
        tilt.append(math.degrees(math.acos(min(1.0, R[2, 2]))))
        yaw.append(math.degrees(math.atan2(R[1, 0], R[0, 0])))

    L.run(2.0, each=each)
    e = np.array(errs)
    assert np.abs(e[:, :2]).max() < 0.02, np.abs(e[:, :2]).max()
    assert np.abs(e[:, 2]).max() < 0.12
    assert max(tilt) < 3.0 and np.abs(yaw).max() < 2.0
    assert "SET_ATTITUDE_TARGET" in [typ for _, typ, _ in L.sent] and not L.sitl.plant.state.crashed
    assert L.core.px4 is not None and L.core.px4.version == (1, 15, 4)      # it asked and was told


def test_px4_115_refuses_actuator_control_target(vehicle):
    s, g = sitl(vehicle, px4_version="1.15")
    g.send(g.enc.set_actuator_control_target_encode(0, 0, 1, 1, [0, 0, 0, 0.5, 0, 0, 0, 0]))
    assert s.counts["ignored_setpoints"] == 1 and s.setpoint is None and not s.offboard_signal()
    assert g.command(mav.MAV_CMD_DO_SET_MODE, 1, 6) == TEMP_REJECTED
    assert g.command(mav.MAV_CMD_DO_SET_SERVO, 9, 1500) == UNSUPPORTED
    # a bridge in actuator_control learns the version and refuses to fly it
    L = Loop("actuator_control", SitlConfig(px4_version="1.15"))
    L.run(0.5)
    assert L.core.fatal and "removed in PX4 v1.14" in L.core.fatal
    assert "SET_ACTUATOR_CONTROL_TARGET" not in [typ for _, typ, _ in L.sent] and L.sitl.nav != NAV_OFFBOARD


# --- the sim node's wall clock -----------------------------------------------------------------------------

@pytest.mark.ros
def test_sim_node_wall_clock_stamps_from_the_system_clock(processes):
    import sys
    import time
    from pathlib import Path

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from morpho_msgs_py.qos import qos_for
    from morpho_sim.mavlink_link import UdpMavlinkLink, free_udp_port

    p_px4, p_companion = free_udp_port(), free_udp_port()
    processes.start([str(Path(sys.executable).parent / "sim"), "--ros-args", "-p", f"listen_port:={p_px4}",
                     "-p", f"remote_port:={p_companion}", "-p", "clock:=wall", "-p", "px4_version:='1.15'",
                     "-p", "mocap_dropout_prob:=0.0"], "sim")
    ctx = Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("test_wall_clock_probe", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    link = UdpMavlinkLink(("127.0.0.1", p_companion), ("127.0.0.1", p_px4), 1, 191)
    try:
        poses, clocks, imus = [], [], []
        node.create_subscription(PoseStamped, "/mocap/pose", poses.append, qos_for("/mocap/pose"))
        node.create_subscription(Clock, "/clock", clocks.append, qos_for("/clock"))
        deadline = time.monotonic() + 20.0
        while len(poses) < 60 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
            imus += [m for m in link.receive() if m.get_type() == "HIGHRES_IMU"]
        assert len(poses) >= 60, "no /mocap/pose"
        now = time.time()
        stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in poses])
        assert np.all(np.abs(stamps - now) < 5.0)                 # wall-clock stamps, not seconds since start
        assert clocks == []                                        # no /clock in wall mode
        assert imus and imus[-1].time_usec < 30e6                 # MAVLink: PX4 boot time
        rate = (len(poses) - 1) / (stamps[-1] - stamps[0])
        assert 80.0 < rate < 160.0                                 # 120 Hz mocap at real time
    finally:
        link.close()
        ex.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=ctx)
