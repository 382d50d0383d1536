"""Failsafes against the strict simulated PX4 (``SitlConfig(strict=True)``, docs/strict-px4.md),
ROS-free, in the lockstep stack of test_failsafe_mavlink.py (its :class:`LockstepStack`, extended
here by the vision ODOMETRY the bridge forwards to EKF2, a take-off to any height and a dead
companion).

Cases (issue 25, item 4): (a) mocap lost for good in a hover at 1, 4 and 8 m; (b) the companion
killed (setpoints, odometry and heartbeats all stop); (c) the MAVLink link cut both ways for
good. PX4 v1.15, the bridge in ``rates_scheduled`` (the mode the project flies on v1.15).
``actuator_control`` on v1.13 is not a case here: the strict stand-in follows v1.14+'s commander
and refuses ``px4_version`` 1.13 (SitlConfig), and v1.14+ ignore SET_ACTUATOR_CONTROL_TARGET.

What is expected comes from PX4's source (PX4-Autopilot, ``src/modules/commander``):

* without vision EKF2 has no horizontal position; ``mode_requirements.cpp``: AUTO.LAND needs a
  (relaxed) local position, AUTO.LOITER and AUTO.RTL a global one, DESCEND only an attitude,
  ALTCTL an attitude and a local altitude (the barometer);
* ``failsafe.cpp`` ``checkModeFallback`` (v1.15): offboard loss -> ``COM_OBL_RC_ACT``
  (4 Land: the stand-in's and the bench set-up's value; 0 Position: PX4's default); Position
  that cannot run -> Altitude (``COM_POSCTL_NAVL`` 0); an intended mode that cannot run ->
  RTL; ``framework.cpp`` ``getSelectedAction``: RTL -> Land -> Descend, the first that can run;
* so with ``COM_OBL_RC_ACT`` 4 PX4 ends in DESCEND (level, ``MPC_LAND_SPEED`` on the
  barometer's vertical speed, no horizontal control, ``FlightTaskDescend.cpp``); with 0 and no RC
  it ends in ALTCTL with centred sticks: it holds the barometric height and never lands.

``python test/test_failsafe_strict.py`` prints the table of docs/failure-modes.md
("Failsafes against the strict simulated PX4").
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

# --import-mode=importlib (pytest.ini) keeps test/ off sys.path; the lockstep harness is reused
sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_failsafe_mavlink import LockstepStack  # noqa: E402

from morpho_control.estimator import STATUS_PREDICTING  # noqa: E402
from morpho_control.loops import PositionTargets  # noqa: E402
from morpho_mavlink_bridge.core import BridgeConfig  # noqa: E402
from morpho_sim.px4_sitl import NAV_OFFBOARD, SitlConfig  # noqa: E402

MPC_LAND_SPEED = 0.7           # PX4's default landing speed [m/s] (the stand-in's land_speed_mps)
SOFT_MPS = 1.0                 # the simulated landing gear's limit (Plant crash_speed_mps): above is a crash
SETTLE_S = 4.0                 # hover after the take-off before the fault

#: PX4 parameters of the bench set-up (docs/first-flight.md, runner.strict_bench_params):
#: vision height, no magnetometer, EV delay = the mocap latency (10 ms), COM_OBL_RC_ACT Land
BENCH = {"EKF2_HGT_REF": 3, "EKF2_MAG_TYPE": 5, "EKF2_EV_DELAY": 10.0, "COM_OBL_RC_ACT": 4}
#: ... with PX4's default offboard-loss action (0: Position) instead
PX4_DEFAULT_OBL = dict(BENCH, COM_OBL_RC_ACT=0)
#: ... with COM_POSCTL_NAVL 1: Position without a position -> Land -> Descend
POSCTL_NAVL_1 = dict(BENCH, COM_OBL_RC_ACT=0, COM_POSCTL_NAVL=1)
PARAM_SETS = {"bench": BENCH, "obl0": PX4_DEFAULT_OBL, "navl1": POSCTL_NAVL_1}


def takeoff_s(alt_m: float) -> float:
    return max(3.0, alt_m)            # min-jerk: peak climb 1.875 alt / T <= 1.9 m/s


class StrictStack(LockstepStack):
    """:class:`LockstepStack` against the strict PX4: the bridge forwards the estimator's odometry
    (measured and predicted, as the state_estimator node publishes it) as vision ODOMETRY at
    ``odometry_rate_hz``; the take-off goes to ``alt_m``; ``kill_at_s`` after arming the companion
    dies (nothing more leaves it)."""

    def __init__(self, specs=(), seed=0, alt_m=1.0, params=BENCH, mode="rates_scheduled", kill_at_s=None,
                 com_of_loss_t_s=1.0):
        # the bridge's setpoint_timeout_s stays below COM_OF_LOSS_T (docs/first-flight.md)
        bridge = BridgeConfig(auto_arm=True, setpoint_mode=mode, setpoint_timeout_s=min(0.5, 0.6 * com_of_loss_t_s))
        super().__init__(specs, seed, bridge_cfg=bridge,
                         sitl_cfg=SitlConfig(strict=True, px4_version="1.15", com_of_loss_t_s=com_of_loss_t_s))
        px4 = self.sitl
        for name, value in params.items():
            px4.params.set(name, value)
        px4.ekf.p.hgt_ref = int(params.get("EKF2_HGT_REF", 1))   # read at boot: as after a reboot
        self.alt_m = float(alt_m)
        self.takeoff_s = takeoff_s(alt_m)
        self.kill_at_s = kill_at_s
        self.dead = False

    def _odometry(self, t, e) -> None:
        self.core.on_odometry(t, e.t, e.pos_ned, e.quat_xyzw, e.vel_ned, e.omega_frd)
        super()._odometry(t, e)

    def _target(self, t, pos_ned) -> PositionTargets:
        v = self.core.link.vehicle
        if self.t_mission is None and v.armed and v.in_offboard:
            self.t_mission = t
        if self.t_mission is None:
            return PositionTargets(np.array(pos_ned), np.zeros(3), np.zeros(3), 0.0)
        T, h = self.takeoff_s, self.alt_m
        tau = min(1.0, (t - self.t_mission) / T)
        s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
        ds = 30.0 * tau ** 2 * (1.0 - tau) ** 2 / T
        dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau) / T ** 2
        return PositionTargets(np.array([0.0, 0.0, -h * s]), np.array([0.0, 0.0, -h * ds]),
                               np.array([0.0, 0.0, -h * dds]), 0.0)

    def _uplink(self, msgs) -> None:
        if not self.dead:
            super()._uplink(msgs)

    def step(self) -> None:
        t_arm = self.armed_at()
        if self.kill_at_s is not None and t_arm is not None and self.t >= t_arm + self.kill_at_s:
            self.dead = True
        if self.dead:                    # the companion is gone: PX4 flies alone
            pl = self.sitl.plant
            self.sitl.step(1)
            self.sitl.drain()
            self.log.append((self.t, self.sitl.nav, self.sitl.armed, "dead", pl.state.pos_ned.copy()))
            self.k += 1
            return
        if self.k % 5 == 0:              # the bridge's odometry timer (odometry_rate_hz 50)
            self._uplink(self.core.odometry_tick(self.t))
        super().step()


@dataclass
class Outcome:
    case: str
    alt_m: float
    seed: int
    t_fault: float
    modes: list = field(default_factory=list)        # (s after the fault, PX4 mode)
    touchdown_mps: float | None = None
    t_touchdown_s: float | None = None               # after the fault
    drift_m: float = math.nan                        # horizontal, fault -> touchdown (or the end)
    z_end_m: float = math.nan                        # height at the end (m, up)
    descent_mps: float = math.nan                    # mean descent rate in the final mode
    disarmed: bool = False
    crashed: bool = False
    lpos_invalid_s: float | None = None              # EKF2's position invalid for commander, after the fault
    bridge_land: str = ""                            # what became of the bridge's NAV_LAND
    events: list = field(default_factory=list)

    def mode_path(self) -> str:
        return " -> ".join(m for _, m in self.modes)

    def summary(self) -> str:
        td = (f"touchdown {self.touchdown_mps:.2f} m/s at +{self.t_touchdown_s:.1f} s"
              if self.touchdown_mps is not None else f"no touchdown, z {self.z_end_m:.2f} m")
        return (f"{self.mode_path()}; {td}; descent {self.descent_mps:.2f} m/s; drift {self.drift_m:.2f} m; disarmed {self.disarmed}; "
                f"crashed {self.crashed}; lpos invalid +{self.lpos_invalid_s}; bridge LAND: {self.bridge_land}")


def run_case(case: str, alt_m: float, seed: int = 0, params=BENCH, after_s: float | None = None,
             mode: str = "rates_scheduled", com_of_loss_t_s: float = 1.0) -> Outcome:
    """Fly one case: take off to ``alt_m``, hover SETTLE_S, then the fault for good."""
    t_fault_rel = takeoff_s(alt_m) + SETTLE_S + 1.5        # after arming (the mission starts ~1 s later)
    specs, kill = [], None
    if case == "mocap_lost":
        specs = [f"mocap_dropout@{t_fault_rel}:1000"]
    elif case == "link_cut":
        specs = [f"mavlink_cut@{t_fault_rel}:1000"]
    elif case == "companion_killed":
        kill = t_fault_rel
    else:
        raise ValueError(case)
    s = StrictStack(specs, seed, alt_m=alt_m, params=params, mode=mode, kill_at_s=kill,
                    com_of_loss_t_s=com_of_loss_t_s)
    after_s = after_s if after_s is not None else 4.0 + 1.5 * alt_m / MPC_LAND_SPEED   # + COM_DISARM_LAND
    # arm (~2 s: pre-stream + vision) then fly to the fault and after_s past it
    s.run_until(3.0)
    assert s.armed_at() is not None, "did not arm: " + "; ".join(e for _, e in s.sitl.events[-5:])
    t_fault = s.armed_at() + t_fault_rel
    s.run_until(t_fault)
    p0 = s.sitl.plant.state.pos_ned.copy()
    assert abs(-p0[2] - alt_m) < 0.1, f"not hovering at {alt_m} m before the fault: z = {-p0[2]:.2f}"
    lpos_invalid = None
    while s.t < t_fault + after_s:
        s.step()
        if lpos_invalid is None and s.sitl.flags.local_position_invalid:
            lpos_invalid = round(s.t - t_fault, 3)
    o = Outcome(case, alt_m, seed, t_fault, lpos_invalid_s=lpos_invalid)
    o.events = [(round(t - t_fault, 3), e) for t, e in s.sitl.events if t >= t_fault]
    t_disarm = next((t for t, e in o.events if e.startswith("Disarmed")), math.inf)
    o.modes = [(t, e[5:]) for t, e in o.events if e.startswith("mode ") and t < t_disarm]   # while armed
    td = [(t, e) for t, e in o.events if e.startswith("touchdown")]
    end = s.sitl.plant.state.pos_ned
    if td:
        o.t_touchdown_s, o.touchdown_mps = td[0][0], float(td[0][1].split()[2])
        t_abs = t_fault + o.t_touchdown_s
        end = next(p for t, *_, p in s.log if t >= t_abs - 1e-9)
    o.drift_m = float(np.hypot(*(end[:2] - p0[:2])))
    if o.modes and o.touchdown_mps is not None:       # the mean descent rate in the last mode
        ta, tb = t_fault + o.modes[-1][0] + 1.0, t_fault + o.t_touchdown_s - 0.2
        seg = [(t, p[2]) for t, *_, p in s.log if ta <= t <= tb]
        if len(seg) > 10:
            o.descent_mps = float((seg[-1][1] - seg[0][1]) / (seg[-1][0] - seg[0][0]))
    o.z_end_m = -float(s.sitl.plant.state.pos_ned[2])
    o.disarmed = not s.sitl.armed
    o.crashed = s.sitl.plant.crashed
    lands = [(round(t - t_fault, 3), x) for t, x in s.bridge_events if "LAND" in x and t >= t_fault]
    refused = [(t, e) for t, e in o.events if "not available" in e]
    o.bridge_land = "; ".join(f"+{t:.2f} s {x}" for t, x in lands[:2]) + (
        f"; PX4 +{refused[0][0]:.2f} s '{refused[0][1]}'" if refused else "")
    return o


# --- the expectations, from PX4's rules ---------------------------------------------------------------

def descend_problems(o: Outcome) -> list[str]:
    """COM_OBL_RC_ACT 4 without a position: PX4 must end in DESCEND (the first of Land's fallback
    chain that needs no position) and land, at MPC_LAND_SPEED (FlightTaskDescend on the
    barometer's vertical speed), below the landing gear's limit, and disarm."""
    problems = []
    if not o.modes or o.modes[-1][1] != "DESCEND":
        problems.append(f"modes {o.mode_path()!r} do not end in DESCEND")
    if any(m in ("AUTO.LOITER", "AUTO.RTL", "POSCTL") for _, m in o.modes):
        problems.append(f"a mode needing a position ran without one: {o.mode_path()}")
    if o.crashed:
        problems.append("crashed")
    if o.touchdown_mps is None:
        problems.append(f"never touched down (z {o.z_end_m:.2f} m)")
    elif o.touchdown_mps > SOFT_MPS:
        problems.append(f"touchdown {o.touchdown_mps:.2f} m/s > {SOFT_MPS}")
    if not abs(o.descent_mps - MPC_LAND_SPEED) <= 0.2 * MPC_LAND_SPEED:
        problems.append(f"descent {o.descent_mps:.2f} m/s is not MPC_LAND_SPEED {MPC_LAND_SPEED} (+-20 %)")
    if not o.disarmed:
        problems.append("not disarmed after landing")
    return problems


def switch_problems(o: Outcome) -> list[str]:
    """When PX4 switched: at COM_OF_LOSS_T (1 s) after the last setpoint, no COM_FAIL_ACT_T hold
    (failsafe.cpp registers the mode fallback cannotBeDeferred). After a mocap loss the last
    setpoint leaves up to stale_s (0.25 s, the estimator's predictions) + setpoint_max_age_s
    (0.1 s) after the last mocap sample; after a kill or a cut, at once (one 4 ms period)."""
    if not o.modes:
        return ["no mode change"]
    t_switch = o.modes[0][0]
    lo, hi = (1.0, 1.0 + 0.25 + 0.1) if o.case == "mocap_lost" else (1.0 - 0.02, 1.0 + 0.01)
    return [] if lo <= t_switch <= hi else [f"switched at +{t_switch:.3f} s, not in [{lo}, {hi:.2f}] s"]


@pytest.mark.parametrize("case", ["mocap_lost", "companion_killed", "link_cut"])
def test_from_1_m_px4_descends_without_a_position_and_lands_softly(case):
    o = run_case(case, 1.0, seed=0)
    print(o.summary())
    assert descend_problems(o) + switch_problems(o) == []
    # EKF2 loses the position 2 x EV_MAX_INTERVAL (0.4 s) after the last ODOMETRY; after a
    # mocap loss the estimator's predictions keep the ODOMETRY going for up to stale_s (0.25 s)
    limit = 0.4 + 0.05 + (0.25 if case == "mocap_lost" else 0.0)
    assert o.lpos_invalid_s is not None and o.lpos_invalid_s <= limit
    if case == "mocap_lost":
        # the bridge's NAV_LAND (setpoint_timeout_s 0.5 s after the last setpoint) comes after
        # EKF2 lost the position: AUTO.LAND needs a local position (mode_requirements.cpp)
        assert "LAND" in o.bridge_land and "Switching to AUTO.LAND is currently not available" in o.bridge_land
        assert "AUTO.LAND" not in [m for _, m in o.modes]


@pytest.mark.slow
@pytest.mark.parametrize("alt_m", [4.0, 8.0])
@pytest.mark.parametrize("case", ["mocap_lost", "companion_killed", "link_cut"])
@pytest.mark.parametrize("seed", [0, 1])
def test_px4_descends_without_a_position_from_any_height(case, alt_m, seed):
    o = run_case(case, alt_m, seed=seed)
    print(o.summary())
    assert descend_problems(o) + switch_problems(o) == []


def test_px4_default_offboard_loss_without_rc_hovers_in_altitude_mode_and_never_lands():
    """COM_OBL_RC_ACT 0 (PX4's default), no RC: Position cannot run without a position ->
    Altitude (COM_POSCTL_NAVL 0; modeCanRun ignores manual control, and RC lost since arming
    raises no RC-loss failsafe); centred sticks hold the barometric height; no landing."""
    o = run_case("companion_killed", 1.0, seed=0, params=PX4_DEFAULT_OBL, after_s=5.0)
    print(o.summary())
    assert [m for _, m in o.modes] == ["ALTCTL"], o.mode_path()
    assert o.touchdown_mps is None and not o.disarmed and abs(o.z_end_m - 1.0) < 0.5


@pytest.mark.slow
def test_com_posctl_navl_1_turns_the_position_fallback_into_a_descent():
    """COM_OBL_RC_ACT 0 with COM_POSCTL_NAVL 1: Position -> Land -> (no position) Descend."""
    o = run_case("companion_killed", 1.0, seed=0, params=POSCTL_NAVL_1)
    print(o.summary())
    assert descend_problems(o) + switch_problems(o) == []


def test_a_link_that_returns_after_the_failsafe_does_not_put_px4_back_in_offboard():
    s = StrictStack(["mavlink_cut@8.5:4"], 0, alt_m=1.0)
    s.run_until(3.0)
    t_cut = s.armed_at() + 8.5
    s.run_until(t_cut + 6.0)
    modes = [e for t, e in s.sitl.events if t > t_cut and e.startswith("mode ")]
    assert modes[0] == "mode DESCEND"
    # Armed in OFFBOARD again after the failsafe would be the stack flying again (PX4 v1.14+ clears
    # the offboard-loss fallback when the stream resumes). PX4 itself shows OFFBOARD again at the
    # landing disarm, disarmed (UserModeIntention::onDisarm restores the intended mode): harmless.
    rearmed = [t - t_cut for t, nav, armed, *_ in s.log if t > t_cut + 1.0 and nav == NAV_OFFBOARD and armed]
    assert rearmed == [], f"PX4 armed in OFFBOARD again {rearmed[0]:.2f} s after the cut; modes {modes}"
    assert s.sitl.plant.on_ground
    assert not s.sitl.armed
    assert s.core.offboard.failsafe is not None    # the bridge still holds the stream off, and says so


if __name__ == "__main__":            # the table of docs/failure-modes.md
    for case in ("mocap_lost", "companion_killed", "link_cut"):
        for alt in (1.0, 4.0, 8.0):
            for seed in (0, 1, 2):
                print(case, alt, seed, run_case(case, alt, seed).summary(), flush=True)
    for alt in (1.0, 4.0, 8.0):       # PX4's default COM_OBL_RC_ACT 0: Altitude mode, 20 s
        print("companion_killed COM_OBL_RC_ACT 0", alt, 0,
              run_case("companion_killed", alt, 0, PX4_DEFAULT_OBL, 20.0).summary(), flush=True)
    print("companion_killed COM_POSCTL_NAVL 1", 1.0, 0, run_case("companion_killed", 1.0, 0, POSCTL_NAVL_1).summary())
    print("companion_killed attitude", 8.0, 1, run_case("companion_killed", 8.0, 1, mode="attitude").summary())
    print("companion_killed COM_OF_LOSS_T 0.5", 8.0, 1,
          run_case("companion_killed", 8.0, 1, com_of_loss_t_s=0.5).summary())
