"""``morpho bag animate``: a run rendered as an animated top view (GIF, or MP4 with ffmpeg).

The view is the map seen from above, east to the right and north up (ENU, as RViz and
Foxglove show ``map``): the world's walls and flight area, the planned path (the recorded
trajectory setpoints), the flown trail so far, and the vehicle as it was: the real
footprint (the outline of the envelope discs, :func:`morpho_model.parts.footprint_outline_frd`)
at the recorded fold angle, both arms and the four propeller discs, projected with the full
attitude. Time, alpha and width are written on every frame. Pure: matplotlib and the bag
readers; no rclpy.

The walls come from ``--world``, else from the bag's own ``/morpho/viz/world`` markers (any
bag recorded with the visualizer running). An output ending in ``.png`` is one still at
``--at`` (default: the moment of the deepest fold).
"""
from __future__ import annotations

import math
import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from morpho_model.config import ConfigError
from morpho_model.geometry import rotor_positions_frd
from morpho_model.parts import footprint_outline_frd
from morpho_msgs_py import frames

from .flight_data import FlightData

FORMATS = (".gif", ".mp4", ".png")
LIMITS = {"fps": (1.0, 60.0), "speed": (0.05, 100.0), "dpi": (20, 300)}


@dataclass(frozen=True)
class Walls:
    """Obstacles [(name, min_ned, max_ned)] and the flight area (min_ned, max_ned) or None."""

    boxes: list
    bounds: tuple | None
    source: str


def walls_from_world(world) -> Walls:
    return Walls([(b.name, tuple(b.min_ned), tuple(b.max_ned)) for b in world.obstacles],
                 (tuple(world.bounds_min_ned), tuple(world.bounds_max_ned)), world.source)


def walls_from_bag(path: Path) -> Walls | None:
    """The newest ``/morpho/viz/world`` MarkerArray of the bag back in map_ned, or None."""
    from .bags import bag_messages, decode, open_bag

    with open_bag(path) as reader:
        conns = [c for c in reader.connections if c.topic == "/morpho/viz/world"]
        if not conns:                 # (an empty list would mean every connection to rosbags)
            return None
        last = None
        for conn, t_ns, raw in bag_messages(reader, path, conns):
            last = decode(reader, path, conn, raw, t_ns)
    if last is None:
        return None
    boxes, bounds = [], None
    names = {m.id: m.text for m in last.markers if m.ns == "wall_names"}
    for m in last.markers:
        if m.ns == "walls":
            c = frames.position_to_ned([m.pose.position.x, m.pose.position.y, m.pose.position.z], "enu")
            half = 0.5 * np.abs(frames.vec_enu_to_ned([m.scale.x, m.scale.y, m.scale.z]))
            boxes.append((names.get(m.id, f"wall {m.id}"), tuple(c - half), tuple(c + half)))
        elif m.ns == "bounds" and m.points:
            pts = np.array([frames.position_to_ned([p.x, p.y, p.z], "enu") for p in m.points])
            bounds = (tuple(pts.min(axis=0)), tuple(pts.max(axis=0)))
    return Walls(boxes, bounds, f"{path} (/morpho/viz/world)")


@dataclass
class Track:
    """What is drawn per frame, on the odometry's time base (map_ned, FRD -> NED)."""

    t: np.ndarray               # (N,) s, from 0
    pos_ned: np.ndarray         # (N, 3)
    R_ned_frd: np.ndarray       # (N, 3, 3)
    alpha_rad: np.ndarray       # (N,) fold state interpolated at the odometry times
    path_ned: np.ndarray        # (M, 3) planned path (setpoints)
    t0: float


def track_from_flight(flight: FlightData, vehicle) -> Track:
    o = flight.odometry
    if len(o) < 2:
        raise ValueError(f"{flight.path}: field /morpho/odometry has {len(o)} messages: nothing to animate "
                         "(the bag needs the state estimator's odometry)")
    t0 = float(o.t[0])
    fs = flight.fold_state
    if len(fs):
        alpha = np.interp(o.t, fs.t, fs.values["alpha_rad"])
    else:
        alpha = np.full(len(o), vehicle.fold.alpha_min_rad)
    return Track(o.t - t0, o.values["pos_ned"], frames.quat_to_matrix(o.values["quat_xyzw"]), alpha,
                 flight.trajectory.values["pos_ned"] if len(flight.trajectory) else np.zeros((0, 3)), t0)


def frame_times(track: Track, fps: float, speed: float, t_from: float | None = None,
                t_to: float | None = None) -> np.ndarray:
    """Times (s from the start) of the frames: ``speed`` seconds of flight per second of video."""
    lo = 0.0 if t_from is None else max(0.0, t_from)
    hi = float(track.t[-1]) if t_to is None else min(float(track.t[-1]), t_to)
    if not hi > lo:
        raise ValueError(f"--from/--to: empty time range [{lo:.2f}, {hi:.2f}] s (the run lasts "
                         f"{track.t[-1]:.2f} s)")
    return np.arange(lo, hi + 1e-9, speed / fps)


class _VehicleArtists:
    """The vehicle drawn in one axes: footprint, arms, propeller discs."""

    def __init__(self, ax, vehicle, label: bool):
        from matplotlib.patches import Circle, Polygon

        self.footprint = Polygon(np.zeros((3, 2)), closed=True, fc="tab:green", ec="darkgreen", alpha=0.35,
                                 lw=1.0, label="footprint" if label else None, zorder=3)
        ax.add_patch(self.footprint)
        (self.upper,) = ax.plot([], [], color="#3373d9", lw=2.5, zorder=4, label="upper arm" if label else None)
        (self.lower,) = ax.plot([], [], color="#f28c1a", lw=2.5, zorder=4, label="lower arm" if label else None)
        r = 0.5 * vehicle.geometry.prop_diameter_m
        self.props = [Circle((0, 0), r, fc="#d92626" if i in (0, 2) else "#404040", alpha=0.45, lw=0, zorder=5)
                      for i in range(4)]
        for c in self.props:
            ax.add_patch(c)

    def set(self, ring_ne, hubs_ne) -> None:
        self.footprint.set_xy(ring_ne[:, [1, 0]])
        self.upper.set_data(hubs_ne[[1, 0], 1], hubs_ne[[1, 0], 0])
        self.lower.set_data(hubs_ne[[3, 2], 1], hubs_ne[[3, 2], 0])
        for c, h in zip(self.props, hubs_ne):
            c.center = (h[1], h[0])


class TopView:
    """The figure: the whole map on the left, a window that follows the vehicle on the
    right (``zoom_m`` across), both seen from above; :meth:`draw` moves them to one time."""

    def __init__(self, track: Track, vehicle, walls: Walls | None, dpi: int, zoom_m: float = 1.6):
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        self.track, self.vehicle, self.zoom_m = track, vehicle, zoom_m
        self.plt = plt
        lo, hi = self._extent(walls)
        self.fig, (ax, zx) = plt.subplots(1, 2, figsize=(9.6, 5.4), dpi=dpi)
        self.ax, self.zx = ax, zx
        for a in (ax, zx):
            self._scene(a, walls)
            a.set_aspect("equal")
            a.grid(alpha=0.3)
            a.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_xlim(lo[1], hi[1])
        ax.set_ylim(lo[0], hi[0])
        (self.trail,) = ax.plot([], [], color="tab:orange", lw=1.5, label="flown")
        (self.trail_zoom,) = zx.plot([], [], color="tab:orange", lw=1.5)
        self.vehicles = [_VehicleArtists(ax, vehicle, label=False), _VehicleArtists(zx, vehicle, label=True)]
        ax.legend(loc="lower right", fontsize=7)
        zx.legend(loc="lower right", fontsize=7)
        ax.set_title("map (ENU), seen from above", fontsize=9)
        zx.set_title(f"following the vehicle ({zoom_m:.1f} m across)", fontsize=9)
        self.text = self.fig.suptitle("", family="monospace", fontsize=10)
        self.fig.tight_layout()

    def _extent(self, walls: Walls | None):
        pts = [self.track.pos_ned[:, :2]]
        if len(self.track.path_ned):
            pts.append(self.track.path_ned[:, :2])
        if walls is not None and walls.bounds is not None:
            pts.append(np.array([walls.bounds[0][:2], walls.bounds[1][:2]]))
        p = np.vstack(pts)
        return p.min(axis=0) - 0.3, p.max(axis=0) + 0.3

    def _scene(self, ax, walls: Walls | None) -> None:
        from matplotlib.patches import Rectangle

        if walls is not None:
            for _, lo, hi in walls.boxes:
                ax.add_patch(Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], color="tab:red",
                                       alpha=0.55, lw=0))
            if walls.bounds is not None:
                lo, hi = walls.bounds
                ax.add_patch(Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False, color="tab:red"))
        if len(self.track.path_ned):
            ax.plot(self.track.path_ned[:, 1], self.track.path_ned[:, 0], "--", color="tab:blue", lw=1,
                    label="planned")

    def draw(self, t: float) -> None:
        from morpho_model.footprint import width_m

        tr, v = self.track, self.vehicle
        i = int(np.clip(np.searchsorted(tr.t, t, side="right") - 1, 0, len(tr.t) - 1))
        p, R, alpha = tr.pos_ned[i], tr.R_ned_frd[i], float(tr.alpha_rad[i])
        ring = footprint_outline_frd(alpha, v, points_per_arc=10)
        ring_ne = (R @ np.column_stack([ring, np.zeros(len(ring))]).T).T + p        # projected, NED
        hubs_ne = (R @ rotor_positions_frd(alpha, v).T).T + p
        for artists in self.vehicles:
            artists.set(ring_ne, hubs_ne)
        self.trail.set_data(tr.pos_ned[: i + 1, 1], tr.pos_ned[: i + 1, 0])
        self.trail_zoom.set_data(tr.pos_ned[: i + 1, 1], tr.pos_ned[: i + 1, 0])
        h = 0.5 * self.zoom_m
        self.zx.set_xlim(p[1] - h, p[1] + h)
        self.zx.set_ylim(p[0] - h, p[0] + h)
        self.text.set_text(f"t {t:6.2f} s  alpha {math.degrees(alpha):5.1f} deg  "
                           f"width {1000 * float(width_m(alpha, v)):3.0f} mm")

    def close(self) -> None:
        self.plt.close(self.fig)


def _write_gif(fig, frames, out: Path, fps: float) -> None:
    """Stream the frames into a GIF with Pillow: each is rendered when the encoder asks for
    it (matplotlib's PillowWriter keeps every frame as RGBA until the end: 1.3 MB a frame
    at the default size)."""
    from PIL import Image

    def image():
        fig.canvas.draw()
        w, h = fig.canvas.get_width_height()
        return Image.frombuffer("RGBA", (w, h), fig.canvas.buffer_rgba(), "raw", "RGBA", 0, 1).convert("RGB")

    it = iter(frames)
    next(it)
    first = image()
    rest = (image() for _ in it)
    first.save(out, save_all=True, append_images=rest, duration=int(round(1000.0 / fps)), loop=0, optimize=False)


def render(track: Track, vehicle, walls: Walls | None, out: Path, *, fps: float = 15.0, speed: float = 2.0,
           dpi: int = 80, t_from: float | None = None, t_to: float | None = None, at: float | None = None,
           progress=None) -> dict:
    """Write ``out`` (.gif, .mp4, or a .png still); returns {frames, seconds_of_flight, path}."""
    suffix = out.suffix.lower()
    view = TopView(track, vehicle, walls, dpi)
    try:
        if suffix == ".png":
            t = float(track.t[int(np.argmax(track.alpha_rad))]) if at is None else at
            view.draw(min(max(t, 0.0), float(track.t[-1])))
            view.fig.savefig(out, dpi=dpi)
            return {"frames": 1, "t_s": t, "path": str(out)}
        times = frame_times(track, fps, speed, t_from, t_to)
        step = max(1, len(times) // 10)

        def frames():
            for k, t in enumerate(times):
                view.draw(float(t))
                yield k, t
                if progress is not None and (k % step == 0 or k == len(times) - 1):
                    progress(f"frame {k + 1}/{len(times)} ({100 * (k + 1) // len(times)} %), t = {t:.1f} s")

        if suffix == ".gif":
            _write_gif(view.fig, frames(), out, fps)
        else:
            from matplotlib import animation

            writer = animation.FFMpegWriter(fps=fps)
            with writer.saving(view.fig, str(out), dpi):
                for _ in frames():
                    writer.grab_frame()
        return {"frames": len(times), "seconds_of_flight": float(times[-1] - times[0]), "path": str(out)}
    finally:
        view.close()


def check_options(out: Path, fps: float, speed: float, dpi: int) -> None:
    """Bad options: one ConfigError naming the option and the value."""
    suffix = out.suffix.lower()
    if suffix not in FORMATS:
        raise ConfigError("<command line>", "--out", str(out), f"must end in one of {list(FORMATS)}")
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ConfigError("<command line>", "--out", str(out),
                          "MP4 needs ffmpeg, which is not installed here: write a .gif instead, or install ffmpeg")
    for name, value in (("fps", fps), ("speed", speed), ("dpi", dpi)):
        lo, hi = LIMITS[name]
        if not (math.isfinite(value) and lo <= value <= hi):
            raise ConfigError("<command line>", f"--{name}", value, f"must be in [{lo}, {hi}]")
    if not out.parent.is_dir():
        raise ConfigError("<command line>", "--out", str(out), f"directory {out.parent} does not exist")


def resolve_bag(path: Path) -> Path:
    """A run directory (with ``bag/``) or a bag directory / file."""
    if not path.exists():
        raise FileNotFoundError(f"{path} does not exist (give a run directory or a bag)")
    if path.is_dir() and not (path / "metadata.yaml").exists() and (path / "bag").is_dir():
        return path / "bag"
    return path


def animate_main(args) -> int:
    from morpho_model.vehicle import load_vehicle

    from .flight_data import load_flight

    try:
        check_options(args.out, args.fps, args.speed, args.dpi)
        for name, value in (("--from", args.t_from), ("--to", args.t_to), ("--at", args.at)):
            if value is not None and not math.isfinite(value):
                raise ConfigError("<command line>", name, value, "must be a finite number of seconds")
        bag = resolve_bag(args.run)
        vehicle = load_vehicle(args.vehicle)
        flight = load_flight(bag)           # first: a file that is no bag fails here, exit 2
        if args.world:
            from morpho_trajectory.world import load_world

            walls = walls_from_world(load_world(args.world))
        else:
            walls = walls_from_bag(bag)
        track = track_from_flight(flight, vehicle)
        if args.out.suffix.lower() != ".png":
            frame_times(track, args.fps, args.speed, args.t_from, args.t_to)     # a bad range fails here
    except (FileNotFoundError, ValueError, ConfigError) as exc:
        print(f"morpho bag animate: {exc}", file=sys.stderr)
        return 2
    if walls is None:
        print("morpho bag animate: no walls (the bag has no /morpho/viz/world; pass --world)", file=sys.stderr)
    result = render(track, vehicle, walls, args.out, fps=args.fps, speed=args.speed, dpi=args.dpi,
                    t_from=args.t_from, t_to=args.t_to, at=args.at, progress=lambda s: print(s, flush=True))
    print(f"wrote {result['path']} ({result['frames']} frame{'s' if result['frames'] != 1 else ''})")
    return 0
