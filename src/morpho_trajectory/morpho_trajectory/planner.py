"""Automatic narrow-gap planning for the MorphoCopter (beyond the paper, whose authors set the
waypoints by hand and leave planning as future work).

``plan(world, vehicle, margin_m=0.06)`` returns a :class:`~morpho_trajectory.mission.Mission`
(waypoints with times, yaw and alpha) whose sampled trajectory keeps the real footprint
(rotor discs and arms, yaw- and alpha-dependent, :mod:`morpho_trajectory.clearance`) at
least ``margin_m`` from every obstacle. The steps:

1. **Route** (2-D, at the start's altitude): a clearance field on a grid (exact distance to
   the boxes), Dijkstra on the cells where the *fully folded* vehicle fits
   (clearance >= w(alpha_max)/2 + margin), with a cost that prefers distance from walls, so
   the route runs down the middle of passages. No route -> :class:`NoPath` naming the
   narrowest passage of the best route and the width the vehicle would need.
2. **Geometry**: the narrow stretches of the route become straight lines along the passage
   axis, centred on the clearance ridge and extended so the vehicle is lined up before its
   front reaches the gap; the rest is shortcut without moving closer to walls than the route
   was, and corners are rounded with arcs that keep the same clearance. The result is a
   smooth curve with known tangent and curvature.
3. **Heading and fold**: headings modulo pi (the footprint is symmetric under a half turn)
   are chosen along the curve by dynamic programming: where some heading clears the unfolded
   footprint nothing folds (the X configuration crosses a sideways channel without turning);
   where none does, a *passage* begins, and the least fold angle is found for which a heading
   sequence through the whole passage exists, so the long folded vehicle lies along every
   slot and folds only as much as that passage needs
   (:func:`morpho_model.footprint.alpha_for_width` for a straight slot). The least-turning
   sequence fixes the yaw. The fold is finished a buffer before the passage begins and the
   unfold starts a buffer after it ends; passages too close to unfold in between are joined
   by a direct change.
4. **Waypoints and times**: waypoints along the curve (denser on arcs), the fold-in and
   unfold segments, times from a speed profile (slower in and around passages, on curves and
   for yaw), each fold segment long enough for its transition (:mod:`morpho_trajectory.fold`).
5. **Verification**: the minimum-snap trajectory of the mission as written to the file
   (rounded) is sampled every 5 ms and the real footprint's clearance required to be at
   least ``margin_m`` plus the most it can dip between two samples (:func:`_verify_samples`),
   which proves the margin for the continuous trajectory; where the polynomial strays
   (between waypoints) a waypoint is inserted and the mission solved again, until it
   verifies. The vehicle limits are checked too
   (:func:`morpho_trajectory.feasibility.check_feasibility`).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from morpho_model.config import ConfigError
from morpho_model.footprint import length_m, width_m
from morpho_model.vehicle import Vehicle

from .clearance import clearance_many, obstacle_name, point_clearance_xy
from .feasibility import check_feasibility
from .fold import DEFAULT_RAMP_S, DEFAULT_RATE_FRACTION, transition_duration
from .mission import Mission, Waypoint, mission_from_dict, mission_to_dict
from .safety import MARGIN_RANGE_M, check_margin
from .trajectory import Trajectory, solve_mission
from .world import World

DEFAULT_MARGIN_M = 0.06


@dataclass(frozen=True)
class PlannerSettings:
    """Tuning of the planner (defaults suit an indoor flight arena)."""

    resolution_m: float = 0.02          # grid cell
    cruise_speed_mps: float = 0.5
    passage_speed_mps: float = 0.25     # in passages and while folding / unfolding
    accel_mps2: float = 0.3             # along the path
    lateral_accel_mps2: float = 0.4     # on curves
    yaw_rate_rad_s: float = 0.8
    wall_cost: float = 2.0              # extra cost per metre right next to a wall
    free_buffer_m: float = 0.10         # clearance beyond the vehicle's turning circle that counts as open
    max_fillet_m: float = 0.6           # largest corner radius
    fillet_allowance_m: float = 0.3     # straight approach to a narrow stretch a corner arc may use
    plan_buffer_m: float = 0.005        # extra clearance asked of the curve (the polynomial strays a little)
    entry_buffer_m: float = 0.10        # fold complete this far before a passage; unfold starts this far after
    fold_settle_s: float = 0.3          # time after a fold transition before the segment ends
    waypoint_spacing_m: float = 0.35
    yaw_candidates: int = 24            # headings tried per sample (over a half turn), plus the tangent
    yaw_change_cost: float = 0.05       # cost per radian of turning, against radians of fold
    max_yaw_step_rad: float = 0.14      # largest heading change per 2 cm of path
    verify_dt_s: float = 0.005
    max_repairs: int = 12


class NoPath(ValueError):
    """No collision-free plan; the message names the blocking passage and the width it needs."""

    def __init__(self, message: str, location_xy=None, width_m: float | None = None,
                 needed_width_m: float | None = None):
        self.location_xy = None if location_xy is None else tuple(float(v) for v in location_xy)
        self.width_m, self.needed_width_m = width_m, needed_width_m
        super().__init__(message)


@dataclass
class Passage:
    """A stretch of the route that needs the vehicle folded."""

    s_start_m: float
    s_end_m: float
    alpha_rad: float
    width_m: float                 # 2 x the smallest centre clearance in it (the gap width)
    location_xy: tuple             # where it is narrowest
    obstacles: tuple               # names of the obstacles on either side
    heading_rad: float


@dataclass
class PlanResult:
    mission: Mission
    trajectory: Trajectory
    passages: list
    path_xy: np.ndarray            # the smooth curve, dense (N, 2)
    route_xy: np.ndarray           # the grid route (M, 2)
    min_clearance_m: float         # proven lower bound over the whole trajectory
    margin_m: float
    repairs: int
    settings: PlannerSettings = field(default_factory=PlannerSettings)


# --------------------------------------------------------------------------- grid & route

class _Grid:
    def __init__(self, world: World, z: float, res: float):
        bmin, bmax = np.asarray(world.bounds_min_ned[:2]), np.asarray(world.bounds_max_ned[:2])
        self.res = res
        self.xs = np.arange(bmin[0] + 0.5 * res, bmax[0], res)
        self.ys = np.arange(bmin[1] + 0.5 * res, bmax[1], res)
        X, Y = np.meshgrid(self.xs, self.ys, indexing="ij")
        self.xy = np.column_stack([X.ravel(), Y.ravel()])
        c, _ = point_clearance_xy(world, self.xy, z)
        self.clearance = c.reshape(X.shape)
        self.shape = X.shape

    def cell(self, p) -> tuple[int, int]:
        i = int(np.clip(np.rint((p[0] - self.xs[0]) / self.res), 0, self.shape[0] - 1))
        j = int(np.clip(np.rint((p[1] - self.ys[0]) / self.res), 0, self.shape[1] - 1))
        return i, j

    def point(self, i, j) -> np.ndarray:
        return np.array([self.xs[i], self.ys[j]])


def _pair_slices(n: int, d: int) -> tuple[slice, slice]:
    """Slices of the cells k and their neighbours k + d along one axis of length n."""
    return (slice(0, n - d), slice(d, n)) if d >= 0 else (slice(-d, n), slice(0, n + d))


class _RouteGraph:
    """8-connected grid graph over the free cells; cost = length x (1 + wall_cost x closeness^2),
    closeness = how far inside ``open_clearance`` of a wall a cell is."""

    def __init__(self, grid: _Grid, free: np.ndarray, settings: PlannerSettings, open_clearance: float):
        nx, ny = grid.shape
        self.grid, self.free = grid, free
        self.index = -np.ones(grid.shape, dtype=np.int64)
        self.index[free] = np.arange(int(free.sum()))
        closeness = np.clip(1.0 - grid.clearance / open_clearance, 0.0, 1.0) ** 2
        rows, cols, weights = [], [], []
        for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
            (ai, bi), (aj, bj) = _pair_slices(nx, di), _pair_slices(ny, dj)
            both = free[ai, aj] & free[bi, bj]
            rows.append(self.index[ai, aj][both])
            cols.append(self.index[bi, bj][both])
            step = grid.res * math.hypot(di, dj)
            weights.append(step * (1.0 + settings.wall_cost * 0.5 * (closeness[ai, aj][both] + closeness[bi, bj][both])))
        n = int(free.sum())
        self.graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                                shape=(n, n)).tocsr()
        self.cells = np.flatnonzero(free.ravel())

    def route(self, a, b):
        """Grid route from point a to point b (both ends exact), or None."""
        grid = self.grid
        s_idx, g_idx = self.index[grid.cell(a)], self.index[grid.cell(b)]
        if s_idx < 0 or g_idx < 0:
            return None
        dist, pred = dijkstra(self.graph, directed=False, indices=int(s_idx), return_predecessors=True)
        if not np.isfinite(dist[g_idx]):
            return None
        chain = [int(g_idx)]
        while chain[-1] != s_idx:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        ij = np.column_stack(np.unravel_index(self.cells[chain], grid.shape))
        pts = np.column_stack([grid.xs[ij[:, 0]], grid.ys[ij[:, 1]]])
        return np.vstack([np.asarray(a[:2], dtype=float), pts[1:-1], np.asarray(b[:2], dtype=float)])


def _no_path_error(world: World, grid: _Grid, vehicle: Vehicle, margin: float, r_min: float, z: float) -> NoPath:
    """Find the best route's bottleneck (max-min clearance) and explain what it would need."""
    start_c, goal_c = grid.cell(world.start_ned), grid.cell(world.goal_ned)
    needed = float(width_m(vehicle.fold.alpha_max_rad, vehicle)) + 2.0 * margin
    structure = np.ones((3, 3), dtype=bool)

    def connected(tau):
        lab, _ = ndimage.label(grid.clearance >= tau, structure=structure)
        return lab[start_c] != 0 and lab[start_c] == lab[goal_c]

    for name, c in (("start", start_c), ("goal", goal_c)):
        if grid.clearance[c] < r_min:
            p = world.start_ned if name == "start" else world.goal_ned
            d, idx = point_clearance_xy(world, np.array([p[:2]]), z)
            return NoPath(f"{world.source}: the {name} ({p[0]:.2f}, {p[1]:.2f}) m is only {d[0] * 1000:.0f} mm from "
                          f"{obstacle_name(world, int(idx[0]))}: even folded the vehicle needs "
                          f"{r_min * 1000:.0f} mm ({needed * 1000:.0f} mm of width with the {margin * 1000:.0f} mm margin)",
                          p[:2], 2 * float(d[0]), needed)
    if not connected(0.0):
        return NoPath(f"{world.source}: start and goal are not connected at all: the obstacles close the way "
                      f"(the vehicle needs a gap of {needed * 1000:.0f} mm)", None, 0.0, needed)
    lo, hi = 0.0, r_min
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if connected(mid) else (lo, mid)
    route = _RouteGraph(grid, grid.clearance >= lo, PlannerSettings(), r_min).route(world.start_ned, world.goal_ned)
    c, _ = point_clearance_xy(world, route, z)
    k = int(np.argmin(c))
    where = route[k]
    sides = _nearest_obstacles(world, where, z)
    width = _gap_width(world, where, z, float(c[k]))
    return NoPath(
        f"{world.source}: no collision-free path: the narrowest passage on the best route is "
        f"{width * 1000:.0f} mm wide at ({where[0]:.2f}, {where[1]:.2f}) m (between {' and '.join(sides)}); "
        f"the vehicle folded to alpha_max is {width_m(vehicle.fold.alpha_max_rad, vehicle) * 1000:.1f} mm wide and "
        f"needs {needed * 1000:.0f} mm with the {margin * 1000:.0f} mm margin on each side",
        where, width, needed)


def _gap_width(world: World, xy, z, clearance: float) -> float:
    """Width of the gap at a bottleneck point: the distance between the two nearest obstacles
    (or an obstacle and the bounds); 2 x the point's clearance when that is not defined."""
    mins, maxs = world.obstacle_arrays()
    relevant = (mins[:, 2] < z + 0.1) & (maxs[:, 2] > z - 0.1) if len(mins) else np.zeros(0, bool)
    if not relevant.any():
        return 2.0 * clearance
    lo, hi = mins[relevant, :2], maxs[relevant, :2]
    q = np.maximum(np.maximum(lo - xy, xy - hi), 0.0)
    order = np.argsort(np.linalg.norm(q, axis=1))
    a = order[0]
    candidates = []
    if len(order) > 1:
        b = order[1]
        gap = np.maximum(np.maximum(lo[a] - hi[b], lo[b] - hi[a]), 0.0)
        candidates.append(float(np.linalg.norm(gap)))
    bmin, bmax = np.asarray(world.bounds_min_ned[:2]), np.asarray(world.bounds_max_ned[:2])
    candidates.append(float(np.min(np.concatenate([lo[a] - bmin, bmax - hi[a]]))))
    valid = [g for g in candidates if g >= 2.0 * clearance - 1e-9]     # gaps the point can lie in
    return min(valid) if valid else 2.0 * clearance


def _nearest_obstacles(world: World, xy, z, count: int = 2) -> list:
    """Names of the (up to) two obstacles nearest to a point, bounds included."""
    names = []
    mins, maxs = world.obstacle_arrays()
    if len(mins):
        q = np.maximum(np.maximum(mins[:, :2] - xy, xy - maxs[:, :2]), 0.0)
        d = np.linalg.norm(q, axis=1)
        relevant = (mins[:, 2] < z + 0.1) & (maxs[:, 2] > z - 0.1)
        d = np.where(relevant, d, np.inf)
        for i in np.argsort(d)[:count]:
            if np.isfinite(d[i]):
                names.append((float(d[i]), f"'{world.obstacles[i].name}'"))
    bmin, bmax = np.asarray(world.bounds_min_ned[:2]), np.asarray(world.bounds_max_ned[:2])
    names.append((float(np.minimum(xy - bmin, bmax - xy).min()), "the flight-area bounds"))
    names.sort()
    return [n for _, n in names[:count]]


# --------------------------------------------------------------------------- geometry

def _segment_clearance(world, a, b, z, step):
    n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
    pts = a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]
    return point_clearance_xy(world, pts, z)[0]


def _shortcut(world, route, z, cap, tol, step):
    """Greedy shortcutting that never brings the route closer to walls than it was nearby:
    every point of a shortcut keeps the clearance of the nearest route point (capped at
    ``cap``, less ``tol``)."""
    route = np.asarray(route, dtype=float)
    c_route = np.minimum(point_clearance_xy(world, route, z)[0], cap)

    def ok(i, j):
        a, b = route[i], route[j]
        n = max(2, int(math.ceil(np.linalg.norm(b - a) / step)) + 1)
        pts = a[None, :] + np.linspace(0.0, 1.0, n)[:, None] * (b - a)[None, :]
        c = point_clearance_xy(world, pts, z)[0]
        sub = route[i:j + 1]
        nearest = np.argmin(((pts[:, None, :] - sub[None, :, :]) ** 2).sum(axis=2), axis=1)
        return bool(np.all(c >= c_route[i:j + 1][nearest] - tol))

    out = [route[0]]
    i, n = 0, len(route)
    while i < n - 1:
        best, j, hi = i + 1, i + 2, n - 1
        while j <= n - 1 and ok(i, j):         # exponential search ...
            best, j = j, i + 2 * (j - i)
        hi = min(j - 1, n - 1)
        lo = best + 1
        while lo <= hi:                        # ... then bisection
            mid = (lo + hi) // 2
            if ok(i, mid):
                best, lo = mid, mid + 1
            else:
                hi = mid - 1
        out.append(route[best])
        i = best
    return np.array(out)


def _extend(world, p, d, z, length, r_min, step, settings):
    """How far (<= length) the centre can go from p along d keeping clearance >= r_min."""
    dist = np.arange(0.0, length + 1e-9, step)
    c_ext = point_clearance_xy(world, p[None, :] + dist[:, None] * d[None, :], z)[0]
    blocked = np.flatnonzero(c_ext < r_min + settings.plan_buffer_m)
    if not blocked.size:
        return length
    return max(0.0, dist[max(blocked[0] - 1, 0)] - 0.02)


def _narrow_piece(world, route, c, i0, i1, z, r_min, c_narrow, ext, step, cap, settings):
    """Core polyline through one narrow run of the route and how to extend its two ends.

    A straight run (its throat -- the points within 20 mm of its least clearance -- lies on
    a line) becomes one straight line along that axis, centred on the clearance ridge, to be
    extended from where the axis leaves the narrow zone plus ``ext`` on either side. A bent
    run keeps its shortcut polyline, its first and last legs to be extended by ``ext``.
    Returns (core points, [(direction, wanted length) at the start, at the end]).
    """
    sub, csub = route[i0:i1 + 1], c[i0:i1 + 1]
    k = int(np.argmin(csub))
    throat = sub[csub <= csub[k] + 0.02]
    centre = throat.mean(axis=0)
    if len(throat) >= 2:
        u, sv, vt = np.linalg.svd(throat - centre, full_matrices=False)
        axis = vt[0]
        along = (throat - centre) @ axis
        across = (throat - centre) @ np.array([-axis[1], axis[0]])
    else:
        along = across = np.zeros(1)
    if np.ptp(along) < 0.1:          # a thin wall: use the route's direction across the throat
        kk = i0 + k
        a, b = route[max(kk - 5, 0)], route[min(kk + 5, len(route) - 1)]
        axis = (b - a) / max(np.linalg.norm(b - a), 1e-9)
        along = (throat - centre) @ axis
        across = (throat - centre) @ np.array([-axis[1], axis[0]])
    if np.ptp(across) <= 0.05:
        progress = sub[-1] - sub[0]
        if np.dot(progress, axis) < 0:
            axis = -axis
        normal = np.array([-axis[1], axis[0]])
        offsets = np.linspace(-0.05, 0.05, 101)      # centre the line on the ridge (1 mm steps)
        probe = centre[None, :] + offsets[:, None] * normal[None, :]
        c_probe = point_clearance_xy(world, probe, z)[0]
        best = offsets[c_probe >= c_probe.max() - 1e-9]
        centre = centre + 0.5 * (best.min() + best.max()) * normal
        along = (throat - centre) @ axis
        t0, t1 = centre + along.min() * axis, centre + along.max() * axis
        ends = []
        for p_end, d in ((t0, -axis), (t1, axis)):
            # march out of the narrow zone along the axis, then add the approach length
            dist = np.arange(0.0, 3.0, step)
            cz = point_clearance_xy(world, p_end[None, :] + dist[:, None] * d[None, :], z)[0]
            out = np.flatnonzero(cz >= c_narrow)
            zone = dist[out[0]] if out.size else dist[-1]
            ends.append((d, zone + ext))
        return np.vstack([t0, t1]), ends
    q = _shortcut(world, sub, z, cap, 0.01, step)
    if len(q) < 2:
        q = np.vstack([sub[0], sub[-1]])
    ends = []
    for p_end, p_next in ((q[0], q[1]), (q[-1], q[-2])):
        d = (p_end - p_next) / max(np.linalg.norm(p_end - p_next), 1e-9)
        ends.append((d, ext))
    return q, ends


def _aligned_polyline(world, graph: _RouteGraph, z, vehicle, margin, r_min, cap, settings):
    """The route as a polyline whose narrow stretches are entered and left in a straight line.

    On the grid route, the *narrow runs* are where even the unfolded vehicle, aligned, would be
    short of the planning margin. Each run is shortcut on its own; its first and last legs are
    extended outward (by half the folded length, the entry buffer and room for the corner
    arc) so the long folded vehicle lines up before its front reaches the gap. The runs are
    then joined by fresh grid routes, shortcut the same way.
    """
    start, goal = np.asarray(world.start_ned[:2], float), np.asarray(world.goal_ned[:2], float)
    route = graph.route(start, goal)
    step = 0.5 * graph.grid.res
    c = point_clearance_xy(world, route, z)[0]
    fold = vehicle.fold
    c_narrow = 0.5 * float(width_m(fold.alpha_min_rad, vehicle)) + margin + settings.plan_buffer_m + 0.03
    long = float(length_m(fold.alpha_max_rad, vehicle))
    ext = 0.5 * long + settings.entry_buffer_m + settings.fillet_allowance_m
    narrow = c < c_narrow
    runs, k = [], 0
    while k < len(route):
        if narrow[k]:
            j = k
            while j + 1 < len(route) and narrow[j + 1]:
                j += 1
            runs.append([k, j])
            k = j + 1
        else:
            k += 1
    # join runs closer than a vehicle length along the route
    seg = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(route, axis=0), axis=1))])
    joined = []
    for r in runs:
        if joined and seg[r[0]] - seg[joined[-1][1]] < long + 2 * settings.entry_buffer_m:
            joined[-1][1] = r[1]
        else:
            joined.append(list(r))
    if not joined:
        return _shortcut(world, route, z, cap, 0.01, step), []
    cores = [_narrow_piece(world, route, c, i0, i1, z, r_min, c_narrow, ext, step, cap, settings)
             for i0, i1 in joined]
    pieces = []
    for n, (q, ((d_in, want_in), (d_out, want_out))) in enumerate(cores):
        # neighbouring passages share the room between them: neither extension may cross the middle
        if n > 0:
            want_in = min(want_in, 0.5 * float(np.linalg.norm(q[0] - cores[n - 1][0][-1])) - 0.05)
        if n + 1 < len(cores):
            want_out = min(want_out, 0.5 * float(np.linalg.norm(cores[n + 1][0][0] - q[-1])) - 0.05)
        p_in = q[0] + _extend(world, q[0], d_in, z, max(want_in, 0.0), r_min, step, settings) * d_in
        p_out = q[-1] + _extend(world, q[-1], d_out, z, max(want_out, 0.0), r_min, step, settings) * d_out
        pieces.append(np.vstack([p_in, q, p_out]))
    poly = [start[None, :]]
    prev = start
    protected = []
    for piece in pieces:
        conn = graph.route(prev, piece[0])
        if conn is None:          # the extension end is off the grid's free cells: join directly
            conn = np.vstack([prev, piece[0]])
        poly.append(_shortcut(world, conn, z, cap, 0.01, step)[1:])
        first = sum(len(p) for p in poly) - 1
        poly.append(piece[1:])
        protected.append((first, first + len(piece) - 1))
        prev = piece[-1]
    conn = graph.route(prev, goal)
    if conn is None:
        conn = np.vstack([prev, goal])
    poly.append(_shortcut(world, conn, z, cap, 0.01, step)[1:])
    poly = np.vstack(poly)
    # drop repeated points (zero-length legs)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(poly, axis=0), axis=1) > 1e-6])
    index_map = np.cumsum(keep) - 1
    protected = [(int(index_map[a]), int(index_map[b])) for a, b in protected]
    return poly[keep], protected


@dataclass
class _Curve:
    """Dense samples of the smooth route: arc length, points, tangent heading, curvature."""

    s: np.ndarray
    xy: np.ndarray
    heading: np.ndarray        # tangent angle, continuous except at sharp corners
    curvature: np.ndarray
    corners: list              # arc lengths of sharp corners (heading jumps)

    @property
    def length(self) -> float:
        return float(self.s[-1])

    def at(self, s):
        s = np.clip(np.asarray(s, dtype=float), 0.0, self.length)
        return np.column_stack([np.interp(s, self.s, self.xy[:, 0]), np.interp(s, self.s, self.xy[:, 1])])


def _smooth(world, poly, z, req_of_leg, settings: PlannerSettings, protected=(), ds=0.005) -> _Curve:
    """Round the polyline's corners with the largest arcs (<= max_fillet_m) that keep the
    legs' required clearance; corners that admit no arc stay sharp (the vehicle stops there).
    At the ends of a ``protected`` stretch (point index ranges: the straight approaches to
    narrow passages) an arc may use only ``fillet_allowance_m`` of the straight."""
    k = len(poly)
    starts = {a for a, _ in protected}
    ends = {b for _, b in protected}
    fillets = [None] * k
    legs = np.diff(poly, axis=0)
    lens = np.linalg.norm(legs, axis=1)
    for i in range(1, k - 1):
        u_in, u_out = legs[i - 1] / lens[i - 1], legs[i] / lens[i]
        turn = math.atan2(u_in[0] * u_out[1] - u_in[1] * u_out[0], float(np.dot(u_in, u_out)))
        if abs(turn) < 1e-3:
            continue
        avail_in = lens[i - 1] * (0.9 if i == 1 else 0.5)
        avail_out = lens[i] * (0.9 if i == k - 2 else 0.5)
        if i in starts:
            avail_out = min(lens[i], settings.fillet_allowance_m)
        if i in ends:
            avail_in = min(lens[i - 1], settings.fillet_allowance_m)
        rho = min(settings.max_fillet_m, min(avail_in, avail_out) / math.tan(abs(turn) / 2))
        need = min(req_of_leg[i - 1], req_of_leg[i])
        while rho >= 0.02:
            t = rho * math.tan(abs(turn) / 2)
            a = poly[i] - t * u_in
            normal = np.array([-u_in[1], u_in[0]]) * math.copysign(1.0, turn)
            centre = a + rho * normal
            phi0 = math.atan2(a[1] - centre[1], a[0] - centre[0])
            phis = phi0 + np.linspace(0.0, turn, 25)
            arc = centre[None, :] + rho * np.column_stack([np.cos(phis), np.sin(phis)])
            if point_clearance_xy(world, arc, z)[0].min() >= need:
                fillets[i] = (t, centre, rho, phi0, turn)
                break
            rho *= 0.7
    # assemble pieces
    pts, heads, curv, corners = [], [], [], []
    s_acc = 0.0
    cur = poly[0].copy()
    s_list = []

    def add_line(a, b):
        nonlocal s_acc
        L = float(np.linalg.norm(b - a))
        if L < 1e-9:
            return
        n = max(1, int(math.ceil(L / ds)))
        t = np.linspace(0.0, 1.0, n + 1)[1:]
        h = math.atan2(b[1] - a[1], b[0] - a[0])
        pts.append(a[None, :] + t[:, None] * (b - a)[None, :])
        heads.append(np.full(n, h))
        curv.append(np.zeros(n))
        s_list.append(s_acc + t * L)
        s_acc += L

    def add_arc(centre, rho, phi0, turn):
        nonlocal s_acc
        L = rho * abs(turn)
        n = max(2, int(math.ceil(L / ds)))
        t = np.linspace(0.0, 1.0, n + 1)[1:]
        phis = phi0 + t * turn
        pts.append(centre[None, :] + rho * np.column_stack([np.cos(phis), np.sin(phis)]))
        heads.append(phis + math.copysign(math.pi / 2, turn))
        curv.append(np.full(n, 1.0 / rho))
        s_list.append(s_acc + t * L)
        s_acc += L

    pts.append(cur[None, :])
    u0 = legs[0] / lens[0]
    heads.append(np.array([math.atan2(u0[1], u0[0])]))
    curv.append(np.zeros(1))
    s_list.append(np.zeros(1))
    for i in range(1, k):
        if i < k - 1 and fillets[i] is not None:
            t, centre, rho, phi0, turn = fillets[i]
            u_in = legs[i - 1] / lens[i - 1]
            a = poly[i] - t * u_in
            add_line(cur, a)
            add_arc(centre, rho, phi0, turn)
            u_out = legs[i] / lens[i]
            cur = poly[i] + t * u_out
        else:
            add_line(cur, poly[i])
            cur = poly[i].copy()
            if i < k - 1:
                u_in, u_out = legs[i - 1] / lens[i - 1], legs[i] / lens[i]
                if abs(math.atan2(u_in[0] * u_out[1] - u_in[1] * u_out[0], float(np.dot(u_in, u_out)))) >= 1e-3:
                    corners.append(s_acc)
    xy = np.vstack(pts)
    heading = np.unwrap(np.concatenate(heads))
    return _Curve(np.concatenate(s_list), xy, heading, np.concatenate(curv), corners)


# --------------------------------------------------------------------------- fold stretches

def _fold_clears(world, xy, yaw, z, vehicle, need, alphas):
    """Feasibility matrix ok[k, g]: the footprint at xy[k], yaw[k] with alphas[g] clears ``need``."""
    K, G = len(xy), len(alphas)
    pos = np.column_stack([np.repeat(xy, G, axis=0), np.full(K * G, z)])
    c = clearance_many(world, pos, np.repeat(yaw, G), np.tile(alphas, K), vehicle)
    return c.reshape(K, G) >= need


def _turn(a, b):
    """Smallest rotation between headings modulo pi (the footprint's symmetry)."""
    return np.abs(np.remainder(b - a + 0.5 * math.pi, math.pi) - 0.5 * math.pi)


def _heading_path(cand, allowed, start_yaw, lam, dmax):
    """Least-turning heading sequence through the allowed candidates (Viterbi), or None.

    ``cand`` (K, C) candidate headings, ``allowed`` (K, C) bool; a step turns at most dmax.
    """
    K, C = cand.shape
    cost = np.where(allowed[0], lam * _turn(start_yaw, cand[0]) if start_yaw is not None else 0.0, np.inf)
    back = np.zeros((K, C), dtype=np.int64)
    for k in range(1, K):
        d = _turn(cand[k - 1][:, None], cand[k][None, :])
        total = cost[:, None] + np.where(d <= dmax, lam * d, np.inf)
        back[k] = np.argmin(total, axis=0)
        cost = np.where(allowed[k], total[back[k], np.arange(C)], np.inf)
        if not np.isfinite(cost).any():
            return None, k
    choice = np.zeros(K, dtype=np.int64)
    choice[-1] = int(np.argmin(cost))
    for k in range(K - 1, 0, -1):
        choice[k - 1] = back[k, choice[k]]
    return choice, K



def _false_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of False in a boolean array."""
    bad = ~np.asarray(mask, bool)
    edges = np.diff(np.concatenate(([False], bad, [False])).astype(np.int8))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    return list(zip(starts.tolist(), ends.tolist()))

def _heading_and_passages(world, curve, z, vehicle, margin, start_yaw, settings):
    """Choose the heading along the curve and the fold each passage needs.

    Candidates at each sample (every 2 cm) are 24 headings (7.5 deg apart, modulo pi: the
    footprint is symmetric under a half turn) plus the curve's tangent; a step may turn at
    most ``max_yaw_step_rad``. Where some heading clears the unfolded footprint, alpha_min is
    enough (the X configuration passes a sideways channel without turning). Where none does,
    a passage begins: around it (0.4 m each side) the least fold angle is found for which a
    heading sequence through the whole stretch exists (a long folded vehicle must stay lined
    up with the slot). A least-turning heading sequence (Viterbi) through the allowed
    candidates then fixes the heading everywhere.

    Returns (s, xy, yaw, passages); yaw is continuous and starts at ``start_yaw``.
    """
    fold = vehicle.fold
    step = 0.02
    s = np.arange(0.0, curve.length + 1e-9, step)
    K = len(s)
    xy = curve.at(s)
    tangent = np.interp(s, curve.s, curve.heading)
    J = settings.yaw_candidates
    cand = np.concatenate([np.broadcast_to(np.arange(J) * (math.pi / J), (K, J)),
                           np.mod(tangent, math.pi)[:, None]], axis=1)
    C = cand.shape[1]
    need = margin + settings.plan_buffer_m
    alphas = np.linspace(fold.alpha_min_rad, fold.alpha_max_rad, 17)
    lam, dmax = settings.yaw_change_cost, settings.max_yaw_step_rad

    def clears(k0, k1, alpha):
        n = k1 - k0 + 1
        return _fold_clears(world, np.repeat(xy[k0:k1 + 1], C, axis=0), cand[k0:k1 + 1].ravel(), z, vehicle,
                            need, np.array([alpha])).reshape(n, C)

    def where_text(k):
        c, _ = point_clearance_xy(world, xy[k:k + 1], z)
        return (f"at ({xy[k, 0]:.2f}, {xy[k, 1]:.2f}) m (gap {_gap_width(world, xy[k], z, float(c[0])) * 1000:.0f} mm "
                f"between {' and '.join(_nearest_obstacles(world, xy[k], z))})"), 2 * float(c[0])

    free_min = clears(0, K - 1, fold.alpha_min_rad)    # (K, C): heading clears unfolded
    allowed = free_min.copy()
    level = np.zeros(K)
    cores = _false_runs(allowed.any(axis=1))
    ext = int(round(0.4 / step))
    for k0, k1 in cores:
        a, b = max(0, k0 - ext), min(K - 1, k1 + ext)
        for alpha in alphas[1:]:
            ok = clears(a, b, alpha)
            choice, _ = _heading_path(cand[a:b + 1], ok, None, lam, dmax)
            if choice is not None:
                break
        else:
            text, w = where_text((k0 + k1) // 2)
            raise NoPath(f"{world.source}: no fold angle and heading keeps the footprint {margin * 1000:.0f} mm "
                         f"clear {text} along the route (it bends inside the passage or is too narrow)", xy[(k0 + k1) // 2],
                         w, float(width_m(fold.alpha_max_rad, vehicle)) + 2 * margin)
        sel = slice(a, b + 1)
        raise_level = alpha > level[sel]
        allowed[sel] = np.where(raise_level[:, None], ok, allowed[sel])
        level[sel] = np.maximum(level[sel], alpha)
    choice, k_fail = _heading_path(cand, allowed, start_yaw, lam, dmax)
    if choice is None:
        text, w = where_text(min(k_fail, K - 1))
        raise NoPath(f"{world.source}: the vehicle cannot turn fast enough along the route to keep clear {text}",
                     xy[min(k_fail, K - 1)], w, None)
    raw = cand[np.arange(K), choice]
    yaw = np.empty(K)
    prev = float(start_yaw)
    for k in range(K):
        prev = prev + math.remainder(raw[k] - prev, math.pi)
        yaw[k] = prev
    # passages: where the chosen heading does not clear unfolded
    runs = _false_runs(free_min[np.arange(K), choice])
    passages = [_make_passage(world, s, xy, yaw, z, vehicle, need, alphas, k, j) for k, j in runs]
    return s, xy, yaw, passages


def _make_passage(world, s, xy, ys, z, vehicle, need, alphas, k, j) -> Passage:
    ok_all = _fold_clears(world, xy[k:j + 1], ys[k:j + 1], z, vehicle, need, alphas).all(axis=0)
    if not ok_all.any():
        c, _ = point_clearance_xy(world, xy[k:j + 1], z)
        m = int(np.argmin(c))
        sides = _nearest_obstacles(world, xy[k + m], z)
        raise NoPath(f"{world.source}: no single fold angle clears the passage between {' and '.join(sides)} "
                     f"near ({xy[k + m, 0]:.2f}, {xy[k + m, 1]:.2f}) m along its whole length "
                     f"(gap {2 * c[m] * 1000:.0f} mm)", xy[k + m], 2 * float(c[m]), None)
    g = int(np.argmax(ok_all))
    alpha = float(alphas[g])
    if g > 0:       # refine between the last failing and the first clearing grid angle
        lo, hi = float(alphas[g - 1]), alpha
        for _ in range(20):
            mid = 0.5 * (lo + hi)
            if _fold_clears(world, xy[k:j + 1], ys[k:j + 1], z, vehicle, need, np.array([mid])).all():
                hi = mid
            else:
                lo = mid
        alpha = min(math.ceil(hi * 1000.0) / 1000.0, vehicle.fold.alpha_max_rad)
    c, _ = point_clearance_xy(world, xy[k:j + 1], z)
    m = int(np.argmin(c))
    return Passage(float(s[k]), float(s[j]), alpha, _gap_width(world, xy[k + m], z, float(c[m])), tuple(xy[k + m]),
                   tuple(_nearest_obstacles(world, xy[k + m], z)), float(ys[k + m]))


# --------------------------------------------------------------------------- waypoints & times

@dataclass
class _WP:
    s: float
    alpha: float
    kind: str = "path"         # path | fold_start | fold_end | corner | start | goal | hover
    yaw: float | None = None   # overrides the yaw along the curve (rotations in place)
    min_dt: float = 0.0        # smallest duration of the segment ending here


def _level_plan(passages, length, vehicle, settings) -> list:
    """Fold events along the route: list of (s_from, s_to, alpha_from, alpha_to)."""
    peak = DEFAULT_RATE_FRACTION * vehicle.fold.max_rate_rad_s
    v = settings.passage_speed_mps

    def dist(d_alpha):
        return v * (transition_duration(d_alpha, peak, DEFAULT_RAMP_S) + settings.fold_settle_s)

    a0 = vehicle.fold.alpha_min_rad
    # merge passages that are too close for a direct change
    merged = []
    for p in passages:
        if merged:
            q = merged[-1]
            gap = p.s_start_m - q.s_end_m - 2 * settings.entry_buffer_m
            if gap < dist(abs(p.alpha_rad - q.alpha_rad)) + 0.05:
                q.s_end_m = p.s_end_m
                q.alpha_rad = max(q.alpha_rad, p.alpha_rad)
                if p.width_m < q.width_m:
                    q.width_m, q.location_xy, q.obstacles = p.width_m, p.location_xy, p.obstacles
                continue
        merged.append(Passage(p.s_start_m, p.s_end_m, p.alpha_rad, p.width_m, p.location_xy, p.obstacles,
                              p.heading_rad))
    events = []
    level = a0
    for i, p in enumerate(merged):
        entry = p.s_start_m - settings.entry_buffer_m
        exit_ = p.s_end_m + settings.entry_buffer_m
        d_in = dist(abs(p.alpha_rad - level))
        prev_end = events[-1][1] if events else 0.0
        if level == a0:     # otherwise the previous change already went to this passage's alpha
            events.append((max(entry - d_in, prev_end), entry, level, p.alpha_rad))
        nxt = merged[i + 1] if i + 1 < len(merged) else None
        d_out = dist(abs(p.alpha_rad - a0))
        if nxt is not None:
            nxt_entry = nxt.s_start_m - settings.entry_buffer_m
            d_full = d_out + dist(abs(nxt.alpha_rad - a0))
            if exit_ + d_full <= nxt_entry:
                events.append((exit_, exit_ + d_out, p.alpha_rad, a0))
                level = a0
            else:
                events.append((exit_, exit_ + dist(abs(nxt.alpha_rad - p.alpha_rad)), p.alpha_rad, nxt.alpha_rad))
                level = nxt.alpha_rad
        else:
            events.append((exit_, exit_ + d_out, p.alpha_rad, a0))
            level = a0
    return merged, events


def _waypoints(curve: _Curve, events, vehicle, settings) -> list:
    """Waypoints along the curve: path points, one segment per fold change, sharp corners.

    A fold change (s_from, s_to, alpha_from, alpha_to) becomes a waypoint at s_from holding
    alpha_from and one at s_to with alpha_to, with nothing in between (the transition starts at
    the first and is complete by the second, see :mod:`morpho_trajectory.fold`). A change that
    would start before the start or end after the goal is done hovering there.
    """
    a0 = vehicle.fold.alpha_min_rad
    L = curve.length
    peak = DEFAULT_RATE_FRACTION * vehicle.fold.max_rate_rad_s

    def duration(a_from, a_to):
        return transition_duration(abs(a_to - a_from), peak, DEFAULT_RAMP_S) + settings.fold_settle_s

    start_alpha = events[0][2] if events else a0
    pre, post, anchors = [], [], []          # anchors: (s, kind, alpha, min_dt)
    for s0, s1, a_from, a_to in events:
        s0 = max(s0, 0.0)
        if s1 <= 0.05:
            pre.append((a_to, duration(a_from, a_to)))
        elif s0 >= L - 0.05:
            post.append((a_to, duration(a_from, a_to)))
        else:
            anchors.append((s0, "fold_start", a_from, 0.0))
            anchors.append((min(s1, L), "fold_end", a_to, duration(a_from, a_to)))
    for sc in curve.corners:
        anchors.append((sc, "corner", None, 0.0))
    anchors.sort(key=lambda a: a[0])
    alpha = start_alpha
    for a_to, _ in pre:
        alpha = a_to
    wps = [_WP(0.0, start_alpha, "start")]
    for a_to, dt in pre:
        wps.append(_WP(0.0, a_to, "hover", min_dt=dt))
    prev_s, prev_kind = 0.0, "start"
    for s_b, kind, a_b, dt in anchors + [(L, "goal", None, 0.0)]:
        gap = s_b - prev_s
        transition = prev_kind == "fold_start" and kind == "fold_end"
        if not transition and gap > 0.0:
            kappa = float(np.interp(np.linspace(prev_s, s_b, 50), curve.s, curve.curvature).max())
            spacing = settings.waypoint_spacing_m
            if kappa > 0:
                spacing = min(spacing, max(0.08, 0.6 / kappa))
            n_in = max(0, int(math.ceil(gap / spacing)) - 1)
            for q in range(1, n_in + 1):
                wps.append(_WP(prev_s + gap * q / (n_in + 1), alpha))
        if kind == "fold_end":
            alpha = a_b
        if kind == "fold_start" and s_b - prev_s < 0.01 and wps[-1].min_dt == 0.0:
            wps[-1].kind = "fold_start"                       # starts where the last waypoint is
        elif kind == "goal" and s_b - prev_s < 0.01 and len(wps) > 1 and wps[-1].kind != "hover":
            wps[-1] = _WP(L, wps[-1].alpha, "goal", min_dt=wps[-1].min_dt)
        else:
            wps.append(_WP(s_b, alpha, kind, min_dt=dt))
        prev_s, prev_kind = s_b, kind
    for a_to, dt in post:
        wps.append(_WP(L, a_to, "hover", min_dt=dt))
    return wps


def _speed_profile(curve: _Curve, slow_spans, settings, yaw_per_m=None) -> np.ndarray:
    """Speed along the curve: cruise, slower around passages, on arcs (lateral acceleration)
    and where the heading turns (yaw rate), accelerating from and to rest."""
    v = np.full(curve.s.shape, settings.cruise_speed_mps)
    for a, b in slow_spans:
        v[(curve.s >= a) & (curve.s <= b)] = min(settings.cruise_speed_mps, settings.passage_speed_mps)
    k = np.maximum(curve.curvature, 1e-9)
    v = np.minimum(v, np.sqrt(settings.lateral_accel_mps2 / k))
    if yaw_per_m is not None:
        v = np.minimum(v, settings.yaw_rate_rad_s / np.maximum(yaw_per_m, 1e-9))
    for sc in curve.corners:
        v[np.argmin(np.abs(curve.s - sc))] = 0.0
    v[0] = v[-1] = 0.0
    ds = np.diff(curve.s)
    a2 = 2.0 * settings.accel_mps2
    for i in range(1, len(v)):
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + a2 * ds[i - 1]))
    for i in range(len(v) - 2, -1, -1):
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + a2 * ds[i]))
    return v


def _times(curve, v, wps, yaw_of, settings) -> np.ndarray:
    ds = np.diff(curve.s)
    dt = 2.0 * ds / np.maximum(v[1:] + v[:-1], 1e-6)
    t_of_s = np.concatenate([[0.0], np.cumsum(dt)])
    ts = [0.0]
    for prev, w in zip(wps[:-1], wps[1:]):
        base = float(np.interp(w.s, curve.s, t_of_s) - np.interp(prev.s, curve.s, t_of_s))
        turn = abs(yaw_of(w) - yaw_of(prev)) / settings.yaw_rate_rad_s
        ts.append(ts[-1] + max(base, w.min_dt, turn, 0.3 if w.s - prev.s < 1e-6 else 0.05))
    return np.array(ts)


# --------------------------------------------------------------------------- main entry

def plan_with_details(world: World, vehicle: Vehicle, margin_m: float = DEFAULT_MARGIN_M,
                      settings: PlannerSettings | None = None) -> PlanResult:
    """Plan and verify; return the mission together with the route, passages and clearance."""
    settings = settings or PlannerSettings()
    margin_m = check_margin(margin_m, "<planner>", "margin_m")
    z = float(world.start_ned[2])
    if abs(world.goal_ned[2] - z) > 1e-6:
        raise ConfigError(world.source, "goal", list(world.goal_ned),
                          f"the planner flies at the start's altitude (z = {z}); the goal's z must be the same")
    fold = vehicle.fold
    res = settings.resolution_m
    grid = _Grid(world, z, res)
    w_min = float(width_m(fold.alpha_max_rad, vehicle))
    r_min = 0.5 * w_min + margin_m
    circum = vehicle.geometry.arm_length_m + 0.5 * vehicle.geometry.footprint_diameter_m
    open_clearance = circum + margin_m + settings.free_buffer_m
    free = grid.clearance >= r_min
    if not free[grid.cell(world.start_ned)] or not free[grid.cell(world.goal_ned)]:
        raise _no_path_error(world, grid, vehicle, margin_m, r_min, z)
    graph = _RouteGraph(grid, free, settings, open_clearance)
    if graph.route(world.start_ned, world.goal_ned) is None:
        raise _no_path_error(world, grid, vehicle, margin_m, r_min, z)
    poly, protected = _aligned_polyline(world, graph, z, vehicle, margin_m, r_min, open_clearance, settings)
    route = poly
    # required clearance of each polyline leg = what it has (capped), less a tolerance
    c_poly = np.minimum(point_clearance_xy(world, poly, z)[0], open_clearance)
    req = [min(c_poly[i], c_poly[i + 1], _segment_clearance(world, poly[i], poly[i + 1], z, 0.5 * res).min()) - 0.01
           for i in range(len(poly) - 1)]
    curve = _smooth(world, poly, z, req, settings, protected)
    s_yaw, _, yaw, raw_passages = _heading_and_passages(world, curve, z, vehicle, margin_m, world.start_yaw_rad,
                                                        settings)
    passages, events = _level_plan(raw_passages, curve.length, vehicle, settings)
    # alpha held or changing between passages is not assumed safe: the verification below proves it
    wps = _waypoints(curve, events, vehicle, settings)
    slow = [(e[0] - 0.2, e[1] + 0.2) for e in events] + [(p.s_start_m - 0.3, p.s_end_m + 0.3) for p in passages]
    turn_rate = np.abs(np.gradient(yaw, s_yaw)) if len(s_yaw) > 1 else np.zeros(1)
    turn_rate = ndimage.maximum_filter1d(turn_rate, size=9)          # +-8 cm around each turn
    v = _speed_profile(curve, slow, settings, np.interp(curve.s, s_yaw, turn_rate))

    wps[0].yaw = float(world.start_yaw_rad)      # start as the vehicle stands; turn on the way

    def yaw_of(w):
        return float(np.interp(w.s, s_yaw, yaw)) if w.yaw is None else w.yaw

    repairs = 0
    time_scale = 1.0
    while True:
        times = _times(curve, v, wps, yaw_of, settings) * time_scale
        xy = curve.at([w.s for w in wps])
        mission = Mission("snap", [
            Waypoint((float(p[0]), float(p[1]), z), float(t), yaw_of(w), float(w.alpha),
                     stop=(w.kind in ("corner", "hover")))
            for w, p, t in zip(wps, xy, times)], source=world.source,
            description=_describe(world, margin_m, passages))
        # verify what will be written: the mission as rounded by the file format
        mission = mission_from_dict(mission_to_dict(mission), world.source)
        traj = solve_mission(mission, vehicle)
        ts, smp, c, obs, gap = _verify_samples(traj, world, vehicle, settings.verify_dt_s)
        bad = c < margin_m + gap
        if not bad.any():
            try:
                check_feasibility(traj, vehicle)
            except ValueError:
                if repairs >= settings.max_repairs:
                    raise
                time_scale *= 1.2
                repairs += 1
                continue
            break
        if repairs >= settings.max_repairs:
            k = int(np.argmin(c))
            p = smp["pos_ned"][k]
            raise NoPath(f"{world.source}: could not verify the planned trajectory: at t = {ts[k]:.2f} s, "
                         f"({p[0]:.2f}, {p[1]:.2f}) m, the footprint is {c[k] * 1000:.1f} mm from "
                         f"{obstacle_name(world, int(obs[k]))} (margin {margin_m * 1000:.0f} mm + "
                         f"{gap * 1000:.1f} mm sampling allowance) after "
                         f"{repairs} repairs", p[:2], None, None)
        segs = sorted(set(int(i) for i in traj.segment_index(ts[bad])))
        new = list(wps)
        for sgi in reversed(segs):          # back to front keeps the indices valid
            a, b = wps[sgi], wps[sgi + 1]
            if b.s - a.s < 0.02:
                continue                    # a hover segment: nothing to straighten
            s_mid = 0.5 * (a.s + b.s)
            if a.alpha != b.alpha:
                # a fold change: the half nearer the passage keeps the more folded angle
                keep = max(a.alpha, b.alpha)
                if keep == b.alpha:          # folding: now complete by the midpoint
                    new.insert(sgi + 1, _WP(s_mid, b.alpha, "path", min_dt=b.min_dt))
                    new[sgi + 2] = _WP(b.s, b.alpha, b.kind)
                else:                        # unfolding: now starts at the midpoint
                    new.insert(sgi + 1, _WP(s_mid, a.alpha, "path"))
            else:
                new.insert(sgi + 1, _WP(s_mid, a.alpha, "path"))
        if len(new) == len(wps):
            time_scale *= 1.2
        wps = new
        repairs += 1
    min_c = float(c.min()) - gap      # proven lower bound between the samples too
    return PlanResult(mission, traj, passages, curve.xy, route, min_c, margin_m, repairs, settings)


def _verify_samples(traj, world, vehicle, dt_s):
    """Clearance of the footprint sampled every dt_s, and the most it can dip between samples.

    Clearance is 1-Lipschitz in the position of each footprint point; no point moves faster
    than |v| + |yaw rate| R + |alpha rate| l / 2 (R = hub radius + disc radius), so between two
    samples the clearance is at least the samples' minus half the largest step. Requiring
    clearance >= margin + that half-step at the samples proves it for the continuous trajectory.
    """
    ts = np.arange(0.0, traj.duration_s + 1e-9, dt_s)
    smp = traj.sample_many(ts)
    c, obs = clearance_many(world, smp["pos_ned"], smp["yaw_rad"], smp["alpha_rad"], vehicle, return_obstacle=True)
    g = vehicle.geometry
    speed = (np.linalg.norm(smp["vel_ned"], axis=1).max()
             + np.abs(smp["yaw_rate_rad_s"]).max() * (g.arm_length_m + 0.5 * g.footprint_diameter_m)
             + np.abs(smp["alpha_rate_rad_s"]).max() * 0.5 * g.arm_length_m)
    return ts, smp, c, obs, 0.5 * speed * dt_s


def _describe(world: World, margin: float, passages) -> str:
    parts = [f"{p.width_m * 1000:.0f} mm at ({p.location_xy[0]:.2f}, {p.location_xy[1]:.2f}) -> alpha {p.alpha_rad:.3f}"
             for p in passages]
    return (f"planned by morpho plan from {world.source} with a {margin * 1000:.0f} mm margin; passages: "
            + ("; ".join(parts) if parts else "none"))


def plan(world: World, vehicle: Vehicle, margin_m: float = DEFAULT_MARGIN_M,
         settings: PlannerSettings | None = None) -> Mission:
    """Plan a verified narrow-gap mission through ``world`` (see the module docstring)."""
    return plan_with_details(world, vehicle, margin_m, settings).mission


__all__ = ["DEFAULT_MARGIN_M", "MARGIN_RANGE_M", "check_margin", "NoPath", "Passage", "PlanResult", "PlannerSettings", "plan",
           "plan_with_details"]
