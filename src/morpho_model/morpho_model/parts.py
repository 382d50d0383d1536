"""The vehicle's parts at a fold angle: arms, rotors, footprint outline, part frames. Pure numpy.

What a picture of the folding vehicle needs (the visualizer's markers, the recorder's
transforms, ``morpho bag animate``), from the same geometry the controller flies with
(:mod:`morpho_model.geometry`). Everything is in the paper's body frame: FRD, x on the
arms' midline, origin at the joint (the C.O.M.). ENU/FLU for ROS tools is made at the edge
(``morpho_msgs_py.frames`` / ``morpho_msgs_py.viz``), never here.

Part frames (each FRD-style: x along the part, z down), relative to the body:

* ``upper_arm``: x from the joint toward rotor 0 (front-right at alpha = 0), i.e. the body
  frame yawed by +A (A = pi/4 - alpha/2), origin on the joint axis at the upper rotor plane
  (``geometry.rotor_z_upper_m``). Rotors 0 and 1 sit at x = +l and -l of it.
* ``lower_arm``: x toward rotor 2 (front-left), yawed by -A, origin at the lower rotor plane.
* ``fc``: the flight controller, on the lower arm: the body frame yawed by +alpha/2
  (paper eq. 18 / 22, ``morpho_model.frames``), at the lower arm's origin (the vehicle
  file gives no offset of the board from the joint). It is fixed to the lower arm: yawed
  +pi/4 from it at every alpha.

Rotor frames ``rotor_<i>`` are fixed to their arm: at (s_i l, 0, 0) of it, z along minus the
thrust axis (the thrust is tilted inward along the arm by ``motor_tilt``:
:func:`morpho_model.geometry.rotor_thrust_axes_frd`), i.e. rotated about the arm's y by
s_i delta (s_i = ``ROTOR_ARM_SIGN``).

The footprint is the outline of the four envelope discs' convex hull: a rectangle of
2 l cos A by 2 l sin A (the hubs) grown by the disc radius D/2 -- so its extent across body y
is :func:`morpho_model.footprint.width_m` (447 mm at alpha = 0, 138 mm at pi/2) and along x
:func:`morpho_model.footprint.length_m`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .footprint import length_m, width_m
from .geometry import ROTOR_ARM_SIGN, ROTOR_ON_UPPER, arm_angle_A, rotor_positions_frd, rotor_thrust_axes_frd
from .vehicle import Vehicle

UPPER_ARM, LOWER_ARM, FC = "upper_arm", "lower_arm", "fc"
#: the parts whose pose relative to the body changes with alpha
MOVING_PARTS = (UPPER_ARM, LOWER_ARM, FC)
ROTOR_FRAMES = tuple(f"rotor_{i}" for i in range(4))


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class PartPose:
    """A part frame relative to its parent: ``R`` maps the part's axes into the parent's
    (v_parent = R v_part + origin), ``origin`` in the parent [m]. Both frames FRD-style."""

    R: np.ndarray
    origin: np.ndarray


def part_poses_frd(alpha_rad: float, vehicle: Vehicle) -> dict[str, PartPose]:
    """{upper_arm, lower_arm, fc}: their poses in the body frame at fold angle ``alpha_rad``."""
    alpha = float(alpha_rad)
    A = float(arm_angle_A(alpha))
    g = vehicle.geometry
    upper = np.array([0.0, 0.0, g.rotor_z_upper_m])
    lower = np.array([0.0, 0.0, g.rotor_z_lower_m])
    return {UPPER_ARM: PartPose(rot_z(A), upper),
            LOWER_ARM: PartPose(rot_z(-A), lower),
            FC: PartPose(rot_z(0.5 * alpha), lower.copy())}


def rotor_mounts_frd(vehicle: Vehicle) -> dict[str, tuple[str, PartPose]]:
    """{rotor_i: (arm frame, pose in it)}: fixed, independent of alpha."""
    l, d = vehicle.geometry.arm_length_m, vehicle.geometry.motor_tilt_rad
    out = {}
    for i, name in enumerate(ROTOR_FRAMES):
        s = float(ROTOR_ARM_SIGN[i])
        out[name] = (UPPER_ARM if ROTOR_ON_UPPER[i] else LOWER_ARM,
                     PartPose(rot_y(s * d), np.array([s * l, 0.0, 0.0])))
    return out


def footprint_outline_frd(alpha_rad: float, vehicle: Vehicle, points_per_arc: int = 8) -> np.ndarray:
    """Outline (N, 2) of the footprint in the body x-y plane (FRD), an open ring.

    The convex hull of the four envelope discs: four quarter arcs of radius D/2 about the
    hub rectangle's corners (+-l cos A, +-l sin A), ``points_per_arc`` + 1 points each,
    starting at the front-right corner and going round through the rear-right (clockwise
    seen from above: FRD's positive yaw sense). Folded flat (A = 0) it is a stadium.
    """
    if points_per_arc < 1:
        raise ValueError(f"points_per_arc must be >= 1, got {points_per_arc}")
    A = float(arm_angle_A(alpha_rad))
    l = vehicle.geometry.arm_length_m
    r = 0.5 * vehicle.geometry.footprint_diameter_m
    hx, hy = l * math.cos(A), abs(l * math.sin(A))
    pts = []
    # corner centre and the arc's start angle (measured in body x-y from +x toward +y)
    for (cx, cy), start in (((hx, hy), 0.0), ((-hx, hy), 0.5 * math.pi),
                            ((-hx, -hy), math.pi), ((hx, -hy), 1.5 * math.pi)):
        for k in range(points_per_arc + 1):
            th = start + 0.5 * math.pi * k / points_per_arc
            pts.append((cx + r * math.cos(th), cy + r * math.sin(th)))
    return np.array(pts)


def footprint_outline_ned(pos_ned, yaw_rad: float, alpha_rad: float, vehicle: Vehicle,
                          points_per_arc: int = 8) -> np.ndarray:
    """The level vehicle's footprint outline (N, 2) in the map_ned horizontal plane (north, east)."""
    body = footprint_outline_frd(alpha_rad, vehicle, points_per_arc)
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    p = np.asarray(pos_ned, dtype=float)
    return np.column_stack([p[0] + c * body[:, 0] - s * body[:, 1], p[1] + s * body[:, 0] + c * body[:, 1]])


@dataclass(frozen=True)
class VehicleShape:
    """Everything a picture of the vehicle needs at one fold angle, in body FRD [m, rad]."""

    alpha_rad: float
    arms_frd: np.ndarray          # (2, 2, 3): upper arm (rotor 1 -> rotor 0), lower arm (rotor 3 -> rotor 2)
    rotor_pos_frd: np.ndarray     # (4, 3) hub positions
    rotor_axis_frd: np.ndarray    # (4, 3) unit thrust directions (up and inward)
    rotor_R_frd: np.ndarray       # (4, 3, 3) rotor frames (z = minus the thrust axis) in the body
    prop_radius_m: float
    envelope_radius_m: float
    outline_frd: np.ndarray       # (N, 2) footprint outline, body x-y plane
    width_m: float
    length_m: float
    parts: dict                   # {upper_arm, lower_arm, fc: PartPose}


def vehicle_shape(alpha_rad: float, vehicle: Vehicle, points_per_arc: int = 8) -> VehicleShape:
    """The :class:`VehicleShape` at fold angle ``alpha_rad``."""
    alpha = float(alpha_rad)
    if not math.isfinite(alpha):
        raise ValueError(f"alpha must be finite, got {alpha_rad!r}")
    hubs = rotor_positions_frd(alpha, vehicle)
    parts = part_poses_frd(alpha, vehicle)
    mounts = rotor_mounts_frd(vehicle)
    rotor_R = np.stack([parts[arm].R @ pose.R for arm, pose in (mounts[n] for n in ROTOR_FRAMES)])
    g = vehicle.geometry
    return VehicleShape(
        alpha_rad=alpha, arms_frd=np.stack([hubs[[1, 0]], hubs[[3, 2]]]), rotor_pos_frd=hubs,
        rotor_axis_frd=rotor_thrust_axes_frd(alpha, vehicle), rotor_R_frd=rotor_R,
        prop_radius_m=0.5 * g.prop_diameter_m, envelope_radius_m=0.5 * g.footprint_diameter_m,
        outline_frd=footprint_outline_frd(alpha, vehicle, points_per_arc),
        width_m=float(width_m(alpha, vehicle)), length_m=float(length_m(alpha, vehicle)), parts=parts)


__all__ = ["FC", "LOWER_ARM", "MOVING_PARTS", "PartPose", "ROTOR_FRAMES", "UPPER_ARM", "VehicleShape",
           "footprint_outline_frd", "footprint_outline_ned", "part_poses_frd", "rotor_mounts_frd",
           "vehicle_shape"]
