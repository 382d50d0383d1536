"""`morpho calibrate thrust BAG`: the vehicle's real thrust per command, from a hover bag.

The bridge turns the stack's thrust T [N] into PX4's throttle with the vehicle file's
linear motor model, ``T_i = T_min + u (T_max - T_min)`` per rotor (``rotors.thrust_min_n``,
``thrust_max_n``, estimates). When the real motors give k times that, the position
controller's z integrator has to make up ``(1/k - 1) g`` -- more than its authority
(ki x limit = 1.25 m/s^2, 13 % of g) for a map 15 % off. ``rotors.thrust_scale`` = k in
the vehicle file makes the bridge divide the wrench by k (:mod:`morpho_mavlink_bridge.scaling`).

The estimate (pure numpy; the bag is read with :mod:`morpho_bringup.bags` /
:mod:`morpho_bringup.flight_data`, no rclpy):

* in the air the vertical balance is ``m a_z = m g - k_r T R_zz`` (NED, z down; T the
  commanded collective thrust along -z_body, R_zz = cos(tilt) from the odometry attitude,
  a_z the vertical acceleration), so ``k_r = m (g - a_z) / (T R_zz)``: the ratio of the real
  thrust to what the bag's vehicle file modelled. The new calibration is ``k = k_0 k_r`` with
  k_0 the ``thrust_scale`` the bag was flown with (``--vehicle``).
* T: ``/morpho/wrench/setpoint`` (force.z = -T, what the bridge forwards in
  ``actuator_control``), or, in the attitude modes, eq. (24) from ``/morpho/attitude/setpoint``
  (T = m f_des/m . (-z_b), z_b of the odometry sample the setpoint answers, as the bridge
  computes it); ``--source auto`` picks what the bridge flew (``flying_mode`` in
  ``/morpho/px4/status``).
* only a steady hover is used: armed (where ``/morpho/px4/status`` says), at least
  ``min_height_m`` above the lowest point of the flight (the ground: take-off and landing
  and the ground contact, which carries the weight, are out), slow, level, unfolded (the
  folded propellers' overlap loses lift), and ``trim_s`` cut from both ends of every such
  stretch (the take-off's settling, the landing's onset).
* each stretch is cut into ``window_s`` windows; per window a_z is the least-squares slope
  of the odometry's vertical velocity and T R_zz its mean; k_r per window; the estimate is
  the median over the windows, its uncertainty the standard error of the median from their
  spread (1.2533 x 1.4826 MAD / sqrt(n)).
* PX4's hover throttle MPC_THR_HOVER follows from the calibrated map: the throttle that
  holds the weight with thrust_scale k (:attr:`ActuatorScaling.hover_throttle`). Where the
  bridge's status recorded the throttle it sent (``last_controls``), its median over the
  hover is printed beside it.

The estimate measures thrust per command *relative to the vehicle file's mass*: weigh the
vehicle (battery in) and put that mass in the file first. Battery sag lowers the thrust per
command during a flight; calibrate on a charged battery, as you fly.
"""
from __future__ import annotations

import argparse
import json
import math
import re
import sys
from dataclasses import asdict, dataclass, field
from datetime import date
from pathlib import Path

import numpy as np

__all__ = ["HoverCriteria", "ThrustCalibration", "CalibrationError", "estimate_thrust_scale",
           "thrust_from_attitude_setpoints", "calibrate_bag", "write_calibrated_vehicle", "main"]

_ODOM, _WRENCH, _ATT_SP, _STATUS = ("/morpho/odometry", "/morpho/wrench/setpoint",
                                    "/morpho/attitude/setpoint", "/morpho/px4/status")
#: standard error of the median of n normal samples = this x sigma / sqrt(n)
_MEDIAN_SE = math.sqrt(math.pi / 2.0)
#: MAD -> sigma for normal data
_MAD_SIGMA = 1.4826


class CalibrationError(ValueError):
    """A bag (or arrays) from which no calibration can be made; the message says why."""


@dataclass(frozen=True)
class HoverCriteria:
    """Which samples count as steady hover (defaults suit a hover of a few seconds at ~1 m)."""

    min_height_m: float = 0.3        # above the lowest point of the flight (the ground)
    max_speed_mps: float = 0.15
    max_tilt_rad: float = math.radians(10.0)
    max_alpha_rad: float = 0.1       # unfolded: the folded props' overlap loses lift
    trim_s: float = 0.5              # cut from both ends of every hover stretch
    window_s: float = 0.5            # one a_z slope and one ratio per window
    min_hover_s: float = 1.5         # total hover (after trimming) needed
    max_gap_s: float = 0.1           # a longer odometry gap ends a stretch

    def __post_init__(self):
        for name in ("min_height_m", "max_speed_mps", "max_tilt_rad", "max_alpha_rad", "trim_s",
                     "window_s", "min_hover_s", "max_gap_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"HoverCriteria.{name} must be a finite number >= 0, got {v!r}")
        if self.window_s <= 0.0 or self.max_gap_s <= 0.0:
            raise ValueError("HoverCriteria.window_s and max_gap_s must be > 0")
        if self.min_hover_s < self.window_s:
            raise ValueError(f"HoverCriteria.min_hover_s ({self.min_hover_s}) must be at least one "
                             f"window_s ({self.window_s})")


@dataclass
class ThrustCalibration:
    """The estimate and what it rests on (plain floats and lists: JSON-ready)."""

    thrust_scale: float              # new rotors.thrust_scale (prior x ratio)
    std_error: float                 # 1 sigma of thrust_scale (standard error of the median)
    spread: float                    # 1 sigma of one window's value (robust, from the MAD)
    ratio: float                     # measured real / modelled thrust of the flown vehicle file
    prior_scale: float               # thrust_scale the bag was flown with
    n_windows: int
    hover_s: float
    segments: list = field(default_factory=list)   # [(t0, t1)] of the hover used, s
    thrust_source: str = ""
    mean_thrust_n: float = math.nan  # commanded T over the hover
    mean_tilt_deg: float = math.nan
    mpc_thr_hover: float = math.nan  # the calibrated map's hover throttle
    recorded_throttle: float | None = None   # median throttle the bridge reported in the hover
    bag: str = ""
    vehicle: str = ""

    @property
    def relative_error(self) -> float:
        return self.std_error / self.thrust_scale

    def to_dict(self) -> dict:
        d = asdict(self)
        d["segments"] = [[float(a), float(b)] for a, b in self.segments]
        return d


def _as_1d(x) -> np.ndarray:
    return np.asarray(x, dtype=float).reshape(-1)


def _step_lookup(t_query: np.ndarray, t: np.ndarray, values: np.ndarray, before) -> np.ndarray:
    """values[last t <= t_query] (``before`` where none is older): a status holds until the next."""
    idx = np.searchsorted(t, t_query, side="right") - 1
    return np.where(idx >= 0, values[np.clip(idx, 0, None)], before)


def _runs(mask: np.ndarray, t: np.ndarray, max_gap_s: float) -> list[tuple[int, int]]:
    """[(i0, i1)] index ranges (i1 exclusive) of consecutive True samples without time gaps."""
    out = []
    i0 = None
    for i in range(len(mask)):
        if mask[i] and i0 is not None and t[i] - t[i - 1] > max_gap_s:
            out.append((i0, i))
            i0 = i
        elif mask[i] and i0 is None:
            i0 = i
        elif not mask[i] and i0 is not None:
            out.append((i0, i))
            i0 = None
    if i0 is not None:
        out.append((i0, len(mask)))
    return out


def estimate_thrust_scale(t_odom, pos_ned, vel_ned, quat_xyzw, t_thrust, thrust_n, *, mass_kg: float,
                          gravity_mps2: float = 9.81, prior_scale: float = 1.0, armed=None, alpha=None,
                          criteria: HoverCriteria = HoverCriteria(), ground_z_ned: float | None = None,
                          thrust_source: str = "") -> ThrustCalibration:
    """Thrust scale from hover data (the arrays :func:`calibrate_bag` reads from a bag).

    ``t_odom`` (n,), ``pos_ned`` / ``vel_ned`` (n, 3), ``quat_xyzw`` (n, 4): the odometry;
    ``t_thrust`` (m,), ``thrust_n`` (m,): the commanded collective thrust [N];
    ``armed``: optional ``(t, flags)`` (a flag holds until the next; before the first: not
    armed); ``alpha``: optional ``(t, alpha_rad)`` fold state (held likewise; before the
    first: the first); ``ground_z_ned``: the ground's z (default: the largest z flown).
    :class:`CalibrationError` when no steady hover of ``criteria.min_hover_s`` is found.
    """
    t = _as_1d(t_odom)
    n = len(t)
    if n < 2:
        raise CalibrationError("no odometry: need /morpho/odometry samples over the hover")
    p = np.asarray(pos_ned, dtype=float).reshape(n, 3)
    v = np.asarray(vel_ned, dtype=float).reshape(n, 3)
    q = np.asarray(quat_xyzw, dtype=float).reshape(n, 4)
    tT = _as_1d(t_thrust)
    T = _as_1d(thrust_n)
    if len(tT) != len(T) or len(T) < 2:
        raise CalibrationError("no thrust commands: need the wrench (or attitude) setpoints over the hover")
    for name, a in (("odometry", np.column_stack([t, p, v, q])), ("thrust", np.column_stack([tT, T]))):
        if not np.all(np.isfinite(a)):
            raise CalibrationError(f"non-finite {name} values")
    if not (math.isfinite(mass_kg) and mass_kg > 0 and math.isfinite(prior_scale) and prior_scale > 0):
        raise CalibrationError(f"mass_kg and prior_scale must be > 0, got {mass_kg!r}, {prior_scale!r}")
    o = np.argsort(t, kind="stable")
    t, p, v, q = t[o], p[o], v[o], q[o]
    o = np.argsort(tT, kind="stable")
    tT, T = tT[o], T[o]
    crit = criteria

    # R_zz = cos(tilt): z-z entry of body->NED, 1 - 2 (qx^2 + qy^2) for a unit quaternion
    qn = q / np.linalg.norm(q, axis=1, keepdims=True)
    r_zz = 1.0 - 2.0 * (qn[:, 0] ** 2 + qn[:, 1] ** 2)
    # the thrust command each odometry sample flew with: the newest at or before it, and
    # only where one is at most max_gap_s old (a recording gap is not a hover)
    k_T = np.searchsorted(tT, t, side="right") - 1
    have_T = (k_T >= 0) & (t - tT[np.clip(k_T, 0, None)] <= crit.max_gap_s)
    T_at = np.where(have_T, T[np.clip(k_T, 0, None)], np.nan)

    ground = float(np.max(p[:, 2])) if ground_z_ned is None else float(ground_z_ned)
    height = ground - p[:, 2]
    speed = np.linalg.norm(v, axis=1)
    tilt = np.arccos(np.clip(r_zz, -1.0, 1.0))
    mask = have_T & (height >= crit.min_height_m) & (speed <= crit.max_speed_mps) & (tilt <= crit.max_tilt_rad)
    mask &= T_at > 0.0
    reasons = {"airborne": height >= crit.min_height_m, "slow": speed <= crit.max_speed_mps,
               "level": tilt <= crit.max_tilt_rad}
    if armed is not None:
        ta, fa = (np.asarray(x) for x in armed)
        fa = fa.astype(bool)
        o = np.argsort(ta, kind="stable")
        is_armed = _step_lookup(t, ta.astype(float)[o], fa[o], False).astype(bool) if len(ta) else np.zeros(n, bool)
        mask &= is_armed
        reasons["armed"] = is_armed
    if alpha is not None:
        tf, af = (np.asarray(x, dtype=float).reshape(-1) for x in alpha)
        if len(tf):
            o = np.argsort(tf, kind="stable")
            a_at = _step_lookup(t, tf[o], af[o], af[o][0])
            unfolded = np.abs(a_at) <= crit.max_alpha_rad
            mask &= unfolded
            reasons["unfolded"] = unfolded

    segments, windows = [], []
    for i0, i1 in _runs(mask, t, crit.max_gap_s):
        a, b = t[i0] + crit.trim_s, t[i1 - 1] - crit.trim_s
        if b - a < crit.window_s:
            continue
        segments.append((float(a), float(b)))
        n_win = int((b - a) // crit.window_s)
        for w in range(n_win):
            w0 = a + w * crit.window_s
            sel = np.nonzero((t >= w0) & (t < w0 + crit.window_s))[0]
            sel = sel[(sel >= i0) & (sel < i1)]
            if len(sel) < 4:
                continue
            tw = t[sel] - t[sel].mean()
            a_z = float(np.dot(tw, v[sel, 2] - v[sel, 2].mean()) / np.dot(tw, tw))
            up = float(np.mean(T_at[sel] * r_zz[sel]))
            windows.append((mass_kg * (gravity_mps2 - a_z) / up, float(np.mean(T_at[sel])),
                            float(np.mean(tilt[sel]))))
    hover_s = len(windows) * crit.window_s
    if hover_s < crit.min_hover_s - 1e-9:
        longest = max((t[i1 - 1] - t[i0] for i0, i1 in _runs(mask, t, crit.max_gap_s)), default=0.0)
        never = [k for k, m in reasons.items() if not np.any(m)]
        why = (f"; never {', '.join(never)}" if never else "")
        if "airborne" in never and ground_z_ned is None:
            why += ": a bag that starts and ends in the air needs --ground-z"
        raise CalibrationError(
            f"no steady hover of {crit.min_hover_s:g} s found (longest: {longest:.2f} s before trimming "
            f"{crit.trim_s:g} s at each end; need armed, >= {crit.min_height_m:g} m above the lowest "
            f"point, |v| <= {crit.max_speed_mps:g} m/s, tilt <= {math.degrees(crit.max_tilt_rad):g} deg, "
            f"alpha <= {crit.max_alpha_rad:g} rad{why})")
    r = np.array([w[0] for w in windows])
    med = float(np.median(r))
    spread = _MAD_SIGMA * float(np.median(np.abs(r - med)))
    se = _MEDIAN_SE * spread / math.sqrt(len(r))
    return ThrustCalibration(
        thrust_scale=prior_scale * med, std_error=prior_scale * se, spread=prior_scale * spread, ratio=med,
        prior_scale=float(prior_scale), n_windows=len(r), hover_s=float(hover_s), segments=segments,
        thrust_source=thrust_source, mean_thrust_n=float(np.mean([w[1] for w in windows])),
        mean_tilt_deg=float(np.degrees(np.mean([w[2] for w in windows]))))


def thrust_from_attitude_setpoints(t_sp, f_over_m_ned, t_odom, quat_xyzw, mass_kg: float):
    """(t, T) of attitude setpoints by eq. (24): T = m f_des/m . (-z_b), z_b of the odometry
    sample each setpoint answers (its stamp is that sample's; else the newest before it)."""
    t_sp = np.asarray(t_sp, dtype=float).reshape(-1)
    f = np.asarray(f_over_m_ned, dtype=float).reshape(-1, 3)
    to = np.asarray(t_odom, dtype=float).reshape(-1)
    q = np.asarray(quat_xyzw, dtype=float).reshape(-1, 4)
    if len(to) == 0 or len(t_sp) == 0:
        return np.zeros(0), np.zeros(0)
    o = np.argsort(to, kind="stable")
    to, q = to[o], q[o]
    k = np.clip(np.searchsorted(to, t_sp + 1e-9, side="right") - 1, 0, len(to) - 1)
    x, y, z, w = (q[k, i] for i in range(4))
    nrm = x * x + y * y + z * z + w * w
    # third column of body->NED: z_b in NED
    z_b = np.column_stack([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)]) / nrm[:, None]
    return t_sp, mass_kg * np.einsum("ij,ij->i", f, -z_b)


# --- the bag ------------------------------------------------------------------------------------

def _status_series(flight):
    """armed (t, flags), flying modes seen, and (t, throttle) the bridge reported sending."""
    ta, fa, modes, tt, thr = [], [], [], [], []
    # the bridge's own topic; a bag with only /diagnostics has the same status there
    use = _STATUS if any(topic == _STATUS for _, topic, _ in flight.status) else "/diagnostics"
    for t, topic, values in flight.status:
        if topic != use or values.get("_name", "px4_bridge") != "px4_bridge":
            continue
        if "armed" in values:
            ta.append(t)
            fa.append(values["armed"] == "true")
        if values.get("flying_mode"):
            modes.append(values["flying_mode"])
        lc = values.get("last_controls", "")
        try:
            c = [float(x) for x in lc.split()]
        except ValueError:
            c = []
        # actuator_control: 8 controls, throttle 4th; attitude: q (4) + thrust; rates: 3 + thrust
        idx = {8: 3, 5: 4, 4: 3}.get(len(c))
        if idx is not None and math.isfinite(c[idx]):
            tt.append(t)
            thr.append(c[idx])
    return (np.array(ta), np.array(fa, dtype=bool)), modes, (np.array(tt), np.array(thr))


def calibrate_bag(bag, vehicle=None, *, source: str = "auto", criteria: HoverCriteria = HoverCriteria(),
                  ground_z_ned: float | None = None) -> ThrustCalibration:
    """Read ``bag`` (rosbag2 directory or file) and estimate the thrust scale of ``vehicle``
    (a :class:`morpho_model.vehicle.Vehicle`, the file the bag was flown with; default the
    shipped one). FileNotFoundError / ValueError for an unreadable bag; CalibrationError
    when the bag lacks what the estimate needs."""
    from morpho_model.vehicle import load_vehicle
    from morpho_msgs_py import convert
    from morpho_mavlink_bridge.scaling import ActuatorScaling

    from .bags import read_topics
    from .flight_data import load_flight

    if source not in ("auto", "wrench", "attitude"):
        raise ValueError(f"source must be auto, wrench or attitude, got {source!r}")
    vehicle = vehicle if vehicle is not None else load_vehicle()
    flight = load_flight(bag)
    odo = flight.odometry
    if len(odo) < 2:
        have = ", ".join(sorted(flight.topics)) or "none"
        raise CalibrationError(f"{bag}: no {_ODOM} messages (topics: {have}); record it (docs/rosbags.md)")
    armed, modes, (t_thr, thr) = _status_series(flight)
    mode = modes[-1] if modes else ""
    if source == "auto":
        if mode == "actuator_control":
            source = "wrench"
        elif mode in ("attitude", "attitude_rates", "rates_scheduled"):
            source = "attitude"
        else:
            source = "wrench" if flight.topics.get(_WRENCH, {}).get("count") else "attitude"
    topic = _WRENCH if source == "wrench" else _ATT_SP
    msgs = read_topics(bag, [topic])[topic]
    ts, vals = [], []
    for rec in msgs:
        try:
            if source == "wrench":
                t, T, _ = convert.wrench_from_msg(rec.msg)
                ts.append(t)
                vals.append(T)
            else:
                sp = convert.attitude_setpoint_from_msg(rec.msg)
                ts.append(sp.t)
                vals.append(sp.f_des_over_m_ned)
        except convert.NonFiniteMessage:
            continue
    if len(ts) < 2:
        raise CalibrationError(f"{bag}: no {topic} messages (the {source} thrust source"
                               + (f", bridge flew {mode}" if mode else "") + "); record it (docs/rosbags.md)")
    if source == "wrench":
        t_T, T = np.asarray(ts), np.asarray(vals)
    else:
        t_T, T = thrust_from_attitude_setpoints(ts, vals, odo.t, odo.values["quat_xyzw"], vehicle.mass_kg)
    fold = flight.fold_state
    cal = estimate_thrust_scale(
        odo.t, odo.values["pos_ned"], odo.values["vel_ned"], odo.values["quat_xyzw"], t_T, T,
        mass_kg=vehicle.mass_kg, gravity_mps2=vehicle.gravity_mps2,
        prior_scale=float(vehicle.rotors.thrust_scale), armed=armed if len(armed[0]) else None,
        alpha=(fold.t, fold.values["alpha_rad"]) if len(fold) else None, criteria=criteria,
        ground_z_ned=ground_z_ned, thrust_source=topic)
    cal.bag, cal.vehicle = str(bag), str(vehicle.source)
    cal.mpc_thr_hover = ActuatorScaling(_with_scale(vehicle, cal.thrust_scale)).hover_throttle
    if len(t_thr):
        inside = np.zeros(len(t_thr), dtype=bool)
        for a, b in cal.segments:
            inside |= (t_thr >= a) & (t_thr <= b)
        if np.any(inside):
            cal.recorded_throttle = float(np.median(thr[inside]))
    return cal


def _with_scale(vehicle, k: float):
    from dataclasses import replace

    return replace(vehicle, rotors=replace(vehicle.rotors, thrust_scale=float(k)))


# --- the vehicle file ---------------------------------------------------------------------------

def write_calibrated_vehicle(src, out, cal: ThrustCalibration) -> Path:
    """A copy of vehicle file ``src`` at ``out`` with ``rotors.thrust_scale`` set (comments and
    layout kept; an existing thrust_scale line is replaced), validated by loading it back."""
    from morpho_model.vehicle import load_vehicle

    src, out = Path(src), Path(out)
    text = src.read_text(encoding="utf-8")
    k = round(cal.thrust_scale, 4)
    note = (f"# morpho calibrate thrust {Path(cal.bag).name or cal.bag} ({date.today().isoformat()}): "
            f"+-{cal.std_error:.4f} (1 sigma), {cal.n_windows} windows over {cal.hover_s:.1f} s; "
            f"MPC_THR_HOVER {cal.mpc_thr_hover:.4f}")
    lines = text.splitlines()
    head = next((i for i, ln in enumerate(lines) if re.match(r"^rotors:\s*(#.*)?$", ln)), None)
    if head is None:
        raise CalibrationError(f"{src}: no block-style 'rotors:' mapping to add thrust_scale to")
    end, indent, existing = len(lines), None, None
    for i in range(head + 1, len(lines)):
        ln = lines[i]
        if not ln.strip() or ln.lstrip().startswith("#"):
            continue
        if not ln[0].isspace():          # the next top-level key ends the block
            end = i
            break
        if indent is None:
            indent = ln[:len(ln) - len(ln.lstrip())]
        if re.match(r"^\s+thrust_scale\s*:", ln):
            existing = i
    if indent is None:
        raise CalibrationError(f"{src}: the 'rotors:' mapping is empty")
    entry = f"{indent}thrust_scale: {k:.4f}            {note}"
    if existing is not None:
        lines[existing] = entry
    else:
        last = max(i for i in range(head + 1, end) if lines[i].strip() and not lines[i].lstrip().startswith("#"))
        lines.insert(last + 1, entry)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n", encoding="utf-8")
    v = load_vehicle(out)                # the same validation as every vehicle file
    if abs(v.rotors.thrust_scale - k) > 1e-12:
        raise CalibrationError(f"{out}: rotors.thrust_scale reads back as {v.rotors.thrust_scale}, not {k}")
    return out


# --- CLI ------------------------------------------------------------------------------------------

EPILOG = """how to fly the calibration hover (docs/first-flight.md, "Thrust calibration"):
  record a bag of a hover of at least 10 s at about 1 m, unfolded, with a charged battery
  (ros2 bag record -s mcap /morpho/odometry /morpho/wrench/setpoint /morpho/attitude/setpoint
   /morpho/px4/status /morpho/fold/state), then

  morpho calibrate thrust BAG                         print the estimate
  morpho calibrate thrust BAG --out vehicle_cal.yaml  and write a calibrated copy of the vehicle
  morpho run --bench --vehicle vehicle_cal.yaml ...   fly with it (bridge: rotors.thrust_scale)

The estimate k is real thrust / modelled thrust for the same command, relative to the vehicle
file's mass (weigh the vehicle first). A bag flown with an already calibrated file
(--vehicle) gives the new k directly. Exit codes: 0 ok, 2 bad input (bag, topics, no hover).
"""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="morpho calibrate", formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Calibrate the vehicle from a flight bag. 'thrust': the thrust scale "
                    "(rotors.thrust_scale: real thrust per command / the vehicle file's motor model) "
                    "and PX4's hover throttle MPC_THR_HOVER, from a steady hover.",
        epilog=EPILOG)
    sub = p.add_subparsers(dest="what", metavar="thrust")
    t = sub.add_parser("thrust", formatter_class=argparse.RawDescriptionHelpFormatter, epilog=EPILOG,
                       help="thrust scale and MPC_THR_HOVER from a hover bag",
                       description="Estimate rotors.thrust_scale and MPC_THR_HOVER from a hover bag: "
                                   "commanded thrust vs weight corrected by the measured vertical "
                                   "acceleration, median over the steady hover.")
    t.add_argument("bag", metavar="BAG", help="rosbag2 directory (or .mcap / .db3) of the hover flight")
    t.add_argument("--vehicle", metavar="FILE", type=Path,
                   help="vehicle file the bag was flown with (default: the shipped MorphoCopter 4-2); "
                        "its mass and thrust_scale are the estimate's reference")
    t.add_argument("--out", "-o", metavar="FILE", type=Path,
                   help="write a copy of the vehicle file with rotors.thrust_scale set (not the "
                        "--vehicle file itself)")
    t.add_argument("--source", choices=("auto", "wrench", "attitude"), default="auto",
                   help="commanded thrust from /morpho/wrench/setpoint or /morpho/attitude/setpoint "
                        "(eq. 24); auto: what the bridge flew (default)")
    d = HoverCriteria()
    t.add_argument("--min-height", type=float, default=d.min_height_m, metavar="M",
                   help=f"hover at least this high above the lowest point flown (default {d.min_height_m})")
    t.add_argument("--ground-z", type=float, default=None, metavar="Z",
                   help="the ground's z (NED, m) if the bag does not start or end on it")
    t.add_argument("--max-speed", type=float, default=d.max_speed_mps, metavar="MPS",
                   help=f"hover speed limit (default {d.max_speed_mps})")
    t.add_argument("--max-tilt", type=float, default=math.degrees(d.max_tilt_rad), metavar="DEG",
                   help=f"hover tilt limit (default {math.degrees(d.max_tilt_rad):g})")
    t.add_argument("--trim", type=float, default=d.trim_s, metavar="S",
                   help=f"cut from both ends of each hover stretch (default {d.trim_s})")
    t.add_argument("--min-hover", type=float, default=d.min_hover_s, metavar="S",
                   help=f"hover needed after trimming (default {d.min_hover_s})")
    t.add_argument("--json", action="store_true", help="print the result as one JSON object")
    return p


def _fail(msg: str) -> int:
    print(f"morpho calibrate: error: {msg}", file=sys.stderr)
    return 2


def _report(cal: ThrustCalibration) -> str:
    segs = ", ".join(f"{a:.1f}-{b:.1f} s" for a, b in cal.segments)
    lines = [f"bag {cal.bag}: hover {cal.hover_s:.1f} s ({segs}), {cal.n_windows} windows, thrust from "
             f"{cal.thrust_source}, mean T {cal.mean_thrust_n:.2f} N, tilt {cal.mean_tilt_deg:.1f} deg",
             f"thrust_scale {cal.thrust_scale:.4f} +- {cal.std_error:.4f} (1 sigma; one window "
             f"+- {cal.spread:.4f}); flown with {cal.prior_scale:g}: real/model thrust {cal.ratio:.4f}",
             f"MPC_THR_HOVER {cal.mpc_thr_hover:.4f} (calibrated map)"
             + (f"; the bridge sent {cal.recorded_throttle:.4f} in the hover" if cal.recorded_throttle is not None
                else "")]
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)
    if args.what != "thrust":
        return _fail("say what to calibrate: morpho calibrate thrust BAG (see --help)")
    from morpho_model.config import ConfigError
    from morpho_model.vehicle import load_vehicle

    for name, x in (("--min-height", args.min_height), ("--max-speed", args.max_speed),
                    ("--max-tilt", args.max_tilt), ("--trim", args.trim), ("--min-hover", args.min_hover)):
        if not (math.isfinite(x) and x >= 0):
            return _fail(f"{name} must be a finite number >= 0, got {x}")
    if args.ground_z is not None and not math.isfinite(args.ground_z):
        return _fail(f"--ground-z must be finite, got {args.ground_z}")
    try:
        crit = HoverCriteria(min_height_m=args.min_height, max_speed_mps=args.max_speed,
                             max_tilt_rad=math.radians(args.max_tilt), trim_s=args.trim,
                             min_hover_s=args.min_hover)
    except ValueError as exc:
        return _fail(str(exc))
    try:
        vehicle = load_vehicle(args.vehicle)
    except (ConfigError, OSError) as exc:
        return _fail(str(exc))
    if args.out is not None and args.out.resolve() == Path(vehicle.source).resolve():
        return _fail(f"--out {args.out} is the vehicle file itself: write a copy")
    try:
        cal = calibrate_bag(args.bag, vehicle, source=args.source, criteria=crit, ground_z_ned=args.ground_z)
    except (CalibrationError, FileNotFoundError, ValueError) as exc:
        return _fail(" ".join(str(exc).split()))
    written = None
    if args.out is not None:
        try:
            written = write_calibrated_vehicle(vehicle.source, args.out, cal)
        except (CalibrationError, ConfigError, OSError) as exc:
            return _fail(" ".join(str(exc).split()))
    if args.json:
        d = cal.to_dict()
        d["written"] = None if written is None else str(written)
        print(json.dumps(d, indent=2))
    else:
        print(_report(cal))
        if written is not None:
            print(f"wrote {written} (rotors.thrust_scale {round(cal.thrust_scale, 4):.4f}); fly it with "
                  f"--vehicle {written}, set MPC_THR_HOVER {cal.mpc_thr_hover:.4f} in PX4")
        else:
            print("(no file written: --out FILE writes a calibrated copy of the vehicle file)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
