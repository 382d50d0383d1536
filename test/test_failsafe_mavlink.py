"""MAVLink faults between the bridge and PX4, without ROS: a lockstep stack on one clock.

:class:`LockstepStack` wires the stack's pure cores exactly as the nodes do -- mocap ->
MocapEstimator -> PositionLoop -> AttitudeLoop -> BridgeCore -> MAVLink bytes -> Px4Sitl
(the `sim` node's core) -> MAVLink bytes -> BridgeCore -> IMU -> AttitudeLoop -- with the
messages packed and parsed as on the wire and every datagram passed through the fault
injector (``mavlink_loss``, ``mavlink_cut``; 'up' = to the vehicle). Deterministic per
seed, ~3 s of CPU per 10 s flown. The graph-level version (real processes, UDP) is in
test_failsafe_graph.py.
"""
import os

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

from morpho_control.attitude import AttitudeController  # noqa: E402
from morpho_control.estimator import STATUS_PREDICTING, MocapEstimator  # noqa: E402
from morpho_control.loops import AttitudeLoop, PositionLoop, PositionTargets  # noqa: E402
from morpho_control.position import PositionController  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore  # noqa: E402
from morpho_model.geometry import effectiveness_matrix  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_sim.faults import FaultInjector, FaultSchedule, parse_fault_spec  # noqa: E402
from morpho_sim.px4_sitl import NAV_LAND, NAV_OFFBOARD, Px4Sitl, SitlConfig  # noqa: E402
from morpho_sim.sensors import Mocap  # noqa: E402

pytestmark = pytest.mark.slow
V = load_vehicle()
HOVER_ALT_M = 1.0
TAKEOFF_S = 3.0


def _parser():
    p = mavlink2.MAVLink(None)
    p.robust_parsing = True
    return p


class LockstepStack:
    """The flight stack's cores around the simulated PX4, one 4 ms period per :meth:`step`."""

    def __init__(self, specs=(), seed=0, bridge_cfg=None, sitl_cfg=None):
        self.faults = FaultInjector(FaultSchedule([parse_fault_spec(s) for s in specs]), seed=seed,
                                    epoch_s=None)                       # fault clock: from arming
        self.sitl = Px4Sitl(V, sitl_cfg or SitlConfig(), seed=seed, faults=self.faults)
        self.mocap = Mocap(seed=seed + 2, faults=self.faults)
        self.core = BridgeCore(bridge_cfg or BridgeConfig(auto_arm=True), V, t0=0.0)
        self.est = MocapEstimator()
        self.pos = PositionLoop(PositionController(V), 120.0)
        self.att = AttitudeLoop(AttitudeController(V), 250.0, effectiveness_matrix(0.0, V))
        self.up_parser, self.down_parser = _parser(), _parser()
        self.down_enc = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        self.k = 0
        self.t_mission = None            # the trajectory generator's start: armed + OFFBOARD
        self.log = []                    # (t, sitl nav, armed, bridge link state, pos_ned)
        self.bridge_events = []          # (t, text) from the core and its offboard manager
        self.sent_setpoint_ages = []     # (t, age) of every setpoint the bridge forwarded
        self.received = {"up": 0, "down": 0}

    @property
    def t(self) -> float:
        return self.sitl.t

    def _uplink(self, msgs) -> None:
        for m in msgs:
            buf = m.pack(self.core.enc)
            self.core.enc.seq = (self.core.enc.seq + 1) % 256
            if self.faults.drop_packet(self.t, "up"):
                continue
            for msg in self.up_parser.parse_buffer(buf) or []:
                self.received["up"] += 1
                self.sitl.handle(msg)

    def _downlink(self) -> None:
        t = self.t
        for m in self.sitl.drain():
            buf = m.pack(self.down_enc)
            self.down_enc.seq = (self.down_enc.seq + 1) % 256
            if self.faults.drop_packet(t, "down"):
                continue
            for msg in self.down_parser.parse_buffer(buf) or []:
                self.received["down"] += 1
                for kind, payload in self.core.on_mavlink(t, msg):
                    if kind == "imu":                               # the attitude loop, on arrival
                        q, w, a, stamp = payload
                        cmd = self.att.on_imu(stamp, q, w, a)
                        if cmd is not None:
                            self._forward(self.core.on_wrench(t, stamp, cmd.thrust_n, cmd.torque_frd))

    def _forward(self, msgs) -> None:
        """What the bridge forwards on arrival goes up the link."""
        if msgs:
            self.sent_setpoint_ages.append((self.t, self.core.setpoint_age(self.t)))
            self._uplink(msgs)

    def _odometry(self, t: float, e) -> None:
        """One odometry sample through the position loop (on arrival, as the node)."""
        pl = self.sitl.plant
        self.pos.on_armed(self.core.link.vehicle.armed)
        self.att.on_armed(self.core.link.vehicle.armed)
        self.pos.on_setpoint(t, self._target(t, pl.state.pos_ned))
        cmd = self.pos.on_odometry(e.t, e.pos_ned, e.vel_ned, e.quat_xyzw)
        if cmd is None:
            return
        self.att.on_setpoint(e.t, cmd.R_des, cmd.f_des_over_m_ned)
        if self.core.cfg.setpoint_mode != "actuator_control":     # the bridge takes these
            self._forward(self.core.on_attitude_setpoint(t, e.t, cmd.R_des, cmd.f_des_over_m_ned))

    def _target(self, t: float, pos_ned) -> PositionTargets:
        v = self.core.link.vehicle
        if self.t_mission is None and v.armed and v.in_offboard:
            self.t_mission = t
        if self.t_mission is None:
            return PositionTargets(np.array(pos_ned), np.zeros(3), np.zeros(3), 0.0)
        # min-jerk take-off to HOVER_ALT_M in TAKEOFF_S (as the trajectory generator's), then hover
        tau = min(1.0, (t - self.t_mission) / TAKEOFF_S)
        s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
        ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / TAKEOFF_S
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / TAKEOFF_S ** 2
        return PositionTargets(np.array([0.0, 0.0, -HOVER_ALT_M * s]), np.array([0.0, 0.0, -HOVER_ALT_M * ds]),
                               np.array([0.0, 0.0, -HOVER_ALT_M * dds]), 0.0)

    def step(self) -> None:
        t, k, pl = self.t, self.k, self.sitl.plant
        if self.mocap.due(t):
            self.mocap.measure(t, pl.pivot_pos_ned, pl.R_fc)
        for s in self.mocap.poll(t):                                # the estimator, on arrival
            self.est.set_alpha(self.core.fold.alpha_rad)
            ok, _ = self.est.on_pose(s.stamp_s, s.pos_ned, s.quat_xyzw)
            if ok and t - s.stamp_s <= self.est.params.stale_s:
                self._odometry(t, self.est.estimate(s.stamp_s))
        if k % 5 == 0:                                              # 50 Hz: watchdogs
            msgs, alpha, _ = self.core.fold_tick(t)
            self._uplink(msgs)
            self.att.on_fold(alpha)
            e = self.est.estimate(t)
            if e.status == STATUS_PREDICTING:                       # the estimator bridges a dropout
                self._odometry(t, e)
            self._uplink(self.core.tick(t))
        if k % 250 == 0:                                            # 1 Hz: our heartbeat
            self._uplink([self.core.heartbeat()])
        self.bridge_events += [(t, x) for x in self.core.log]
        self.core.log.clear()
        self.bridge_events += list(self.core.offboard.events)
        self.core.offboard.events.clear()
        self.sitl.step(1)
        self._downlink()
        self.log.append((t, self.sitl.nav, self.sitl.armed, self.core.link.state, pl.state.pos_ned.copy()))
        self.k += 1

    def run_until(self, t_end: float) -> "LockstepStack":
        while self.t < t_end:
            self.step()
        return self

    # --- what happened --------------------------------------------------------------------
    def sim_events(self, prefix: str) -> list[float]:
        return [t for t, text in self.sitl.events if text.startswith(prefix)]

    def armed_at(self) -> float:
        return self.faults.epoch_s


def fly(specs, t_end, seed=0, **kw) -> LockstepStack:
    return LockstepStack(specs, seed, **kw).run_until(t_end)


def test_the_lockstep_stack_flies_without_faults():
    s = fly([], 12.0)
    t_arm = s.armed_at()
    assert t_arm is not None and t_arm < 3.0                   # 1 s pre-stream, then OFFBOARD + arm
    pos = np.array([p for t, *_, p in s.log if t > t_arm + 5.0])
    assert np.max(np.abs(pos - [0.0, 0.0, -HOVER_ALT_M])) < 0.05
    assert all(nav == NAV_OFFBOARD for t, nav, *_ in s.log if t > t_arm)
    assert s.core.counts["sent_setpoints"] > 900 and s.core.counts["bad_mavlink"] == 0


def test_packet_loss_is_ridden_out():
    s = fly(["mavlink_loss@4:6,prob=0.3"], 12.0)
    t_arm = s.armed_at()
    assert s.faults.dropped["up"] > 150 and s.faults.dropped["down"] > 800    # 30 % of ~100 / ~500 per s
    # measured: still OFFBOARD, max deviation 0.006 m (seed 0): the 100 Hz stream has margin
    assert all(nav == NAV_OFFBOARD for t, nav, *_ in s.log if t > t_arm)
    assert all(link == "up" for t, _, _, link, _ in s.log if t > t_arm)
    pos = np.array([p for t, *_, p in s.log if t_arm + 4.0 <= t])
    assert np.max(np.abs(pos - [0.0, 0.0, -HOVER_ALT_M])) < 0.05


def touchdown_speeds(s: LockstepStack, after: float) -> list[float]:
    return [float(text.split()[2]) for t, text in s.sitl.events if text.startswith("touchdown") and t > after]


@pytest.mark.parametrize("mode,com_of_loss_t_s", [
    # actuator_control: PX4 holds the last actuator controls (thrust and torque, open loop)
    # until COM_OF_LOSS_T; with 0.5 s measured (seeds 0-5) 17-45 mm of drift, 0.73-0.75 m/s
    ("actuator_control", 0.5),
    # attitude: PX4's own attitude/rate loops hold the last attitude: 4-14 mm, 0.73 m/s
    ("attitude", 1.0),
])
def test_link_cut_px4_lands_the_bridge_reports_and_does_not_re_enter_offboard(mode, com_of_loss_t_s):
    cut_s, cut_len = 5.0, 4.0
    s = fly([f"mavlink_cut@{cut_s}:{cut_len}"], 20.0, sitl_cfg=SitlConfig(com_of_loss_t_s=com_of_loss_t_s),
            bridge_cfg=BridgeConfig(auto_arm=True, setpoint_mode=mode))
    t_cut = s.armed_at() + cut_s
    cfg_sitl, cfg_bridge = s.sitl.cfg, s.core.cfg
    # PX4: OFFBOARD lost after COM_OF_LOSS_T, AUTO.LAND, touchdown, disarm
    (t_fs,) = s.sim_events("Failsafe: no offboard signal")
    assert t_cut + cfg_sitl.com_of_loss_t_s - 0.02 <= t_fs <= t_cut + cfg_sitl.com_of_loss_t_s + 0.03
    hold = np.array([p for t, *_, p in s.log if t_cut <= t <= t_fs])
    assert np.max(np.linalg.norm(hold[:, :2] - hold[0, :2], axis=1)) < 0.1
    (v_td,) = touchdown_speeds(s, t_fs)
    assert v_td < 0.8 and not s.sitl.plant.crashed             # MPC_LAND_SPEED 0.7 m/s
    assert s.sim_events("Disarmed (landed)")
    # the bridge: link lost within link_timeout_s of the last heartbeat it heard (<= 1 s
    # before the cut), reported in its status; found again at the first heartbeat after
    lost = [t for t, text in s.bridge_events if text.startswith("link lost")]
    assert lost and t_cut + cfg_bridge.link_timeout_s - 1.0 <= lost[0] <= t_cut + cfg_bridge.link_timeout_s + 0.05
    assert any(link == "lost" for t, _, _, link, _ in s.log if lost[0] <= t < t_cut + cut_len)
    back = [t for t, text in s.bridge_events if text.endswith(" up") and t > t_cut]
    assert back and back[0] < t_cut + cut_len + 1.1
    # nobody switched PX4 back to OFFBOARD when the link returned
    assert len(s.sim_events("mode OFFBOARD")) == 1
    assert all(nav != NAV_OFFBOARD for t, nav, *_ in s.log if t > t_fs)
    # never a stale setpoint (none older than setpoint_max_age_s); the link was lost while PX4 was
    # armed in OFFBOARD, so after the return no setpoint at all (PX4 v1.14+ would go back to OFFBOARD
    # on a resumed stream) until the operator asks, and the bridge says why
    assert max(age for _, age in s.sent_setpoint_ages) <= cfg_bridge.setpoint_max_age_s
    assert not any(t > back[0] for t, _ in s.sent_setpoint_ages)
    assert "armed in OFFBOARD" in (s.core.offboard.failsafe or "")
    assert s.core.status(s.t)[0] == "error"


def test_uplink_cut_px4_lands_bridge_sees_it_and_stays_out_of_offboard():
    # COM_OF_LOSS_T 0.5 s: with v1.13's actuator_control PX4 holds the last thrust and torque open
    # loop until it (PX4's default 1 s tilts the vehicle away: the xfail below; seed 0 crashes)
    s = fly(["mavlink_cut@5:2,direction=up"], 16.0, sitl_cfg=SitlConfig(com_of_loss_t_s=0.5))
    t_cut = s.armed_at() + 5.0
    (t_fs,) = s.sim_events("Failsafe: no offboard signal")
    assert t_fs == pytest.approx(t_cut + 0.5, abs=0.03)
    # the telemetry kept flowing: the link never looked lost, the bridge saw the mode change
    assert all(link == "up" for t, _, _, link, _ in s.log if t > s.armed_at())
    assert not s.core.offboard.offboard_believed and s.core.link.vehicle.main_mode != 6
    assert len(s.sim_events("mode OFFBOARD")) == 1
    assert all(nav == NAV_LAND for t, nav, *_ in s.log if t > t_fs + 0.01)
    assert s.sim_events("Disarmed (landed)") and not s.sitl.plant.crashed
    # PX4 left OFFBOARD unasked: the bridge holds its stream off until the operator asks
    assert "without the bridge asking" in (s.core.offboard.failsafe or "")
    assert not any(t > t_fs + 1.1 for t, _ in s.sent_setpoint_ages)


@pytest.mark.xfail(strict=True, reason=(
    "PX4 (v1.13, as simulated) keeps the last SET_ACTUATOR_CONTROL_TARGET thrust and torque, open "
    "loop, until COM_OF_LOSS_T; with PX4's default 1.0 s a link cut tilts the vehicle away before "
    "AUTO.LAND: 0.25-0.60 m of drift, touchdown 0.82-1.33 m/s, 3 of seeds 0-5 crash. Not a node "
    "bug: configure COM_OF_LOSS_T <= 0.5 s (sim: com_of_loss_t_s) with actuator_control, or fly "
    "attitude / attitude_rates (both tested above)"))
def test_link_cut_with_px4_default_loss_timeout_in_actuator_control_lands_softly():
    for seed in (3, 4):
        s = fly(["mavlink_cut@5:4"], 14.0, seed=seed)
        assert s.sitl.cfg.com_of_loss_t_s == 1.0 and s.core.cfg.setpoint_mode == "actuator_control"
        assert not s.sitl.plant.crashed, s.sitl.plant.crash_reason
