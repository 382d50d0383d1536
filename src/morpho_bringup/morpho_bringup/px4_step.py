"""The paper's adaptation claim on stock-PX4 semantics: a roll step, folded, with PX4's own
rate controller and allocator, scheduling on and off.

ROS-free and deterministic: the bridge core (:class:`morpho_mavlink_bridge.core.BridgeCore`)
and the simulated PX4 in its v1.15 mode (:class:`morpho_sim.px4_sitl.Px4Sitl`) exchange
MAVLink bytes in lockstep; the stack's position controller holds the hover on the true
state; at ``t_step`` the attitude setpoint gets a body roll of ``step_deg`` on top of the
hover attitude. Cases (:data:`CASES`):

* ``alpha 0`` -- the reference: unfolded, PX4's gains and geometry as tuned;
* ``fixed`` -- folded, PX4 as tuned at alpha = 0 (``attitude_rates``: what stock PX4 flies
  without the bridge's schedule);
* ``gains`` -- folded, ``MC_ROLLRATE_K`` / ``MC_PITCHRATE_K`` scheduled (geometry left at alpha = 0:
  a vehicle that armed unfolded, on v1.14 / v1.15);
* ``geometry`` -- folded, CA_ROTOR* at the fold but the gains not scheduled;
* ``gains + geometry`` -- both (a vehicle that armed folded, or v1.16 in flight).

``morpho px4-step`` (:func:`main`) prints the table and writes the plot.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morpho_model.mavlink import mavlink2 as mav  # noqa: E402

CASES = ("alpha 0", "fixed", "gains", "geometry", "gains + geometry")


@dataclass
class StepResult:
    case: str
    alpha_rad: float
    t: np.ndarray
    roll_deg: np.ndarray            # body roll relative to the pre-step hover
    pitch_deg: np.ndarray           # the cross-axis response
    k_factors: tuple
    rise_s: float                   # 10 % -> 90 % of the step
    overshoot_pct: float
    settle_s: float                 # into +-10 % of the step and staying
    cross_deg: float                # largest pitch excursion

    def row(self) -> dict:
        return {"case": self.case, "alpha_rad": round(self.alpha_rad, 4), "k_roll": round(self.k_factors[0], 3),
                "k_pitch": round(self.k_factors[1], 3), "rise_s": _r(self.rise_s), "overshoot_pct": _r(self.overshoot_pct, 1),
                "settle_s": _r(self.settle_s), "cross_deg": _r(self.cross_deg, 2)}


def _r(x, n=3):
    return None if not math.isfinite(x) else round(float(x), n)


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _euler_rp(R: np.ndarray) -> tuple[float, float]:
    return math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0])))


def step_metrics(t: np.ndarray, y: np.ndarray, target: float) -> tuple[float, float, float]:
    """(rise 10-90 %, overshoot %, settling into +-10 %) of response ``y`` to a step to ``target``."""
    def first(cond):
        idx = np.flatnonzero(cond)
        return t[idx[0]] if len(idx) else math.inf
    rise = first(y >= 0.9 * target) - first(y >= 0.1 * target)
    overshoot = max(0.0, (float(np.max(y)) - target) / target * 100.0)
    outside = np.flatnonzero(np.abs(y - target) > 0.1 * abs(target))
    settle = t[outside[-1] + 1] if len(outside) and outside[-1] + 1 < len(t) else (math.inf if len(outside) else t[0])
    return float(rise), overshoot, float(settle)


def run_case(case: str, step_deg: float = 10.0, alpha_rad: float = math.pi / 2, seed: int = 0,
             t_step: float = 4.0, t_after: float = 2.0) -> StepResult:
    from morpho_model.frames import R_body_from_imu
    from morpho_control.position import PositionController
    from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore
    from morpho_model.vehicle import load_vehicle
    from morpho_sim.px4_sitl import Px4Sitl, SitlConfig

    if case not in CASES:
        raise ValueError(f"case must be one of {CASES}")
    alpha = 0.0 if case == "alpha 0" else float(alpha_rad)
    v = load_vehicle()
    sitl = Px4Sitl(v, SitlConfig(px4_version="1.15", initial_alpha_rad=alpha, sensor_noise=False), seed=seed)
    if case in ("alpha 0", "fixed"):
        bcfg = BridgeConfig(setpoint_mode="attitude_rates", fold_initial_alpha_rad=alpha)
    else:
        bcfg = BridgeConfig(setpoint_mode="rates_scheduled", fold_initial_alpha_rad=alpha,
                            geometry_schedule="off" if case == "gains" else "prearm",
                            k_factor_max=1.0 if case == "geometry" else 4.0)
    core = BridgeCore(bcfg, v, 0.0)
    to_px4, to_bridge = mav.MAVLink(None), mav.MAVLink(None)
    to_px4.robust_parsing = to_bridge.robust_parsing = True
    pos_ctrl = PositionController(v)
    target = np.array([0.0, 0.0, -1.0])
    offboard = []                       # the OFFBOARD request's answer, once it came
    arm_requested = False
    state = {"imu": None}
    held, rolled = None, False

    def to_sitl(msgs):
        for m in msgs or []:
            for r in to_px4.parse_buffer(m.pack(core.enc)) or []:
                sitl.handle(r)

    def from_sitl(t):
        for m in sitl.drain():
            for r in to_bridge.parse_buffer(m.pack(sitl.enc)) or []:
                for kind, payload in core.on_mavlink(t, r):
                    if kind == "imu":
                        state["imu"] = (t, payload)

    ts, rolls, pitches = [], [], []
    roll0 = pitch0 = None
    total = t_step + t_after
    armed_at = None
    k = 0
    while sitl.t < 30.0 + total:               # arming takes ~2 s; the break below ends the flight
        sitl.step(1)
        t = sitl.t
        from_sitl(t)
        s = sitl.plant.state
        if state["imu"] is not None and k % 2 == 0:            # the position loop at 125 Hz
            stepped = armed_at is not None and t - armed_at >= t_step
            if not stepped:
                out = pos_ctrl.update(2 * sitl.dt, s.pos_ned, s.vel_ned, target, np.zeros(3), np.zeros(3), 0.0)
                held = (out.R_des, out.f_des_ned / v.mass_kg)
            elif not rolled:
                # the step: the last hover attitude, rolled by step_deg and held (no position
                # loop fighting it), the same collective
                held = (held[0] @ _rx(math.radians(step_deg)), held[1])
                rolled = True
            to_sitl(core.on_attitude_setpoint(t, t, *held))
        if k % 2 == 0:
            to_sitl(core.tick(t))
        if k % 5 == 0:
            to_sitl(core.fold_tick(t)[0])
        if k % 250 == 0:
            to_sitl([core.heartbeat()])
        if not offboard and core.link.up and core.offboard.stream_duration(t) > 1.2:
            offboard.append(None)
            core.request("offboard", t, on_done=lambda r: offboard.__setitem__(0, r))
        if not arm_requested and offboard and offboard[0] is not None and offboard[0].success:
            arm_requested = True
            core.request("arm", t)
        if armed_at is None and sitl.armed:
            armed_at = t
        if armed_at is not None:
            r, p = _euler_rp(R_body_from_imu(sitl.plant.R_fc, alpha))
            if t - armed_at >= t_step - 0.5:       # 0.5 s before the step: the hover reference
                if roll0 is None and t - armed_at >= t_step - 1e-9:
                    roll0, pitch0 = np.mean(rolls[-25:]), np.mean(pitches[-25:])
                ts.append(t - armed_at - t_step)
                rolls.append(r)
                pitches.append(p)
            if t - armed_at >= total:
                break
        k += 1
    if armed_at is None:
        raise RuntimeError(f"{case}: the bridge never armed the simulated PX4 ({core.arm_blocker()})")
    t_arr = np.array(ts)
    sel = t_arr >= 0.0
    roll = np.degrees(np.array(rolls)[sel] - roll0)
    pitch = np.degrees(np.array(pitches)[sel] - pitch0)
    rise, over, settle = step_metrics(t_arr[sel], roll, step_deg)
    k_f = core.schedule.factors if core.schedule is not None else (1.0, 1.0)
    return StepResult(case, alpha, t_arr[sel], roll, pitch, k_f, rise, over, settle, float(np.max(np.abs(pitch))))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="morpho px4-step", description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    ap.add_argument("--step-deg", type=float, default=10.0, help="body roll step [deg]")
    ap.add_argument("--alpha", type=float, default=math.pi / 2, help="fold angle of the folded cases [rad]")
    ap.add_argument("--plot", type=Path, help="write the responses to this PNG")
    ap.add_argument("--json", type=Path, help="write the table to this JSON file")
    a = ap.parse_args(argv)
    if not (math.isfinite(a.step_deg) and 1.0 <= a.step_deg <= 30.0):
        print(f"morpho px4-step: --step-deg {a.step_deg}: must be in [1, 30] deg", file=sys.stderr)
        return 2
    if not (math.isfinite(a.alpha) and 0.0 <= a.alpha <= math.pi / 2):
        print(f"morpho px4-step: --alpha {a.alpha}: must be in [0, pi/2] rad", file=sys.stderr)
        return 2
    results = []
    for case in CASES:
        print(f"  flying '{case}' ...", flush=True)
        results.append(run_case(case, a.step_deg, a.alpha))
    print(f"\nbody roll step of {a.step_deg:g} deg, simulated PX4 v1.15 (its rate controller and allocator)")
    print(f"{'case':18s} {'alpha':>6s} {'k_roll':>7s} {'k_pitch':>7s} {'rise s':>7s} {'overshoot %':>11s} "
          f"{'settle s':>8s} {'pitch dev':>9s}")
    for r in results:
        row = r.row()
        f = lambda x, w, n: f"{x:{w}.{n}f}" if x is not None else f"{'never':>{w}s}"  # noqa: E731
        print(f"{r.case:18s} {r.alpha_rad:6.3f} {r.k_factors[0]:7.3f} {r.k_factors[1]:7.3f} {f(row['rise_s'], 7, 3)} "
              f"{f(row['overshoot_pct'], 11, 1)} {f(row['settle_s'], 8, 3)} {f(row['cross_deg'], 9, 2)}")
    if a.json:
        a.json.write_text(json.dumps([r.row() for r in results], indent=2) + "\n")
    if a.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for r in results:
            ax1.plot(r.t, r.roll_deg, label=r.case)
            ax2.plot(r.t, r.pitch_deg, label=r.case)
        ax1.axhline(a.step_deg, color="k", lw=0.5, ls="--")
        ax1.set_ylabel("body roll [deg]")
        ax2.set_ylabel("body pitch [deg]")
        ax2.set_xlabel("time after the step [s]")
        ax1.set_title(f"{a.step_deg:g} deg roll step at alpha = {a.alpha:.2f} rad, simulated PX4 v1.15")
        ax1.legend(fontsize=8)
        fig.tight_layout()
        a.plot.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(a.plot, dpi=110)
        print(f"plot: {a.plot}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
