"""What RViz2 and Foxglove show: markers of the folding vehicle, the world and the path, and
the transforms of the vehicle's frames. The edge of the stack toward ROS viewers.

Everything leaves here in ROS's conventions (REP-103/105): the fixed frame ``map`` is ENU,
``base_link`` and its children are FLU. What comes in is the stack's own: positions and
attitudes in ``map_ned`` / body FRD, and the vehicle's parts from
:func:`morpho_model.parts.vehicle_shape` (body FRD); the conversions are those of
:mod:`morpho_msgs_py.frames` (this module has no axis swaps of its own).

Frames (:func:`body_transform`, :func:`part_transforms`, :func:`static_transforms`)::

    map (ENU) ── map_ned                                   static
     └─ base_link (FLU, midline body) ── base_link_frd     static
         ├─ upper_arm ── rotor_0, rotor_1                  arm: at alpha; rotors: static
         ├─ lower_arm ── rotor_2, rotor_3
         └─ fc (flight controller) ── imu_frd              fc: at alpha; imu_frd: static

so every frame id the stack's messages carry (``map_ned``, ``base_link_frd``, ``imu_frd``)
resolves in a viewer. Markers are stamped in ``map`` with poses of their own (no transform
lookup needed: they show live even where nothing broadcasts ``/tf``); the vehicle's point
markers carry the body pose and body-frame (FLU) points.

Message classes come from their packages (visualization_msgs, geometry_msgs, std_msgs); no
rclpy import. The vehicle's markers are built once and updated in place
(:class:`VehicleMarkers`): per update a few poses and a label, the point lists only when
the fold angle changed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Point, TransformStamped
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from . import frames
from .convert import _set_stamp
from .topics import FRAME_BASE_LINK_FRD, FRAME_IMU_FRD, FRAME_MAP_NED

FRAME_MAP = "map"
FRAME_BASE_LINK = "base_link"
FRAME_UPPER_ARM, FRAME_LOWER_ARM, FRAME_FC = "upper_arm", "lower_arm", "fc"
ROTOR_FRAMES = tuple(f"rotor_{i}" for i in range(4))

#: marker namespaces (ns) of the vehicle, world, path and trail arrays
NS_ARMS, NS_ROTORS, NS_FOOTPRINT, NS_BODY, NS_LABEL, NS_SETPOINT = (
    "arms", "rotors", "footprint", "body", "label", "setpoint")
NS_WALLS, NS_WALL_NAMES, NS_BOUNDS, NS_START_GOAL = "walls", "wall_names", "bounds", "start_goal"
NS_PATH, NS_WAYPOINTS, NS_PATH_FOOTPRINTS, NS_TRAIL = "path", "waypoints", "path_footprints", "trail"

_ROT_X_PI = (1.0, 0.0, 0.0, 0.0)                          # FLU <-> FRD: 180 deg about x
_MAP_NED_IN_MAP = tuple(frames.matrix_to_quat(frames.NED_FROM_ENU).tolist())   # 180 deg about (1, 1, 0)


def _rgba(r, g, b, a) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


COLOR_UPPER_ARM = (0.20, 0.45, 0.85, 1.0)
COLOR_LOWER_ARM = (0.95, 0.55, 0.10, 1.0)
COLOR_ROTOR_FRONT = (0.85, 0.15, 0.15, 0.55)
COLOR_ROTOR_REAR = (0.25, 0.25, 0.25, 0.55)
COLOR_FOOTPRINT = (0.10, 0.75, 0.25, 1.0)
COLOR_WALL = (0.80, 0.25, 0.20, 0.45)
COLOR_BOUNDS = (0.80, 0.25, 0.20, 1.0)
COLOR_PATH = (0.20, 0.40, 0.90, 0.9)
COLOR_PATH_FOOTPRINT = (0.20, 0.40, 0.90, 0.35)
COLOR_TRAIL = (0.95, 0.60, 0.05, 1.0)


# --- transforms ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Tf:
    """One transform parent -> child (ROS's convention: the child's pose in the parent)."""

    parent: str
    child: str
    translation: tuple      # (x, y, z) [m]
    rotation: tuple         # quaternion (x, y, z, w)


def _tf(parent: str, child: str, R, t) -> Tf:
    return Tf(parent, child, tuple(float(v) for v in t), tuple(frames.matrix_to_quat(R).tolist()))


def body_transform(pos_ned, quat_ned_frd) -> Tf:
    """map -> base_link (ENU / FLU) from the stack's odometry pose (map_ned / base_link_frd)."""
    p = frames.position_from_ned(pos_ned, "enu")
    q = frames.quat_from_ned_frd(quat_ned_frd, "enu")
    return Tf(FRAME_MAP, FRAME_BASE_LINK, tuple(p.tolist()), tuple(q.tolist()))


def part_transforms(shape) -> list[Tf]:
    """base_link -> upper_arm, lower_arm, fc at the shape's fold angle (FLU-style frames).

    ``shape``: a :class:`morpho_model.parts.VehicleShape`, or its ``parts`` alone
    (:func:`morpho_model.parts.part_poses_frd`: FRD-style poses).
    """
    parts = getattr(shape, "parts", shape)
    out = []
    for child, pose in parts.items():      # the model's part names are the frame ids
        R, t = frames.body_pose_frd_to_flu(pose.R, pose.origin)
        out.append(_tf(FRAME_BASE_LINK, child, R, t))
    return out


def static_transforms(rotor_mounts) -> list[Tf]:
    """The fixed transforms: map -> map_ned, base_link -> base_link_frd, fc -> imu_frd and
    each arm -> its rotors (``rotor_mounts``: :func:`morpho_model.parts.rotor_mounts_frd`)."""
    out = [Tf(FRAME_MAP, FRAME_MAP_NED, (0.0, 0.0, 0.0), _MAP_NED_IN_MAP),
           Tf(FRAME_BASE_LINK, FRAME_BASE_LINK_FRD, (0.0, 0.0, 0.0), _ROT_X_PI),
           Tf(FRAME_FC, FRAME_IMU_FRD, (0.0, 0.0, 0.0), _ROT_X_PI)]
    for child, (arm, pose) in rotor_mounts.items():
        R, t = frames.body_pose_frd_to_flu(pose.R, pose.origin)
        out.append(_tf(arm, child, R, t))
    return out


def transform_stamped(t: float, tf: Tf) -> TransformStamped:
    """geometry_msgs/TransformStamped of ``tf`` at time ``t`` (what a tf2 broadcaster sends)."""
    msg = TransformStamped()
    _set_stamp(msg.header.stamp, t)
    msg.header.frame_id = tf.parent
    msg.child_frame_id = tf.child
    tr, rot = msg.transform.translation, msg.transform.rotation
    tr.x, tr.y, tr.z = tf.translation
    rot.x, rot.y, rot.z, rot.w = tf.rotation
    return msg


# --- markers: helpers ----------------------------------------------------------------------------

def _marker(ns: str, mid: int, mtype: int, color, scale=(1.0, 1.0, 1.0)) -> Marker:
    m = Marker()
    m.header.frame_id = FRAME_MAP
    m.ns, m.id, m.type, m.action = ns, int(mid), int(mtype), Marker.ADD
    m.scale.x, m.scale.y, m.scale.z = (float(v) for v in scale)
    m.color = _rgba(*color)
    m.pose.orientation.w = 1.0
    return m


def _points(xyz) -> list[Point]:
    return [Point(x=x, y=y, z=z) for x, y, z in np.asarray(xyz, dtype=float).reshape(-1, 3).tolist()]


def _enu_points(pos_ned) -> list[Point]:
    """Points in map (ENU) from an (N, 3) array of map_ned positions."""
    p = np.asarray(pos_ned, dtype=float).reshape(-1, 3)
    return _points(frames.position_from_ned(p.T, "enu").T) if len(p) else []


def _set_pose(m: Marker, p, q) -> None:
    pos, ori = m.pose.position, m.pose.orientation
    pos.x, pos.y, pos.z = p
    ori.x, ori.y, ori.z, ori.w = q


def _ring_segments(ring_xy, z: float) -> np.ndarray:
    """A closed ring (N, 2) as LINE_LIST vertex pairs (2N, 3) at height z."""
    ring = np.asarray(ring_xy, dtype=float)
    a, b = ring, np.roll(ring, -1, axis=0)
    seg = np.empty((2 * len(ring), 3))
    seg[0::2, :2], seg[1::2, :2] = a, b
    seg[:, 2] = z
    return seg


def _stamp_all(array: MarkerArray, t: float) -> MarkerArray:
    for m in array.markers:
        _set_stamp(m.header.stamp, t)
    return array


def delete_all() -> Marker:
    """A DELETEALL marker: put first in a latched array, it clears what an earlier run left."""
    m = Marker()
    m.header.frame_id = FRAME_MAP
    m.action = Marker.DELETEALL
    return m


# --- the vehicle ---------------------------------------------------------------------------------

class VehicleMarkers:
    """The vehicle's MarkerArray, built once and updated in place.

    * ``arms`` 0 (upper), 1 (lower): LINE_STRIP from rear to front rotor, body pose, FLU points;
    * ``rotors`` 0..3: CYLINDER propeller discs on the tilted rotor axes;
    * ``footprint`` 0: LINE_STRIP, the closed outline of the envelope discs' hull at the
      joint's height (its extent across y is the width at alpha);
    * ``body`` 0: a small CUBE at the joint; ``label`` 0: TEXT_VIEW_FACING with alpha and width;
    * ``setpoint`` 0: SPHERE at the trajectory setpoint (hidden, scale 0, until there is one).
    """

    def __init__(self, arm_width_m: float = 0.02, label_height_m: float = 0.35):
        self.label_height_m = float(label_height_m)
        self.arms = [_marker(NS_ARMS, 0, Marker.LINE_STRIP, COLOR_UPPER_ARM, (arm_width_m, 0, 0)),
                     _marker(NS_ARMS, 1, Marker.LINE_STRIP, COLOR_LOWER_ARM, (arm_width_m, 0, 0))]
        self.rotors = [_marker(NS_ROTORS, i, Marker.CYLINDER, COLOR_ROTOR_FRONT if i in (0, 2) else COLOR_ROTOR_REAR)
                       for i in range(4)]
        self.footprint = _marker(NS_FOOTPRINT, 0, Marker.LINE_STRIP, COLOR_FOOTPRINT, (0.006, 0, 0))
        self.body = _marker(NS_BODY, 0, Marker.CUBE, (0.15, 0.15, 0.15, 1.0), (0.08, 0.06, 0.04))
        self.label = _marker(NS_LABEL, 0, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0, 1.0), (0, 0, 0.08))
        self.setpoint = _marker(NS_SETPOINT, 0, Marker.SPHERE, (0.2, 0.4, 0.9, 0.8), (0.0, 0.0, 0.0))
        self.array = MarkerArray(markers=[*self.arms, *self.rotors, self.footprint, self.body, self.label,
                                          self.setpoint])
        self._shape = None
        self._rotor_flu: list[tuple[np.ndarray, np.ndarray]] = []

    def _set_shape(self, shape) -> None:
        F = frames.FRD_FROM_FLU
        for m, seg in zip(self.arms, shape.arms_frd):
            m.points = _points(seg @ F)                         # rows: F @ v
        ring = np.column_stack([shape.outline_frd, np.zeros(len(shape.outline_frd))]) @ F
        self.footprint.points = _points(np.vstack([ring, ring[:1]]))
        d = 2.0 * shape.prop_radius_m
        self._rotor_flu = []
        for m, R, p in zip(self.rotors, shape.rotor_R_frd, shape.rotor_pos_frd):
            m.scale.x, m.scale.y, m.scale.z = d, d, 0.01
            self._rotor_flu.append(frames.body_pose_frd_to_flu(R, p))
        self._label_text = (f"alpha {math.degrees(shape.alpha_rad):.1f} deg  "
                            f"width {1000 * shape.width_m:.0f} mm")
        self._shape = shape

    def update(self, t: float, pos_ned, quat_ned_frd, shape, setpoint_ned=None) -> MarkerArray:
        """The array for the vehicle at ``pos_ned`` / ``quat_ned_frd`` (odometry) folded as
        ``shape`` (:class:`morpho_model.parts.VehicleShape`), stamped ``t``."""
        if shape is not self._shape:
            self._set_shape(shape)
        body = body_transform(pos_ned, quat_ned_frd)
        p, q = body.translation, body.rotation
        R = frames.quat_to_matrix(np.array(q))
        pv = np.array(p)
        for m in (*self.arms, self.footprint, self.body):
            _set_pose(m, p, q)
        for m, (R_r, t_r) in zip(self.rotors, self._rotor_flu):
            _set_pose(m, (pv + R @ t_r).tolist(), frames.matrix_to_quat(R @ R_r).tolist())
        _set_pose(self.label, (p[0], p[1], p[2] + self.label_height_m), (0.0, 0.0, 0.0, 1.0))
        self.label.text = self._label_text
        if setpoint_ned is not None:
            sp = frames.position_from_ned(setpoint_ned, "enu").tolist()
            _set_pose(self.setpoint, sp, (0.0, 0.0, 0.0, 1.0))
            self.setpoint.scale.x = self.setpoint.scale.y = self.setpoint.scale.z = 0.05
        return _stamp_all(self.array, t)


# --- the world, the planned path, the flown trail ------------------------------------------------

def _box_enu(lo_ned, hi_ned) -> tuple[np.ndarray, np.ndarray]:
    """(centre, size) in ENU of an axis-aligned NED box."""
    a = frames.position_from_ned(lo_ned, "enu")
    b = frames.position_from_ned(hi_ned, "enu")
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    return 0.5 * (lo + hi), hi - lo


def _box_edges(lo, hi) -> np.ndarray:
    """The 12 edges of a box as LINE_LIST vertex pairs (24, 3)."""
    c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    pairs = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    return np.array([c[k] for pair in pairs for k in pair])


def world_markers(boxes, bounds_min_ned, bounds_max_ned, start_ned=None, goal_ned=None,
                  t: float = 0.0) -> MarkerArray:
    """The world as a latched MarkerArray in ``map``: DELETEALL first, then ``walls`` i
    (CUBE per obstacle, ``boxes`` = [(name, min_ned, max_ned)]), ``wall_names`` i (TEXT on
    top), ``bounds`` 0 (LINE_LIST, the flight area's edges), ``start_goal`` 0 / 1 (SPHERE)."""
    out = [delete_all()]
    for i, (name, lo, hi) in enumerate(boxes):
        c, s = _box_enu(lo, hi)
        m = _marker(NS_WALLS, i, Marker.CUBE, COLOR_WALL, s.tolist())
        _set_pose(m, c.tolist(), (0.0, 0.0, 0.0, 1.0))
        out.append(m)
        label = _marker(NS_WALL_NAMES, i, Marker.TEXT_VIEW_FACING, (1.0, 1.0, 1.0, 0.9), (0, 0, 0.15))
        _set_pose(label, (float(c[0]), float(c[1]), float(c[2] + 0.5 * s[2] + 0.15)), (0.0, 0.0, 0.0, 1.0))
        label.text = str(name)
        out.append(label)
    c, s = _box_enu(bounds_min_ned, bounds_max_ned)
    bounds = _marker(NS_BOUNDS, 0, Marker.LINE_LIST, COLOR_BOUNDS, (0.02, 0, 0))
    bounds.points = _points(_box_edges(c - 0.5 * s, c + 0.5 * s))
    out.append(bounds)
    for i, (p, color) in enumerate(((start_ned, (0.1, 0.8, 0.2, 0.9)), (goal_ned, (0.1, 0.3, 0.9, 0.9)))):
        if p is not None:
            m = _marker(NS_START_GOAL, i, Marker.SPHERE, color, (0.12, 0.12, 0.12))
            _set_pose(m, frames.position_from_ned(p, "enu").tolist(), (0.0, 0.0, 0.0, 1.0))
            out.append(m)
    return _stamp_all(MarkerArray(markers=out), t)


def path_markers(pos_ned, waypoints_ned=(), footprints=(), t: float = 0.0) -> MarkerArray:
    """The planned path, latched: DELETEALL, ``path`` 0 (LINE_STRIP through ``pos_ned``
    (N, 3)), ``waypoints`` 0 (SPHERE_LIST), ``path_footprints`` 0 (LINE_LIST of footprint
    outlines along the path: ``footprints`` = [(ring (K, 2) north/east, z_ned)], e.g. from
    :func:`morpho_model.parts.footprint_outline_ned`)."""
    out = [delete_all()]
    line = _marker(NS_PATH, 0, Marker.LINE_STRIP, COLOR_PATH, (0.015, 0, 0))
    line.points = _enu_points(pos_ned)
    out.append(line)
    wp = np.asarray(waypoints_ned, dtype=float).reshape(-1, 3)
    if len(wp):
        m = _marker(NS_WAYPOINTS, 0, Marker.SPHERE_LIST, COLOR_PATH, (0.05, 0.05, 0.05))
        m.points = _enu_points(wp)
        out.append(m)
    if len(footprints):
        segs = np.vstack([_ring_segments(ring, z) for ring, z in footprints])
        m = _marker(NS_PATH_FOOTPRINTS, 0, Marker.LINE_LIST, COLOR_PATH_FOOTPRINT, (0.004, 0, 0))
        m.points = _enu_points(segs)
        out.append(m)
    return _stamp_all(MarkerArray(markers=out), t)


class TrailMarker:
    """The flown trail: ``trail`` 0, a LINE_STRIP through the positions so far (map_ned in)."""

    def __init__(self):
        self.marker = _marker(NS_TRAIL, 0, Marker.LINE_STRIP, COLOR_TRAIL, (0.012, 0, 0))
        self.array = MarkerArray(markers=[self.marker])

    def update(self, t: float, pos_ned) -> MarkerArray:
        self.marker.points = _enu_points(pos_ned)
        return _stamp_all(self.array, t)


__all__ = [
    "FRAME_BASE_LINK", "FRAME_FC", "FRAME_LOWER_ARM", "FRAME_MAP", "FRAME_UPPER_ARM", "ROTOR_FRAMES", "Tf",
    "TrailMarker", "VehicleMarkers", "body_transform", "delete_all", "part_transforms", "path_markers",
    "static_transforms", "transform_stamped", "world_markers",
]
