"""The design report of a vehicle file: everything section II of the paper derives.

:func:`design_report` returns plain data (JSON-ready); :func:`format_report` renders it
for people; :func:`write_plots` draws the figures. Pure; no rclpy.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from . import linkage as lk
from .effectiveness import AXES, effectiveness_report
from .footprint import alpha_for_width, length_m, width_m, width_summary
from .geometry import adaptation_factors
from .tilt import tilt_design
from .vehicle import Vehicle

#: Alpha grid of the report: includes 0, the paper's 0.78 and pi/2.
ALPHA_GRID = (0.0, 0.2, 0.4, 0.6, 0.78, 1.0, 1.2, 1.4, math.pi / 2)


def _as_built_dict(linkage: lk.Linkage) -> dict:
    b = lk.as_built(linkage)
    return {"output_swing_deg": math.degrees(b.output_swing_rad),
            "input_range_deg": math.degrees(b.input_range_rad),
            "min_transmission_deg": math.degrees(b.min_transmission_rad),
            "max_transmission_deg": math.degrees(b.max_transmission_rad),
            "is_crank_rocker": bool(b.is_crank_rocker)}


def design_report(vehicle: Vehicle) -> dict:
    """All design figures of ``vehicle`` as one JSON-ready dict (see ``morpho design --json``)."""
    d = vehicle.linkage
    synth = lk.synthesize(d.a_m, d.c_m, d.input_range_rad, d.output_range_rad)
    published = None
    if d.published_b_m is not None and d.published_d_m is not None:
        published = lk.Linkage.from_lengths(d.a_m, d.published_b_m, d.c_m, d.published_d_m)
    fitted = vehicle.linkage.mechanism()
    adaptation = []
    for a in ALPHA_GRID:
        k_roll, k_pitch = adaptation_factors(a, vehicle)
        _, k_pitch_printed = adaptation_factors(a, vehicle, pitch="paper")
        adaptation.append({"alpha_rad": a, "k_roll": float(k_roll), "k_pitch": float(k_pitch),
                           "k_pitch_eq7_as_printed": float(k_pitch_printed)})
    effectiveness = []
    for a in np.linspace(vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad, 7):
        r = effectiveness_report(float(a), vehicle)
        effectiveness.append({"alpha_rad": float(a), "rank": r.rank,
                              "condition_number": r.condition_number,
                              "attainable_torque_nm": dict(zip(AXES, r.attainable_torque_nm)),
                              "roll_without_tilt_nm_per_n": r.roll_without_tilt_nm_per_n})
    w = width_summary(vehicle)
    gaps = []
    for gap_mm in (468.0, 330.0, 200.0, 120.0):
        try:
            need = alpha_for_width(gap_mm / 1000.0, vehicle, margin_m=0.02)
            gaps.append({"gap_mm": gap_mm, "margin_mm": 20.0, "alpha_rad": need})
        except ValueError as exc:
            gaps.append({"gap_mm": gap_mm, "margin_mm": 20.0, "alpha_rad": None, "error": str(exc)})
    return {
        "vehicle": vehicle.name,
        "source": vehicle.source,
        "tilt_design": [vars(tilt_design(f, vehicle)) for f in (1.0, 0.5)],
        "motor_tilt_deg": math.degrees(vehicle.geometry.motor_tilt_rad),
        "adaptation": adaptation,
        "width": {"alpha0_mm": w.alpha0_mm, "folded_mm": w.folded_mm,
                  "reduction_pct": w.reduction_pct, "folded_length_mm": w.folded_length_mm},
        "gaps": gaps,
        "linkage": {
            "synthesis": {"a_mm": synth.a_m * 1e3, "b_mm": synth.b_m * 1e3,
                          "c_mm": synth.c_m * 1e3, "d_mm": synth.d_m * 1e3},
            "as_built": _as_built_dict(published if published is not None else fitted),
            "as_built_of": "published dimensions" if published is not None else "vehicle file",
            "published": None if published is None else {
                "b_mm": published.b_m * 1e3, "d_mm": published.d_m * 1e3},
            "vehicle_file": dict({"b_mm": fitted.b_m * 1e3, "d_mm": fitted.d_m * 1e3},
                                 **_as_built_dict(fitted)),
        },
        "effectiveness": effectiveness,
    }


def format_report(r: dict) -> str:
    """Human-readable rendering of :func:`design_report`."""
    out = [f"MorphoCopter design report: {r['vehicle']}  ({r['source']})", ""]
    out.append("Motor tilt (eq. 8-10)")
    for t in r["tilt_design"]:
        out.append(f"  roll agility folded/unfolded = {t['roll_fraction']:.2f}: delta = "
                   f"{t['delta_deg']:.2f} deg, upward thrust {100 * t['upward_thrust_fraction']:.2f} %")
    out.append(f"  built with delta = {r['motor_tilt_deg']:.2f} deg")
    out += ["", "Gain adaptation (eq. 25), relative to alpha = 0",
            "  alpha [rad]   k_roll   k_pitch   (k_pitch with eq. 7 as printed)"]
    for a in r["adaptation"]:
        out.append(f"  {a['alpha_rad']:10.3f}  {a['k_roll']:7.3f}  {a['k_pitch']:8.3f}   ({a['k_pitch_eq7_as_printed']:.3f})")
    w = r["width"]
    out += ["", "Width", f"  {w['alpha0_mm']:.1f} mm at alpha = 0 -> {w['folded_mm']:.1f} mm folded "
            f"({w['reduction_pct']:.2f} % narrower); folded length {w['folded_length_mm']:.1f} mm"]
    for g in r["gaps"]:
        if g["alpha_rad"] is None:
            out.append(f"  gap {g['gap_mm']:.0f} mm: {g['error']}")
        else:
            out.append(f"  gap {g['gap_mm']:.0f} mm (+-{g['margin_mm']:.0f} mm margin): fold to alpha >= {g['alpha_rad']:.3f} rad")
    lk_ = r["linkage"]
    s = lk_["synthesis"]
    out += ["", "Four-bar linkage",
            f"  synthesis (160 deg in, 90 deg out): a = {s['a_mm']:.2f}, b = {s['b_mm']:.2f}, "
            f"c = {s['c_mm']:.2f}, d = {s['d_mm']:.2f} mm"]
    ab = lk_["as_built"]
    label = lk_["as_built_of"]
    if lk_["published"]:
        label += f" (b = {lk_['published']['b_mm']:.2f}, d = {lk_['published']['d_mm']:.2f} mm)"
    out.append(f"  as built, {label}: output swing {ab['output_swing_deg']:.2f} deg, input range "
               f"{ab['input_range_deg']:.2f} deg, transmission {ab['min_transmission_deg']:.1f}-"
               f"{ab['max_transmission_deg']:.1f} deg")
    vf = lk_["vehicle_file"]
    out.append(f"  vehicle file (b = {vf['b_mm']:.2f}, d = {vf['d_mm']:.2f} mm): swing "
               f"{vf['output_swing_deg']:.2f} deg, input {vf['input_range_deg']:.2f} deg")
    out += ["", "Control effectiveness B(alpha) at hover thrust",
            "  alpha [rad]  rank  cond(B)   max roll / pitch / yaw torque [N m]   roll/N without tilt"]
    for e in r["effectiveness"]:
        t = e["attainable_torque_nm"]
        out.append(f"  {e['alpha_rad']:10.3f}  {e['rank']:4d}  {e['condition_number']:7.2f}   "
                   f"{t['roll']:6.3f} / {t['pitch']:6.3f} / {t['yaw']:6.3f}"
                   f"                {e['roll_without_tilt_nm_per_n']:.4f}")
    return "\n".join(out)


def write_plots(vehicle: Vehicle, out_dir: str | Path) -> list[Path]:
    """Adaptation factors, width and length, and linkage input -> output; returns the PNGs."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    alphas = np.linspace(vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad, 200)
    k = np.array([adaptation_factors(a, vehicle) for a in alphas])
    k_printed = np.array([adaptation_factors(a, vehicle, pitch="paper")[1] for a in alphas])
    paths = []

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(alphas, k[:, 0], label="roll  k_roll(alpha)")
    ax.plot(alphas, k[:, 1], label="pitch k_pitch(alpha)")
    ax.plot(alphas, k_printed, "--", color="gray", label="pitch, eq. (7) as printed")
    ax.axhline(1.0, color="k", lw=0.5)
    ax.set_xlabel("joint angle alpha [rad]")
    ax.set_ylabel("gain multiplier (eq. 25)")
    ax.set_title("Adaptive gain tuning")
    ax.legend()
    ax.grid(alpha=0.3)
    paths.append(out / "adaptation.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(alphas, width_m(alphas, vehicle) * 1e3, label="width")
    ax.plot(alphas, length_m(alphas, vehicle) * 1e3, label="length")
    ax.set_xlabel("joint angle alpha [rad]")
    ax.set_ylabel("[mm]")
    ax.set_title("Footprint vs fold")
    ax.legend()
    ax.grid(alpha=0.3)
    paths.append(out / "width.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 4))
    d = vehicle.linkage
    mechs = [("vehicle file", vehicle.linkage.mechanism())]
    if d.published_b_m is not None:
        mechs.append(("published", lk.Linkage.from_lengths(d.a_m, d.published_b_m, d.c_m, d.published_d_m)))
    for label, m in mechs:
        servo = np.linspace(0.0, m.input_range_rad, 300)
        ax.plot(np.degrees(servo), np.degrees(lk.forward(m, servo)), label=f"{label} (b={m.b_m*1e3:.2f}, d={m.d_m*1e3:.2f} mm)")
    ax.axhline(90.0, color="k", lw=0.5)
    ax.set_xlabel("servo angle from alpha = 0 [deg]")
    ax.set_ylabel("alpha [deg]")
    ax.set_title("Four-bar linkage: input -> output")
    ax.legend()
    ax.grid(alpha=0.3)
    paths.append(out / "linkage.png")
    fig.tight_layout()
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths
