"""The bridge core flying the simulated PX4 through MAVLink bytes, in lockstep (no sockets, no ROS).

The cascade above the bridge is the stack's own (morpho_control position and attitude
controllers); it sees the IMU the bridge decodes from PX4's telemetry and the true position
(standing in for mocap + estimator). Fast and deterministic: a full flight takes ~1 s.
"""
import math
import os

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav  # noqa: E402

from morpho_control.attitude import AttitudeController  # noqa: E402
from morpho_model.frames import quat_xyzw_to_R  # noqa: E402
from morpho_control.position import PositionController  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_sim.px4_sitl import NAV_LAND, NAV_OFFBOARD, Px4Sitl, SitlConfig  # noqa: E402


class Loop:
    def __init__(self, mode, sitl_cfg=None, seed=0, **bridge):
        self.v = load_vehicle()
        self.sitl = Px4Sitl(self.v, sitl_cfg or SitlConfig(), seed=seed)
        self.core = BridgeCore(BridgeConfig(setpoint_mode=mode, **bridge), self.v, 0.0)
        self.to_px4 = mav.MAVLink(None)
        self.to_px4.robust_parsing = True
        self.to_bridge = mav.MAVLink(None)
        self.to_bridge.robust_parsing = True
        self.mode = mode
        self.t = 0.0
        self.imu = None
        self.downlink = True
        self.pos = PositionController(self.v)
        self.att = AttitudeController(self.v)
        self.target = np.array([0.0, 0.0, -1.0])
        self.sent = []
        self.answers = {}

    def _deliver_to_px4(self, msgs):
        for m in msgs:
            self.sent.append((self.t, m.get_type(), getattr(m, "command", None)))
            for r in self.to_px4.parse_buffer(m.pack(self.core.enc)) or []:
                self.sitl.handle(r)

    def _deliver_to_bridge(self):
        for m in self.sitl.drain():
            if not self.downlink:
                continue
            for r in self.to_bridge.parse_buffer(m.pack(self.sitl.enc)) or []:
                for kind, payload in self.core.on_mavlink(self.t, r):
                    if kind == "imu":
                        self.imu = (self.t, payload)

    def request(self, kind):
        self.core.request(kind, self.t, on_done=lambda r: self.answers.__setitem__(kind, r))

    def run(self, seconds, fly=True, each=None):
        for k in range(int(round(seconds / self.sitl.dt))):      # 250 Hz
            self.sitl.step(1)
            self.t = self.sitl.t
            self._deliver_to_bridge()
            if fly and self.imu is not None and self.t - self.imu[0] < 0.05:
                self._controller()
            if k % 2 == 0:                                          # bridge at 125 Hz
                self._deliver_to_px4(self.core.tick(self.t))
            if k % 5 == 0:
                self._deliver_to_px4(self.core.fold_tick(self.t)[0])
            if k % 250 == 0:
                self._deliver_to_px4([self.core.heartbeat()])
            if each is not None:
                each(self)

    def _controller(self):
        s = self.sitl.plant.state
        q, w, _, _ = self.imu[1]
        out = self.pos.update(self.sitl.dt, s.pos_ned, s.vel_ned, self.target, np.zeros(3), np.zeros(3), 0.0)
        if self.mode == "actuator_control":
            a = self.att.update(self.sitl.dt, quat_xyzw_to_R(q), w, self.core.fold.alpha_rad, out.R_des,
                                out.f_des_ned)
            out_msgs = self.core.on_wrench(self.t, self.t, a.thrust_n, a.torque_frd)
        else:
            out_msgs = self.core.on_attitude_setpoint(self.t, self.t, out.R_des, out.f_des_ned / self.v.mass_kg)
        self._deliver_to_px4(out_msgs or [])             # forwarded on arrival

    def error(self):
        return float(np.linalg.norm(self.sitl.plant.state.pos_ned - self.target))


def take_off(L):
    L.run(0.3)
    L.request("offboard")
    L.run(1.5)
    assert L.answers["offboard"].success, L.answers["offboard"].message
    L.request("arm")
    L.run(0.2)
    assert L.answers["arm"].success, L.answers["arm"].message
    assert L.sitl.nav == NAV_OFFBOARD and L.sitl.armed


@pytest.mark.parametrize("mode", ["actuator_control", "attitude", "attitude_rates"])
def test_each_setpoint_mode_takes_off_hovers_folds_and_lands(mode):
    L = Loop(mode)
    take_off(L)
    L.run(4.0)
    errs = []
    L.run(2.0, each=lambda L: errs.append(L.error()))
    assert max(errs) < 0.12, f"hover error {max(errs):.3f} m"        # (7 cm: take-off overshoot decaying)
    # fold to pi/2 while hovering: PX4 keeps mixing with the alpha = 0 geometry
    L.core.on_fold_setpoint(L.t, math.pi / 2)
    errs = []
    L.run(4.0, each=lambda L: errs.append(L.error()))
    st = L.sitl.plant.state
    assert st.alpha_rad == pytest.approx(math.pi / 2, abs=2e-3)
    assert L.core.fold.alpha_rad == pytest.approx(st.alpha_rad, abs=2e-3)    # estimate = servo model
    assert max(errs) < 0.15, f"error while folding {max(errs):.3f} m"
    # the alpha/2 yaw is handled on every edge: the *body* keeps the commanded heading 0,
    # while PX4 (FC on the lower arm) sees itself yawed by alpha/2
    R = L.sitl.plant.R
    assert abs(math.atan2(R[1, 0], R[0, 0])) < math.radians(2.0)
    R_fc = L.sitl.plant.R_fc
    assert math.atan2(R_fc[1, 0], R_fc[0, 0]) == pytest.approx(math.pi / 4, abs=math.radians(2.0))
    assert not st.crashed and L.sitl.nav == NAV_OFFBOARD
    # operator lands: PX4 descends at MPC_LAND_SPEED and disarms after touchdown
    L.request("land")
    L.run(5.0)
    assert L.answers["land"].success and L.sitl.nav == NAV_LAND
    assert L.sitl.plant.state.on_ground and not L.sitl.plant.state.crashed and not L.sitl.armed
    # the bridge streamed at a steady rate without gaps in OFFBOARD
    sp = [t for t, typ, _ in L.sent if typ in ("SET_ACTUATOR_CONTROL_TARGET", "SET_ATTITUDE_TARGET")]
    assert np.max(np.diff(sp)) < 0.02


def test_downlink_loss_stops_the_stream_and_px4_lands():
    L = Loop("actuator_control", link_timeout_s=1.5)
    take_off(L)
    L.run(3.0)
    L.downlink = False                        # the bridge hears nothing more
    t_cut = L.t
    L.run(6.0)
    assert L.core.link.state == "lost"
    sp = [t for t, typ, _ in L.sent if typ == "SET_ACTUATOR_CONTROL_TARGET"]
    assert max(sp) - t_cut < 0.2              # IMU stale -> controller stops -> no stale setpoint
    assert L.sitl.nav == NAV_LAND and L.sitl.plant.state.on_ground and not L.sitl.armed
    assert not L.sitl.plant.state.crashed
    # link back: no OFFBOARD or arming by the bridge itself
    L.downlink = True
    t_back = L.t
    L.run(4.0)
    assert L.core.link.up
    later = [c for t, typ, c in L.sent if t > t_back and typ == "COMMAND_LONG"]
    assert 176 not in later and 400 not in later
    assert L.sitl.nav == NAV_LAND and not L.sitl.armed


def test_actuator_control_is_refused_by_px4_114():
    # the bridge reads AUTOPILOT_VERSION at link-up and refuses the mode itself: nothing
    # of it reaches PX4 (which would ignore SET_ACTUATOR_CONTROL_TARGET and refuse OFFBOARD)
    L = Loop("actuator_control", SitlConfig(px4_version="1.14"), command_retries=1, ack_timeout_s=0.2)
    L.run(0.5)
    assert L.core.fatal and "SET_ACTUATOR_CONTROL_TARGET was removed in PX4 v1.14" in L.core.fatal
    L.request("offboard")
    L.run(2.5)
    r = L.answers["offboard"]
    assert not r.success
    assert not [typ for _, typ, _ in L.sent if typ == "SET_ACTUATOR_CONTROL_TARGET"]
    assert L.sitl.nav != NAV_OFFBOARD
