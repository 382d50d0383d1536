"""The trajectory generator's mission logic, without ROS: what to command at each tick.

States (:data:`STATES`):

* ``running``: the trajectory, at its own time (:class:`morpho_trajectory.takeoff.MissionClock`);
* ``frozen``: odometry stale (older than ``odometry_timeout_s``): the setpoint goes back to
  the point the trajectory had reached when the last odometry arrived, at rest; the trajectory does not advance (the attitude loop flies its safe
  descent meanwhile). Odometry back within ``max_outage_s``: ``returning``; later: ``landing``;
* ``returning``: a minimum-jerk straight line from where the vehicle is to the frozen point
  (at most ``return_speed_mps``), then ``resuming``; a return line that would come closer to a
  wall than the footprint allows (``clearance``) is not flown: ``landing``;
* ``resuming``: the trajectory's clock rate ramps 0 -> 1 over ``resume_s`` (time scaling: the
  same path, its velocity times the rate), then ``running``;
* ``fold_fault``: the observed fold angle has disagreed with the command (as the servo can
  follow it: moved towards the command at most at ``fold_rate_rad_s``, from the first
  observation) by more than ``fold_fault_threshold_rad`` for ``fold_fault_time_s``: no further folding (the fold
  setpoint stays at the observed angle), hold the point reached for ``fold_hold_s``, then
  ``landing``;
* ``landing``: straight down from where the vehicle is at ``land_speed_mps`` to below the
  ground (the position loop then gives minimum thrust, for PX4's land detector to disarm);
* ``complete``: the final point held.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from morpho_msgs_py.param_spec import ParamSpec

from .table import Setpoint
from .takeoff import MissionClock

RUNNING, FROZEN, RETURNING, RESUMING, FOLD_FAULT, LANDING, COMPLETE = (
    "running", "frozen", "returning", "resuming", "fold_fault", "landing", "complete")
STATES = (RUNNING, FROZEN, RETURNING, RESUMING, FOLD_FAULT, LANDING, COMPLETE)
#: diagnostics level of each state
LEVELS = {RUNNING: "ok", COMPLETE: "ok", RESUMING: "warn", RETURNING: "warn", FROZEN: "warn",
          FOLD_FAULT: "error", LANDING: "error"}


@dataclass(frozen=True)
class SupervisorParams:
    odometry_timeout_s: float = 0.3
    max_outage_s: float = 3.0
    return_speed_mps: float = 0.3
    resume_s: float = 1.5
    land_speed_mps: float = 0.5
    ground_below_m: float = 0.2         # the landing setpoint ends this far below the ground
    fold_fault_threshold_rad: float = 0.2
    fold_fault_time_s: float = 0.5
    fold_hold_s: float = 2.0
    fold_timeout_s: float = 0.5         # an observation older than this is not compared
    fold_rate_rad_s: float = math.inf   # the servo's fastest fold (the node: the vehicle's)


_D = SupervisorParams()

#: the trajectory node's parameters of the supervisor (declared by the node, read by the replay)
SUPERVISOR_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("odometry_timeout_s", _D.odometry_timeout_s, "odometry older than this freezes the trajectory [s]",
              0.01, 5.0),
    ParamSpec("max_outage_s", _D.max_outage_s, "odometry back after a longer outage: land instead of returning to "
              "the frozen point [s]", 0.0, 60.0),
    ParamSpec("return_speed_mps", _D.return_speed_mps, "peak speed of the return to the frozen point [m/s]",
              0.05, 2.0),
    ParamSpec("resume_s", _D.resume_s, "the mission's clock ramps back to full rate over this long [s]", 0.1, 10.0),
    ParamSpec("land_speed_mps", _D.land_speed_mps, "descent speed of a mission-level landing (PX4's "
              "MPC_LAND_SPEED is 0.7) [m/s]", 0.1, 1.5),
    ParamSpec("fold_fault_threshold_rad", _D.fold_fault_threshold_rad, "observed fold this far from the command is "
              "a disagreement [rad]", 0.02, 1.6),
    ParamSpec("fold_fault_time_s", _D.fold_fault_time_s, "a disagreement this long is a fold fault: no further "
              "folding, hold, land [s]", 0.05, 10.0),
    ParamSpec("fold_hold_s", _D.fold_hold_s, "hold after a fold fault before landing [s]", 0.0, 60.0),
)


def supervisor_params(values: dict) -> SupervisorParams:
    return SupervisorParams(**{s.name: values[s.name] for s in SUPERVISOR_SPECS})


#: what the supervisor commands per tick: the node's setpoint (the trajectory table's sample type)
Command = Setpoint


_Z3 = np.zeros(3)


def min_jerk(x: float) -> tuple[float, float, float]:
    """s, ds/dx, d2s/dx2 of 10 x^3 - 15 x^4 + 6 x^5 on [0, 1] (peak ds/dx 1.875)."""
    x = min(max(x, 0.0), 1.0)
    return (x ** 3 * (10 - 15 * x + 6 * x * x), 30 * x * x * (1 - x) ** 2, 60 * x * (1 - x) * (1 - 2 * x))


class MissionSupervisor:
    """One tick per setpoint period: ``step(now) -> Command`` (module docstring).

    ``table.at(t)`` samples the trajectory (pos_ned, vel_ned, acc_ned, yaw_rad,
    yaw_rate_rad_s, alpha_rad, alpha_rate_rad_s); ``ground_z_ned`` is the ground's height
    (the take-off point's z); ``clearance(pos_ned_array, yaw, alpha) -> min clearance [m]``
    checks a return line against the world (None: no world).
    """

    def __init__(self, table, duration_s: float, clock: MissionClock, now: float, ground_z_ned: float,
                 params: SupervisorParams = SupervisorParams(), clearance=None):
        self.table, self.duration_s, self.clock, self.p = table, float(duration_s), clock, params
        self.ground_z = float(ground_z_ned)
        self.clearance = clearance
        self.state = RUNNING
        self.reason = "running"
        self.events: list[str] = []
        self.odom: tuple[float, np.ndarray] | None = None
        self.fold_obs: tuple[float, float] | None = None
        self._fold_bad_since: float | None = None
        self.alpha_cmd: float | None = None
        self.alpha_ref: float | None = None   # the command as the servo can follow it
        self._since = now                  # the current state began
        self._t_last = now
        self._hold: Command | None = None   # frozen / fold-fault point
        self._outage_from: float | None = None
        self._path = None                   # (p0, p1, T) of the return line / (p0, z_end) of the landing
        self._rate = 1.0
        self._t_fresh = 0.0                 # trajectory time when odometry was last fresh
        clock.start(now)

    # -- inputs ----------------------------------------------------------------------------------
    def on_odometry(self, t: float, pos_ned) -> None:
        self.odom = (float(t), np.asarray(pos_ned, float))
        if self.state in (RUNNING, RESUMING):
            self._t_fresh = self.clock.t

    def on_fold_observed(self, t: float, alpha_rad: float) -> None:
        if math.isfinite(alpha_rad):
            self.fold_obs = (float(t), float(alpha_rad))
            if self.alpha_ref is None:
                self.alpha_ref = float(alpha_rad)

    def odometry_fresh(self, now: float) -> bool:
        return self.odom is not None and now - self.odom[0] <= self.p.odometry_timeout_s

    # -- helpers ---------------------------------------------------------------------------------
    def _enter(self, state: str, now: float, why: str) -> None:
        self.events.append(f"{now:.3f}: {self.state} -> {state}: {why}")
        self.state, self._since, self.reason = state, now, why

    def _sample(self, t: float) -> Command:
        s = self.table.at(min(t, self.duration_s))
        return Command(s.pos_ned, s.vel_ned, s.acc_ned, s.yaw_rad, s.yaw_rate_rad_s, s.alpha_rad, s.alpha_rate_rad_s)

    @staticmethod
    def _at_rest(c: Command, pos=None, alpha=None) -> Command:
        return Command(c.pos_ned.copy() if pos is None else np.asarray(pos, float), _Z3, _Z3, c.yaw_rad, 0.0,
                       c.alpha_rad if alpha is None else float(alpha), 0.0)

    def _start_landing(self, now: float, why: str) -> None:
        p0 = self.odom[1].copy() if self.odometry_fresh(now) else self._hold_or_current(now).pos_ned.copy()
        self._path = (p0, self.ground_z + self.p.ground_below_m)
        if self._hold is None:
            self._hold = self._at_rest(self._sample(self.clock.t))
        self._enter(LANDING, now, why)

    def _hold_or_current(self, now: float) -> Command:
        return self._hold if self._hold is not None else self._sample(self.clock.t)

    def _fold_check(self, now: float) -> bool:
        """True when the observed fold has disagreed with the command for too long."""
        if self.fold_obs is None or self.alpha_ref is None or now - self.fold_obs[0] > self.p.fold_timeout_s:
            self._fold_bad_since = None
            return False
        if abs(self.fold_obs[1] - self.alpha_ref) <= self.p.fold_fault_threshold_rad:
            self._fold_bad_since = None
            return False
        if self._fold_bad_since is None:
            self._fold_bad_since = now
        return now - self._fold_bad_since >= self.p.fold_fault_time_s

    # -- the tick ----------------------------------------------------------------------------------
    def step(self, now: float) -> Command:
        p = self.p
        dt = max(0.0, now - self._t_last)
        self._t_last = now
        if self.alpha_ref is not None and self.alpha_cmd is not None:
            step = self.p.fold_rate_rad_s * dt
            self.alpha_ref += min(max(self.alpha_cmd - self.alpha_ref, -step), step)
        # after a stall of this node (its clock jumped) the odometry queued meanwhile has not
        # been read yet: judge its age at the next tick, not now
        stalled = dt > self.clock.max_step_s
        fresh = self.odometry_fresh(now) or (stalled and self.odom is not None)
        if self.state in (RUNNING, RESUMING, RETURNING, FROZEN) and self._fold_check(now):
            obs = self.fold_obs[1]
            self._hold = self._at_rest(self._hold_or_current(now) if self.state != RUNNING
                                       else self._sample(self.clock.t), alpha=obs)
            self._enter(FOLD_FAULT, now, f"fold observed at {obs:.3f} rad, commanded {self.alpha_ref:.3f} rad, for "
                                         f"{p.fold_fault_time_s:.2f} s: no further folding, holding, then landing")
        if self.state in (RUNNING, RESUMING, RETURNING) and not fresh:
            if self.state != RETURNING:
                self._hold = self._at_rest(self._sample(self._t_fresh))
                self.clock_t_hold = self.clock.t = self._t_fresh
            self._outage_from = now
            self._enter(FROZEN, now, "odometry stale: trajectory frozen at "
                                     f"{np.round(self._hold.pos_ned, 3).tolist()}")
        if self.state == FROZEN and fresh:
            outage = now - self._outage_from
            if outage > p.max_outage_s:
                self._start_landing(now, f"odometry back after {outage:.2f} s > max_outage_s {p.max_outage_s:.2f} s")
            else:
                p0, p1 = self.odom[1].copy(), self._hold.pos_ned
                d = float(np.linalg.norm(p1 - p0))
                T = max(1.0, 1.875 * d / p.return_speed_mps)
                if self.clearance is not None and d > 0.0:
                    line = p0 + np.linspace(0.0, 1.0, 50)[:, None] * (p1 - p0)
                    c = float(self.clearance(line, self._hold.yaw_rad, self._hold.alpha_rad))
                    if c < 0.0:
                        self._start_landing(now, f"odometry back, but the straight return to the frozen point "
                                                 f"would touch a wall (clearance {1000 * c:.0f} mm)")
                if self.state == FROZEN:
                    self._path = (p0, p1, T)
                    self._enter(RETURNING, now, f"odometry back after {outage:.2f} s: returning {d:.2f} m to "
                                                f"the frozen point in {T:.1f} s")
        if self.state == FOLD_FAULT and now - self._since >= p.fold_hold_s:
            self._start_landing(now, "fold fault: landing")

        # -- the command of the state ---------------------------------------------------------
        if self.state in (FROZEN, FOLD_FAULT):
            self.clock.update(now)              # keep the clock's last time: no jump on resume
            self.clock.t = self.clock_t_hold
            return self._commanded(self._hold)
        if self.state == RETURNING:
            self.clock.update(now)
            self.clock.t = self.clock_t_hold
            p0, p1, T = self._path
            x = (now - self._since) / T
            s, ds, dds = min_jerk(x)
            c = Command(p0 + s * (p1 - p0), (ds / T) * (p1 - p0), (dds / T ** 2) * (p1 - p0), self._hold.yaw_rad,
                        0.0, self._hold.alpha_rad, 0.0)
            if x >= 1.0:
                self._rate = 0.0
                self._enter(RESUMING, now, "back at the frozen point: resuming the mission")
            return self._commanded(c)
        if self.state == LANDING:
            p0, z_end = self._path
            z = min(p0[2] + p.land_speed_mps * (now - self._since), z_end)
            vz = p.land_speed_mps if z < z_end else 0.0
            return self._commanded(Command(np.array([p0[0], p0[1], z]), np.array([0.0, 0.0, vz]), _Z3,
                                           self._hold.yaw_rad, 0.0, self._hold.alpha_rad, 0.0))
        # running / resuming / complete
        if self.state == RESUMING:
            t_before = self.clock.t
            self.clock.update(now)
            self._rate = min(1.0, (now - self._since) / p.resume_s)
            self.clock.t = t_before + self._rate * (self.clock.t - t_before)
            if self._rate >= 1.0:
                self._enter(RUNNING, now, "mission resumed")
        elif self.state == RUNNING:
            self.clock.update(now)
        t = self.clock.t
        self.clock_t_hold = t
        if t >= self.duration_s and self.state in (RUNNING, RESUMING):
            self._enter(COMPLETE, now, "trajectory complete: holding the final point")
        c = self._sample(t)
        if self.state == COMPLETE:
            return self._commanded(self._at_rest(c))
        r = self._rate if self.state == RESUMING else 1.0
        dr = 1.0 / p.resume_s if self.state == RESUMING else 0.0
        return self._commanded(Command(c.pos_ned, c.vel_ned * r, c.acc_ned * r * r + c.vel_ned * dr, c.yaw_rad,
                                       c.yaw_rate_rad_s * r, c.alpha_rad, c.alpha_rate_rad_s * r))

    def _commanded(self, c: Command) -> Command:
        self.alpha_cmd = c.alpha_rad
        return c

    clock_t_hold = 0.0

    def status(self) -> tuple[str, str, dict]:
        """(level, message, values) for the node's diagnostics."""
        t = min(self.clock.t, self.duration_s)
        values = {"state": self.state, "t_s": f"{t:.3f}", "duration_s": f"{self.duration_s:.3f}",
                  "progress": f"{t / self.duration_s if self.duration_s > 0 else 1.0:.3f}"}
        if self.fold_obs is not None:
            values["alpha_observed_rad"] = f"{self.fold_obs[1]:.3f}"
        return LEVELS[self.state], self.state if self.state == RUNNING else f"{self.state}: {self.reason}", values
