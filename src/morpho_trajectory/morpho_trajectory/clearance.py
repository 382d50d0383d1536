"""The vehicle's real footprint and its clearance to a world's obstacles.

Footprint: four envelope discs of radius ``geometry.footprint_diameter_m / 2`` centred on
the rotor hubs, at the yaw- and alpha-dependent hub positions of
:func:`morpho_model.geometry.rotor_positions_frd` (upper arm at +A, lower arm at -A from
body x, A = pi/4 - alpha/2). Width and length of this footprint are
:func:`morpho_model.footprint.width_m` / ``length_m`` (447 x 447 mm at alpha = 0,
138 x 575 mm folded).

The discs alone would leave a hole between the front and rear rotors through which a thin
wall could "pass"; the two arms (hub to hub through the joint, a straight line each) are
therefore part of the footprint too, as capsules of half-width ``ARM_HALF_WIDTH_M``. They
lie inside the discs' width envelope, so width(alpha) is unchanged.

Clearance is measured in the horizontal plane for the level vehicle: tilting only moves the
hubs inward (by l (1 - cos tilt)), so the level footprint is the conservative one. An
obstacle counts when its z range overlaps the vehicle's height band
[z - VEHICLE_HALF_HEIGHT_M, z + VEHICLE_HALF_HEIGHT_M]; the flight area's bounds are walls.
Distances are signed: negative means a disc overlaps an obstacle by that much.
"""
from __future__ import annotations

import numpy as np

from morpho_model.geometry import ROTOR_ARM_SIGN, ROTOR_ON_UPPER
from morpho_model.vehicle import Vehicle

from .world import World

#: Half of the vehicle's vertical extent used to decide which obstacles matter [m]
#: (rotor planes at -30 / +15 mm plus propeller and frame thickness; an estimate).
VEHICLE_HALF_HEIGHT_M = 0.10
#: Half-width of an arm (carbon tube, frame, wiring) [m] (an estimate; not in the paper).
ARM_HALF_WIDTH_M = 0.015


def footprint_hubs_xy(pos_ned, yaw_rad, alpha_rad, vehicle: Vehicle) -> np.ndarray:
    """Rotor hub positions (N, 4, 2) in the NED horizontal plane for N poses."""
    pos = np.atleast_2d(np.asarray(pos_ned, dtype=float))
    yaw = np.broadcast_to(np.asarray(yaw_rad, dtype=float), (pos.shape[0],))
    alpha = np.broadcast_to(np.asarray(alpha_rad, dtype=float), (pos.shape[0],))
    A = np.pi / 4.0 - 0.5 * alpha                                    # (N,)
    angles = np.where(ROTOR_ON_UPPER[None, :], A[:, None], -A[:, None])   # (N, 4)
    l = vehicle.geometry.arm_length_m
    bx = ROTOR_ARM_SIGN[None, :] * l * np.cos(angles)
    by = ROTOR_ARM_SIGN[None, :] * l * np.sin(angles)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    return np.stack([pos[:, None, 0] + c * bx - s * by, pos[:, None, 1] + s * bx + c * by], axis=2)


def footprint_discs_ned(pos_ned, yaw_rad: float, alpha_rad: float, vehicle: Vehicle):
    """(centres (4, 3) in map_ned, radius [m]) of the four envelope discs of one pose.

    The centres include the rotor planes' height offsets (body z equals NED z for a level
    vehicle).
    """
    from morpho_model.geometry import rotor_positions_frd

    pos = np.asarray(pos_ned, dtype=float)
    hubs = footprint_hubs_xy(pos[None, :], yaw_rad, alpha_rad, vehicle)[0]
    z = pos[2] + rotor_positions_frd(alpha_rad, vehicle)[:, 2]
    return np.column_stack([hubs, z]), 0.5 * vehicle.geometry.footprint_diameter_m


def _relevant(world: World, z: np.ndarray) -> np.ndarray:
    """(N, n_obs) mask: the obstacle's z range overlaps the vehicle's height band."""
    mins, maxs = world.obstacle_arrays()
    h = VEHICLE_HALF_HEIGHT_M
    return (mins[None, :, 2] < z[:, None] + h) & (maxs[None, :, 2] > z[:, None] - h)


def point_clearance_xy(world: World, xy, z) -> tuple[np.ndarray, np.ndarray]:
    """Signed horizontal distance from points (N, 2) at heights z to the nearest obstacle or
    bounds wall, and the index of that obstacle (-1 = bounds)."""
    xy = np.atleast_2d(np.asarray(xy, dtype=float))
    z = np.broadcast_to(np.asarray(z, dtype=float), (xy.shape[0],))
    mins, maxs = world.obstacle_arrays()
    bmin, bmax = np.asarray(world.bounds_min_ned[:2]), np.asarray(world.bounds_max_ned[:2])
    to_bounds = np.minimum(xy - bmin, bmax - xy).min(axis=1)
    if len(mins) == 0:
        return to_bounds, np.full(xy.shape[0], -1)
    centre = 0.5 * (mins[:, :2] + maxs[:, :2])
    half = 0.5 * (maxs[:, :2] - mins[:, :2])
    q = np.abs(xy[:, None, :] - centre[None, :, :]) - half[None, :, :]        # (N, n, 2)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=2)
    inside = np.minimum(q.max(axis=2), 0.0)
    sd = np.where(_relevant(world, z), outside + inside, np.inf)
    idx = np.argmin(sd, axis=1)
    best = sd[np.arange(xy.shape[0]), idx]
    use_bounds = to_bounds < best
    return np.where(use_bounds, to_bounds, best), np.where(use_bounds, -1, idx)


def segment_box_distance_xy(p0, p1, mins, maxs) -> np.ndarray:
    """Distance (M, n) between 2-D segments p0->p1 (M, 2) and rectangles (n, 2); a segment
    that crosses a rectangle gets minus the depth of its deepest point (at least 1e-6)."""
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = p1 - p0
    lo, hi = mins[None, :, :], maxs[None, :, :]
    # endpoint -> rectangle
    def point_rect(p):
        q = np.maximum(np.maximum(lo - p[:, None, :], p[:, None, :] - hi), 0.0)
        return np.linalg.norm(q, axis=2)
    dist = np.minimum(point_rect(p0), point_rect(p1))
    # rectangle corner -> segment
    corners = np.stack([np.stack([mins[:, 0], mins[:, 1]], 1), np.stack([mins[:, 0], maxs[:, 1]], 1),
                        np.stack([maxs[:, 0], mins[:, 1]], 1), np.stack([maxs[:, 0], maxs[:, 1]], 1)], 1)
    dd = np.maximum(np.sum(d * d, axis=1), 1e-300)[:, None, None]
    rel = corners[None, :, :, :] - p0[:, None, None, :]                        # (M, n, 4, 2)
    t = np.clip(np.sum(rel * d[:, None, None, :], axis=3) / dd, 0.0, 1.0)
    closest = p0[:, None, None, :] + t[..., None] * d[:, None, None, :]
    dist = np.minimum(dist, np.linalg.norm(corners[None] - closest, axis=3).min(axis=2))
    # crossing test (Liang-Barsky)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - p0[:, None, :]) / d[:, None, :]
        tb = (hi - p0[:, None, :]) / d[:, None, :]
    t_in = np.where(d[:, None, :] == 0.0,
                    np.where((p0[:, None, :] >= lo) & (p0[:, None, :] <= hi), -np.inf, np.inf),
                    np.minimum(ta, tb)).max(axis=2)
    t_out = np.where(d[:, None, :] == 0.0,
                     np.where((p0[:, None, :] >= lo) & (p0[:, None, :] <= hi), np.inf, -np.inf),
                     np.maximum(ta, tb)).min(axis=2)
    crosses = (t_in <= t_out) & (t_out >= 0.0) & (t_in <= 1.0)
    rows = np.flatnonzero(crosses.any(axis=1))
    if rows.size:
        # depth: the deepest of points sampled along the crossing segments (>= 1e-6)
        s = np.linspace(0.0, 1.0, 17)
        pts = p0[rows, None, :] + s[None, :, None] * d[rows, None, :]              # (R, 17, 2)
        centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
        q = np.abs(pts[:, :, None, :] - centre[:, None, :, :]) - half[:, None, :, :]
        depth = -np.minimum(q.max(axis=3), 0.0).min(axis=1)                       # (R, n) >= 0
        dist[rows] = np.where(crosses[rows], -np.maximum(depth, 1e-6), dist[rows])
    return dist


def clearance_many(world: World, pos_ned, yaw_rad, alpha_rad, vehicle: Vehicle,
                   return_obstacle: bool = False):
    """Smallest footprint clearance [m] of N poses (N,): rotor discs and arms, to obstacles
    and bounds; optionally the index of the obstacle that sets it (-1 = bounds)."""
    pos = np.atleast_2d(np.asarray(pos_ned, dtype=float))
    hubs = footprint_hubs_xy(pos, yaw_rad, alpha_rad, vehicle)              # (N, 4, 2)
    n = pos.shape[0]
    d, idx = point_clearance_xy(world, hubs.reshape(-1, 2), np.repeat(pos[:, 2], 4))
    d = d.reshape(n, 4) - 0.5 * vehicle.geometry.footprint_diameter_m
    idx = idx.reshape(n, 4)
    which = np.argmin(d, axis=1)
    out = d[np.arange(n), which]
    obstacle = idx[np.arange(n), which]
    mins, maxs = world.obstacle_arrays()
    if len(mins):
        # arms: rotor 0 -> 1 (upper), 2 -> 3 (lower); the bounds are convex, so the hubs cover them
        p0 = hubs[:, [0, 2], :].reshape(-1, 2)
        p1 = hubs[:, [1, 3], :].reshape(-1, 2)
        arm = segment_box_distance_xy(p0, p1, mins[:, :2], maxs[:, :2])        # (2N, n_obs)
        arm = np.where(np.repeat(_relevant(world, pos[:, 2]), 2, axis=0), arm, np.inf) - ARM_HALF_WIDTH_M
        arm = arm.reshape(n, 2 * len(mins))
        j = np.argmin(arm, axis=1)
        arm_min = arm[np.arange(n), j]
        better = arm_min < out
        out = np.where(better, arm_min, out)
        obstacle = np.where(better, j % len(mins), obstacle)
    if return_obstacle:
        return out, obstacle
    return out


def min_clearance_m(world: World, pos_ned, yaw_rad: float, alpha_rad: float, vehicle: Vehicle) -> float:
    """Clearance [m] of the real footprint at one pose (negative = collision depth)."""
    return float(clearance_many(world, np.asarray(pos_ned, dtype=float)[None, :], yaw_rad, alpha_rad, vehicle)[0])


def obstacle_name(world: World, index: int) -> str:
    return "the flight-area bounds" if index < 0 else f"'{world.obstacles[index].name}'"


__all__ = ["ARM_HALF_WIDTH_M", "VEHICLE_HALF_HEIGHT_M", "segment_box_distance_xy", "clearance_many", "footprint_discs_ned", "footprint_hubs_xy",
           "min_clearance_m", "obstacle_name", "point_clearance_xy"]
