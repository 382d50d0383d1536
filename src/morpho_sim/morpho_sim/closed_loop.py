"""The closed loop without ROS: trajectory -> controllers -> PX4 mixer -> plant -> sensors.

Pure numpy. One function, :func:`run_closed_loop`, flies a reference with the stack's own
controllers at PX4-like rates, on the fixed-step plant:

    physics (plant, RK4)             ``physics_hz``  (default 500 Hz, see below)
    mocap -> MocapEstimator           the mocap's own rate (default 120 Hz) + latency
    position controller (eqs. 11-16)  ``position_hz`` (default 100 Hz), also the fold command
    attitude controller (eqs. 17-25)  ``attitude_hz`` (default 250 Hz), IMU sampled here
    PX4 mixer (adaptive/fixed)        at the attitude rate: Px4Mixer.normalize -> mix
    direct allocation (allocation)    at the attitude rate: the controller's rotor thrusts

The controller's fold angle is *estimated* from the fold command with the same servo and
linkage model the plant runs (the servo has no encoder); give the plant another servo
speed (``plant_kwargs={'servo_rate_scale': 0.8}``) to fly with a model mismatch.

The nodes' decision logic flies here too: :class:`morpho_control.loops.PositionLoop` and
:class:`morpho_control.loops.AttitudeLoop` (what the position and attitude controller
nodes run), fed like the nodes are -- odometry only while the estimator's status is
``ok`` or ``predicting`` (the state estimator node stops publishing when the mocap is
stale or frozen), the IMU and fold estimate at the attitude rate. So the failsafes of
those nodes (no attitude setpoint without fresh odometry; the attitude controller's safe
output when its setpoint is stale) are what the simulated vehicle does when the mocap
goes away. ``faults`` (a :class:`morpho_sim.faults.FaultSchedule`, fault time 0 = the
start of the reference) are injected into the mocap and the plant.

Physics rate: 500 Hz by default. The motor lag is integrated exactly inside each RK4
step and the slowest-to-fastest dynamics left are the attitude modes (<= ~20 rad/s), so
RK4 at 2 ms is converged: flown noise-free, the positions at 500 Hz and 2 kHz differ by
< 1 mm over a 10 s shape-8 or perturbation run (tested). 1 kHz costs ~30 % more wall time.

The reference is a callable ``t -> Reference`` (or anything with ``pos_ned``, ``vel_ned``,
``acc_ned``, ``yaw_rad``, ``alpha_rad``), or a morpho_trajectory ``Trajectory`` (its
``sample(t)``); see :func:`as_reference`.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, field

import numpy as np

from morpho_control.attitude import CONTROLLERS, AttitudeController
from morpho_control.estimator import (STATUS_OK, STATUS_PREDICTING, EstimatorParams,
                                      MocapEstimator)
from morpho_model.fold_servo import FoldServo
from morpho_model.frames import R_to_quat_xyzw, euler_frd_from_R
from morpho_control.loops import AttitudeLoop, PositionLoop, PositionTargets
from morpho_model.px4_mixer import Px4Mixer
from morpho_control.position import PositionController
from morpho_model.geometry import effectiveness_matrix

from .disturbances import Drag
from .plant import Plant
from .sensors import Imu, Mocap

__all__ = ["Reference", "as_reference", "run_closed_loop", "ClosedLoopResult"]


@dataclass(frozen=True)
class Reference:
    """One trajectory sample: NED position/velocity/acceleration, heading, fold angle."""

    pos_ned: np.ndarray
    vel_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0
    alpha_rad: float = 0.0


def _sample_to_reference(s) -> Reference:
    if isinstance(s, Reference):
        return s

    def get(*names, default=None):
        for n in names:
            if isinstance(s, dict) and n in s:
                return s[n]
            if hasattr(s, n):
                return getattr(s, n)
        if default is None:
            raise TypeError(f"reference sample {s!r} has none of {names}")
        return default

    return Reference(np.asarray(get("pos_ned", "pos"), dtype=float),
                     np.asarray(get("vel_ned", "vel", default=np.zeros(3)), dtype=float),
                     np.asarray(get("acc_ned", "acc", default=np.zeros(3)), dtype=float),
                     float(get("yaw_rad", "yaw", default=0.0)),
                     float(get("alpha_rad", "alpha", default=0.0)))


def as_reference(ref):
    """(function ts -> list of Reference, duration_s or None) from a callable or a Trajectory.

    A morpho_trajectory Trajectory is sampled in one vectorised call (``sample_many``);
    a plain callable ``t -> sample`` is called per time.
    """
    duration = None
    for name in ("duration_s", "duration", "t_end", "t_final"):
        d = getattr(ref, name, None)
        if d is not None:
            duration = float(d() if callable(d) else d)
            break
    if hasattr(ref, "sample_many"):
        def table(ts):
            d = ref.sample_many(np.asarray(ts, dtype=float))
            return [Reference(d["pos_ned"][i], d["vel_ned"][i], d["acc_ned"][i],
                              float(d["yaw_rad"][i]), float(d["alpha_rad"][i]))
                    for i in range(len(ts))]
        return table, duration
    f = ref.sample if hasattr(ref, "sample") else ref
    if not callable(f):
        raise TypeError(f"reference must be callable or have sample(t), got {type(ref).__name__}")
    return (lambda ts: [_sample_to_reference(f(float(t))) for t in ts]), duration


@dataclass
class ClosedLoopResult:
    """Logged run (arrays at ``log_hz``) and its metrics."""

    controller: str
    t: np.ndarray
    pos_ned: np.ndarray
    pos_des_ned: np.ndarray
    vel_ned: np.ndarray
    vel_des_ned: np.ndarray
    quat_xyzw: np.ndarray
    euler_rad: np.ndarray          # roll, pitch, yaw of the body (midline) frame
    alpha_rad: np.ndarray          # true fold angle
    alpha_des_rad: np.ndarray      # fold command
    alpha_est_rad: np.ndarray      # the controller's estimate
    rotor_thrusts_n: np.ndarray    # actual rotor thrusts
    rotor_cmd_n: np.ndarray
    saturated: np.ndarray          # mixer/allocation saturated at the latest attitude step
    clearance_m: np.ndarray        # rotor discs to world boxes (inf without a world)
    crashed: bool
    crash_time_s: float
    crash_reason: str
    saturation_frac: float         # over all attitude updates
    n_attitude_updates: int
    mocap_dropped_frac: float
    world: bool = False
    safe_output: np.ndarray | None = None    # the attitude loop's safe output was flown
    odometry_ok: np.ndarray | None = None    # the estimator would publish odometry
    ground_impact_speed_mps: float = 0.0     # fastest touchdown (0: never touched down)
    faults: tuple = ()                       # specs of the injected faults

    def errors_m(self) -> np.ndarray:
        return self.pos_ned - self.pos_des_ned

    def metrics(self) -> dict:
        """The issue's metrics (plus a few more), plain floats/bools for JSON."""
        e = self.errors_m()
        if len(e) == 0:
            if not self.crashed:
                raise ValueError("empty run")
            # it crashed before anything was logged (in the warm-up): no tracking figures
            nan = float("nan")
            out = {"controller": self.controller, "duration_s": 0.0, "rmse_xy_m": nan, "rmse_z_m": nan,
                   "max_err_m": nan, "frac_within_0_1m": 0.0, "motor_saturation_frac": float(self.saturation_frac),
                   "crashed": True, "crash_time_s": float(self.crash_time_s), "crash_reason": self.crash_reason,
                   "alpha_min_flown_rad": nan, "alpha_max_flown_rad": nan, "max_tilt_deg": nan,
                   "mocap_dropped_frac": float(self.mocap_dropped_frac),
                   "ground_impact_speed_mps": float(self.ground_impact_speed_mps)}
            if self.world:
                out["min_clearance_m"] = -0.0
            return out
        exy = np.hypot(e[:, 0], e[:, 1])
        out = {
            "controller": self.controller,
            "duration_s": float(self.t[-1] - self.t[0]) if len(self.t) > 1 else 0.0,
            "rmse_xy_m": float(np.sqrt(np.mean(exy ** 2))),
            "rmse_z_m": float(np.sqrt(np.mean(e[:, 2] ** 2))),
            "max_err_m": float(np.max(np.linalg.norm(e, axis=1))),
            "frac_within_0_1m": float(np.mean(exy <= 0.1)),
            "motor_saturation_frac": float(self.saturation_frac),
            "crashed": bool(self.crashed),
            "crash_time_s": float(self.crash_time_s) if self.crashed else None,
            "crash_reason": self.crash_reason or None,
            "alpha_min_flown_rad": float(np.min(self.alpha_rad)),
            "alpha_max_flown_rad": float(np.max(self.alpha_rad)),
            "max_tilt_deg": float(np.degrees(np.max(np.arccos(np.clip(
                np.cos(self.euler_rad[:, 0]) * np.cos(self.euler_rad[:, 1]), -1, 1))))),
            "mocap_dropped_frac": float(self.mocap_dropped_frac),
            "ground_impact_speed_mps": float(self.ground_impact_speed_mps),
        }
        if self.safe_output is not None:
            out["safe_output_frac"] = float(np.mean(self.safe_output))
        if self.faults:
            out["faults"] = list(self.faults)
        if self.world:
            out["min_clearance_m"] = float(np.min(self.clearance_m))
        return out

    def fault_outcome(self, t_start: float, t_end: float, tol_m: float = 0.1) -> dict:
        """How the flight took a fault active over [t_start, t_end) (s of the run):

        ``max_err_m`` position error from t_start on; ``recovered_s`` time after t_end until
        the error stays within ``tol_m`` to the end of the run (inf if it never does);
        ``safe_output_s`` (first, last) time the attitude loop flew its safe output (None);
        ``min_alt_m`` lowest altitude from t_start on; ``max_tilt_deg`` from t_start on.
        """
        e = np.linalg.norm(self.errors_m(), axis=1)
        sel = self.t >= t_start
        if not np.any(sel):
            raise ValueError(f"the run ends before t_start = {t_start} s")
        bad = np.nonzero(sel & (e > tol_m))[0]
        if len(bad) and bad[-1] == len(e) - 1:
            recovered = math.inf
        else:
            recovered = max(0.0, float(self.t[bad[-1] + 1]) - t_end) if len(bad) else 0.0
        safe = self.t[self.safe_output] if self.safe_output is not None else np.zeros(0)
        tilt = np.degrees(np.arccos(np.clip(np.cos(self.euler_rad[:, 0]) * np.cos(self.euler_rad[:, 1]), -1, 1)))
        return {"max_err_m": float(e[sel].max()), "recovered_s": recovered,
                "safe_output_s": (float(safe[0]), float(safe[-1])) if len(safe) else None,
                "min_alt_m": float(-self.pos_ned[sel, 2].max()), "max_tilt_deg": float(tilt[sel].max()),
                "crashed": bool(self.crashed), "crash_reason": self.crash_reason or None,
                "ground_impact_speed_mps": float(self.ground_impact_speed_mps)}

    def to_csv(self, path) -> None:
        """CSV with t, actual and desired position, attitude, alpha, motor thrusts."""
        cols = (["t", "x", "y", "z", "x_des", "y_des", "z_des", "vx", "vy", "vz",
                 "qx", "qy", "qz", "qw", "roll", "pitch", "yaw", "alpha", "alpha_des", "alpha_est"]
                + [f"thrust{i}" for i in range(4)] + [f"thrust_cmd{i}" for i in range(4)]
                + ["saturated"] + (["clearance"] if self.world else []))
        data = np.column_stack([self.t, self.pos_ned, self.pos_des_ned, self.vel_ned,
                                self.quat_xyzw, self.euler_rad, self.alpha_rad,
                                self.alpha_des_rad, self.alpha_est_rad, self.rotor_thrusts_n,
                                self.rotor_cmd_n, self.saturated.astype(float)]
                               + ([self.clearance_m] if self.world else []))
        with open(path, "w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            for row in data:
                w.writerow([f"{x:.6g}" for x in row])


def _rate_divisor(physics_hz: float, rate_hz: float, name: str) -> int:
    n = physics_hz / rate_hz
    k = int(round(n))
    if k < 1 or abs(n - k) > 1e-9:
        raise ValueError(f"{name} ({rate_hz} Hz) must divide the physics rate ({physics_hz} Hz)")
    return k


def run_closed_loop(vehicle, reference, duration_s: float | None = None, *,
                    controller: str = "adaptive", seed: int = 0, physics_hz: float = 500.0,
                    attitude_hz: float = 250.0, position_hz: float = 100.0,
                    log_hz: float = 100.0, noise: bool = True, imu: Imu | None = None,
                    mocap: Mocap | None = None, mocap_kwargs: dict | None = None,
                    disturbances=(), drag: Drag | None = Drag(),
                    world=None, plant_kwargs: dict | None = None,
                    estimator_params: EstimatorParams | None = None,
                    position_gains=None, attitude_gains=None, attitude_pitch: str = "consistent",
                    initial_pos_ned=None, initial_alpha_rad=None,
                    stop_on_crash: bool = True, faults=None,
                    position_loop_kwargs: dict | None = None,
                    attitude_loop_kwargs: dict | None = None,
                    warmup_s: float = 0.0) -> ClosedLoopResult:
    """Fly ``reference`` for ``duration_s`` (default: the reference's duration).

    Sensors default to :class:`Imu` / :class:`Mocap` with noise (``noise=False`` for ideal
    ones), seeded from ``seed``; ``mocap_kwargs`` go to the default Mocap (e.g.
    ``{'latency_s': 0.015, 'jitter_s': 0.003}``; not with ``mocap=``). ``plant_kwargs`` go to
    :class:`morpho_sim.plant.Plant` (model mismatch, battery, rotor gyro, C.O.M. offsets).
    ``faults``: a FaultSchedule (or FaultInjector) injected
    into the mocap and the plant. ``position_loop_kwargs`` / ``attitude_loop_kwargs``: the
    nodes' timeouts (PositionLoop / AttitudeLoop keyword arguments; default: the nodes'
    defaults). ``warmup_s``: fly the reference's first sample for this long before the
    reference starts (a vehicle that has hovered since take-off: integrators settled on the
    true vehicle); the log, the metrics and the fault times start after it (rounded to the
    log step). Returns a :class:`ClosedLoopResult`.
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {CONTROLLERS}, got {controller!r}")
    ref_table, ref_duration = as_reference(reference)
    duration = duration_s if duration_s is not None else ref_duration
    if duration is None or not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration_s must be a positive number of seconds, got {duration!r}")
    n_att = _rate_divisor(physics_hz, attitude_hz, "attitude_hz")
    n_pos = _rate_divisor(physics_hz, position_hz, "position_hz")
    n_log = _rate_divisor(physics_hz, log_hz, "log_hz")
    if not (math.isfinite(warmup_s) and warmup_s >= 0.0):
        raise ValueError(f"warmup_s must be a finite number >= 0 s, got {warmup_s!r}")
    n_grain = n_pos * n_log // math.gcd(n_pos, n_log)
    n_warm = int(round(warmup_s * physics_hz / n_grain)) * n_grain
    t_warm = n_warm / physics_hz
    ss = np.random.SeedSequence(seed)
    s_imu, s_mocap = (int(x.generate_state(1)[0]) for x in ss.spawn(2))
    imu = imu if imu is not None else Imu(attitude_hz, noise=noise, seed=s_imu)
    if mocap is not None and mocap_kwargs:
        raise ValueError("run_closed_loop: give either mocap= or mocap_kwargs=, not both")
    mocap = mocap if mocap is not None else Mocap(noise=noise, seed=s_mocap, **(mocap_kwargs or {}))
    injector = None
    if faults is not None:
        from .faults import FaultInjector, FaultSchedule

        if isinstance(faults, FaultSchedule):
            faults.check_supported("sim", field_name="faults")
            injector = FaultInjector(faults, seed=seed, epoch_s=t_warm)
        else:
            injector = faults
        mocap.faults = injector

    plant = Plant(vehicle, physics_hz, seed, drag=drag, disturbances=list(disturbances), world=world,
                  faults=injector, **(plant_kwargs or {}))
    n_steps = int(round(duration * physics_hz))
    refs = ref_table(np.arange(n_steps // n_pos + 1) * (n_pos / physics_hz))
    n_total = n_warm + n_steps
    r0 = refs[0]
    p0 = r0.pos_ned if initial_pos_ned is None else np.asarray(initial_pos_ned, dtype=float)
    a0 = r0.alpha_rad if initial_alpha_rad is None else float(initial_alpha_rad)
    plant.reset(p0, r0.yaw_rad, a0)
    fold_est = FoldServo(vehicle, plant_kwargs.get("linkage", "vehicle") if plant_kwargs else "vehicle")
    fold_est.reset(a0)
    est = MocapEstimator(estimator_params)
    mocap.reset(0.0)
    pc = PositionController(vehicle, position_gains)
    ac = AttitudeController(vehicle, controller, attitude_gains, pitch=attitude_pitch)
    mixer = Px4Mixer(vehicle)
    B0 = effectiveness_matrix(0.0, vehicle)
    pos_loop = PositionLoop(pc, position_hz, **(position_loop_kwargs or {}))
    att_loop = AttitudeLoop(ac, attitude_hz, B0, **(attitude_loop_kwargs or {}))
    t_lo, t_hi = float(vehicle.rotors.thrust_min_n), float(vehicle.rotors.thrust_max_n)

    h = 1.0 / physics_hz
    n_rows = n_steps // n_log + 1
    L = {k: np.zeros((n_rows, w)) for k, w in (
        ("pos", 3), ("pos_des", 3), ("vel", 3), ("vel_des", 3), ("quat", 4), ("euler", 3),
        ("thr", 4), ("cmd", 4))}
    L_t = np.zeros(n_rows)
    L_alpha = np.zeros(n_rows)
    L_alpha_des = np.zeros(n_rows)
    L_alpha_est = np.zeros(n_rows)
    L_sat = np.zeros(n_rows, dtype=bool)
    L_clear = np.full(n_rows, math.inf)
    L_safe = np.zeros(n_rows, dtype=bool)
    L_odo = np.zeros(n_rows, dtype=bool)

    rotor_cmd = plant.hover_thrusts()
    alpha_cmd = a0
    ref = r0
    sat = False
    safe = False
    odo_ok = False
    n_sat = 0
    n_att_updates = 0
    row = 0
    crash_time = math.nan
    mocap_counts0 = (0, 0)
    for k in range(n_total + 1):
        t = k * h
        k_ref = k - n_warm if k > n_warm else 0
        if n_warm and k == n_warm:      # the metrics count from the end of the warm-up
            n_sat = n_att_updates = 0
            mocap_counts0 = (mocap.n_dropped, mocap.n_sampled)
        # -- motion capture -> estimator ------------------------------------------------
        if mocap.due(t):
            mocap.measure(t, plant.pivot_pos_ned, plant.R_fc)
        for s in mocap.poll(t):
            est.set_alpha(fold_est.alpha_rad)
            est.on_pose(s.stamp_s, s.pos_ned, s.quat_xyzw)
        # -- position controller (and fold command) -------------------------------------
        if k % n_pos == 0:
            ref = refs[k_ref // n_pos]
            e = est.estimate(t)
            odo_ok = e.status in (STATUS_OK, STATUS_PREDICTING)
            pos_loop.on_setpoint(t, PositionTargets(ref.pos_ned, ref.vel_ned, ref.acc_ned, ref.yaw_rad))
            # the state estimator node publishes odometry only when ok or predicting, and the
            # position controller computes on each odometry sample
            att_sp = pos_loop.on_odometry(t, e.pos_ned, e.vel_ned, e.quat_xyzw) if odo_ok else None
            if att_sp is not None:
                att_loop.on_setpoint(t, att_sp.R_des, att_sp.f_des_over_m_ned, att_sp.vel_ned)
            alpha_cmd = ref.alpha_rad
            fold_est.command_alpha(alpha_cmd)
            plant.fold.command_alpha(alpha_cmd)
        # -- attitude controller + mixer --------------------------------------------------
        if k % n_att == 0:
            sample = imu.sample(t, plant.R_fc, plant.omega_fc, plant.specific_force_fc())
            att_loop.on_fold(fold_est.alpha_rad)
            out = att_loop.on_imu(t, R_to_quat_xyzw(sample.R_fc), sample.gyro_frd, sample.accel_frd)
            if out is not None:
                safe = out.failsafe
                if controller == "allocation":
                    # the loop sends B(0) T_alloc (what PX4's fixed mixer turns into T_alloc)
                    rotor_cmd = np.linalg.solve(B0, np.concatenate([[out.thrust_n], out.torque_frd]))
                    sat = bool(np.any(rotor_cmd <= t_lo + 1e-9) or np.any(rotor_cmd >= t_hi - 1e-9))
                else:
                    rotor_cmd = mixer.mix(mixer.normalize(out.thrust_n, out.torque_frd))
                    sat = mixer.last_saturated
                plant.set_command(rotor_cmd)
                n_sat += bool(sat)
                n_att_updates += 1
        # -- log ---------------------------------------------------------------------------
        if k >= n_warm and k_ref % n_log == 0:
            y = plant.y
            L_t[row] = t - t_warm
            L["pos"][row] = y[0:3]
            L["vel"][row] = y[3:6]
            L["quat"][row] = y[6:10]
            L["euler"][row] = euler_frd_from_R(plant.R)
            L["pos_des"][row] = ref.pos_ned
            L["vel_des"][row] = ref.vel_ned
            L["thr"][row] = plant.thrusts
            L["cmd"][row] = rotor_cmd
            L_alpha[row] = plant.fold.alpha_rad
            L_alpha_des[row] = alpha_cmd
            L_alpha_est[row] = fold_est.alpha_rad
            L_sat[row] = sat
            L_safe[row] = safe
            L_odo[row] = odo_ok
            if len(plant.boxes):
                L_clear[row] = plant.clearance_m()
            row += 1
        if k == n_total:
            break
        plant.advance(1)
        fold_est.step(h)
        if plant.crashed:
            crash_time = plant.t - t_warm
            if stop_on_crash:
                break
    sl = slice(0, row)
    return ClosedLoopResult(
        controller, L_t[sl], L["pos"][sl], L["pos_des"][sl], L["vel"][sl], L["vel_des"][sl],
        L["quat"][sl], L["euler"][sl], L_alpha[sl], L_alpha_des[sl], L_alpha_est[sl],
        L["thr"][sl], L["cmd"][sl], L_sat[sl], L_clear[sl], bool(plant.crashed), crash_time,
        plant.crash_reason, n_sat / max(1, n_att_updates), n_att_updates,
        (mocap.n_dropped - mocap_counts0[0]) / max(1, mocap.n_sampled - mocap_counts0[1]),
        world=bool(len(plant.boxes)),
        safe_output=L_safe[sl], odometry_ok=L_odo[sl],
        ground_impact_speed_mps=float(plant.max_impact_speed),
        faults=tuple(injector.schedule.specs) if injector is not None else ())
