"""Plots of trajectories and plans (matplotlib, imported only when plotting).

Top views use the paper's convention for map_ned: east (y) to the right, north (x) up.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from morpho_model.footprint import width_m
from morpho_model.vehicle import Vehicle

from .clearance import footprint_hubs_xy
from .feasibility import limit_quantities, sample_times


def _plt():
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg", "ps", "cairo"):
        try:
            matplotlib.use("Agg")
        except Exception:  # pragma: no cover - a backend is already active
            pass
    import matplotlib.pyplot as plt

    return plt


def _draw_footprints(ax, traj, vehicle: Vehicle, times, color="0.25"):
    s = traj.sample_many(times)
    hubs = footprint_hubs_xy(s["pos_ned"], s["yaw_rad"], s["alpha_rad"], vehicle)
    r = 0.5 * vehicle.geometry.footprint_diameter_m
    from matplotlib.patches import Circle

    for h in hubs:
        ax.plot([h[0, 1], h[1, 1]], [h[0, 0], h[1, 0]], color=color, lw=0.8)
        ax.plot([h[2, 1], h[3, 1]], [h[2, 0], h[3, 0]], color=color, lw=0.8)
        for c in h:
            ax.add_patch(Circle((c[1], c[0]), r, fill=False, lw=0.6, color=color))


def _path_by_alpha(ax, fig, traj, vehicle, label="trajectory"):
    from matplotlib.collections import LineCollection

    ts = np.linspace(0.0, traj.duration_s, 1500)
    s = traj.sample_many(ts)
    pts = s["pos_ned"][:, [1, 0]]
    segs = np.stack([pts[:-1], pts[1:]], axis=1)
    lc = LineCollection(segs, cmap="viridis", linewidths=2.0)
    lc.set_array(s["alpha_rad"][:-1])
    lc.set_clim(vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad)
    ax.add_collection(lc)
    fig.colorbar(lc, ax=ax, label="fold angle alpha [rad]", shrink=0.8)
    wp = traj.waypoint_pos_ned
    ax.plot(wp[:, 1], wp[:, 0], "k.", ms=3, label="waypoints")
    return s


def plot_trajectory(traj, vehicle: Vehicle, out_dir, stem: str) -> list:
    """Write ``<stem>_xy.png`` (top view, colour = alpha, footprints) and ``<stem>_time.png``."""
    plt = _plt()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []

    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    _path_by_alpha(ax, fig, traj, vehicle)
    n_snap = int(np.clip(traj.duration_s / 2.5, 4, 14))
    _draw_footprints(ax, traj, vehicle, np.linspace(0.0, traj.duration_s, n_snap))
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.15)
    ax.set_xlabel("y (east) [m]")
    ax.set_ylabel("x (north) [m]")
    ax.set_title(f"{stem}: top view ({traj.order}, {traj.duration_s:.1f} s)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    files.append(out_dir / f"{stem}_xy.png")
    fig.savefig(files[-1], dpi=90)
    plt.close(fig)

    ts = sample_times(traj, 0.02)
    s = traj.sample_many(ts)
    q = limit_quantities(s, vehicle)
    fig, axes = plt.subplots(4, 1, figsize=(7.5, 8.0), sharex=True)
    for k, name in enumerate("xyz"):
        axes[0].plot(ts, s["pos_ned"][:, k], label=name)
    axes[0].set_ylabel("position [m]")
    axes[0].legend(loc="upper right", ncol=3, fontsize=8)
    axes[1].plot(ts, np.linalg.norm(s["vel_ned"], axis=1), label="speed [m/s]")
    axes[1].plot(ts, np.linalg.norm(s["acc_ned"], axis=1), label="|acc| [m/s^2]")
    axes[1].axhline(vehicle.limits.max_speed_mps, color="C0", ls=":", lw=0.8)
    axes[1].legend(loc="upper right", fontsize=8)
    axes[2].plot(ts, s["yaw_rad"], label="yaw [rad]")
    axes[2].plot(ts, s["alpha_rad"], label="alpha [rad]")
    axes[2].plot(ts, s["alpha_rate_rad_s"], label="alpha rate [rad/s]", lw=0.8)
    axes[2].legend(loc="upper right", fontsize=8)
    axes[3].plot(ts, q["rotor thrust fraction"][0], label="largest rotor thrust / max")
    axes[3].axhline(vehicle.limits.max_thrust_fraction, color="C0", ls=":", lw=0.8)
    axes[3].plot(ts, np.degrees(q["tilt"][0]) / 100.0, label="tilt [deg / 100]")
    axes[3].legend(loc="upper right", fontsize=8)
    axes[3].set_xlabel("t [s]")
    for a in axes:
        a.grid(alpha=0.3)
        for t in traj.times_s:
            a.axvline(t, color="0.85", lw=0.5, zorder=0)
    fig.suptitle(f"{stem}: {traj.order} trajectory and fold schedule")
    fig.tight_layout()
    files.append(out_dir / f"{stem}_time.png")
    fig.savefig(files[-1], dpi=80)
    plt.close(fig)
    return files


def _cspace_layers(ax, world, vehicle, with_labels=True):
    from matplotlib.patches import FancyBboxPatch, Rectangle

    layers = ((0.5 * float(width_m(vehicle.fold.alpha_min_rad, vehicle)), "#f5d142", "C-space obstacle, alpha = 0"),
              (0.5 * float(width_m(vehicle.fold.alpha_max_rad, vehicle)), "#6cc36c", "C-space obstacle, alpha = pi/2"))
    for r, color, label in layers:
        for i, b in enumerate(world.obstacles):
            ax.add_patch(FancyBboxPatch((b.min_ned[1], b.min_ned[0]), b.max_ned[1] - b.min_ned[1],
                                        b.max_ned[0] - b.min_ned[0], boxstyle=f"round,pad={r},rounding_size={r}",
                                        fc=color, ec="none", label=label if (i == 0 and with_labels) else None))
    for i, b in enumerate(world.obstacles):
        ax.add_patch(Rectangle((b.min_ned[1], b.min_ned[0]), b.max_ned[1] - b.min_ned[1], b.max_ned[0] - b.min_ned[0],
                               fc="#d62728", ec="none", label="obstacles" if (i == 0 and with_labels) else None))
    bmin, bmax = world.bounds_min_ned, world.bounds_max_ned
    ax.add_patch(Rectangle((bmin[1], bmin[0]), bmax[1] - bmin[1], bmax[0] - bmin[0], fill=False, ec="k", lw=1.0))


def plot_configuration_space(world, vehicle: Vehicle, traj, path_file, *, margin_m: float = 0.0,
                             passages=(), route_xy=None) -> Path:
    """The paper's configuration-space figure for a planned world.

    Obstacles (red) inflated by the vehicle's half-width at alpha = 0 (yellow) and at
    alpha = pi/2 (green), the planned trajectory coloured by alpha, and the footprint
    (rotor discs and arms) at the start and end of every fold change and at each passage.
    With passages, a second panel zooms on the narrowest one.
    """
    plt = _plt()
    zoom = min(passages, key=lambda p: p.width_m) if passages else None
    fig, axes = plt.subplots(1, 2 if zoom else 1, figsize=(11.0 if zoom else 7.0, 7.0),
                             gridspec_kw={"width_ratios": [1.25, 1]} if zoom else None)
    axes = np.atleast_1d(axes)
    snaps = []
    if passages:
        s_all = traj.sample_many(np.linspace(0.0, traj.duration_s, 3000))
        for p in passages:
            d = np.linalg.norm(s_all["pos_ned"][:, :2] - np.asarray(p.location_xy), axis=1)
            snaps.append(float(s_all["t_s"][int(np.argmin(d))]))
    fold_times = [e.end_s for e in traj.fold_events] + [e.start_s for e in traj.fold_events]
    snap_times = np.array(sorted(set(snaps + fold_times + [0.0, traj.duration_s])))
    for n, ax in enumerate(axes):
        _cspace_layers(ax, world, vehicle, with_labels=(n == 0))
        if route_xy is not None:
            ax.plot(route_xy[:, 1], route_xy[:, 0], color="0.5", lw=0.8, ls="--",
                    label="route (polyline)" if n == 0 else None)
        if n == 0:
            _path_by_alpha(ax, fig, traj, vehicle)
        else:
            from matplotlib.collections import LineCollection

            ts = np.linspace(0.0, traj.duration_s, 3000)
            s = traj.sample_many(ts)
            pts = s["pos_ned"][:, [1, 0]]
            lc = LineCollection(np.stack([pts[:-1], pts[1:]], axis=1), cmap="viridis", linewidths=2.0)
            lc.set_array(s["alpha_rad"][:-1])
            lc.set_clim(vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad)
            ax.add_collection(lc)
        times = snap_times
        if n == 1:
            s_all = traj.sample_many(np.linspace(0.0, traj.duration_s, 3000))
            d = np.linalg.norm(s_all["pos_ned"][:, :2] - np.asarray(zoom.location_xy), axis=1)
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(s_all["pos_ned"], axis=0), axis=1))])
            k0 = int(np.argmin(d))
            targets = arc[k0] + np.array([-0.6, -0.3, 0.0, 0.3, 0.6])
            times = np.interp(targets, arc, s_all["t_s"])
        _draw_footprints(ax, traj, vehicle, times)
        ax.set_aspect("equal")
        ax.set_xlabel("y (east) [m]")
        ax.set_ylabel("x (north) [m]")
        ax.grid(alpha=0.25)
    ax = axes[0]
    bmin, bmax = world.bounds_min_ned, world.bounds_max_ned
    ax.plot(world.start_ned[1], world.start_ned[0], "ko", ms=6, label="start")
    ax.plot(world.goal_ned[1], world.goal_ned[0], "k*", ms=10, label="goal")
    for p in passages:
        ax.annotate(f"{p.width_m * 1000:.0f} mm gap\nalpha {p.alpha_rad:.2f} rad",
                    (p.location_xy[1], p.location_xy[0]), xytext=(12, -22), textcoords="offset points", fontsize=8,
                    arrowprops=dict(arrowstyle="-", lw=0.5))
    ax.set_xlim(bmin[1] - 0.1, bmax[1] + 0.1)
    ax.set_ylim(bmin[0] - 0.1, bmax[0] + 0.1)
    ax.set_title(f"{world.name}: configuration space and plan (margin {margin_m * 1000:.0f} mm, "
                 f"{traj.duration_s:.1f} s)", fontsize=10)
    ax.legend(loc="lower left", fontsize=7, framealpha=0.9)
    if zoom:
        cx, cy = zoom.location_xy
        axes[1].set_xlim(cy - 0.6, cy + 0.6)
        axes[1].set_ylim(cx - 0.75, cx + 0.75)
        axes[1].set_title(f"the {zoom.width_m * 1000:.0f} mm passage: folded to {zoom.alpha_rad:.3f} rad "
                          f"(width {float(width_m(zoom.alpha_rad, vehicle)) * 1000:.0f} mm)", fontsize=10)
    fig.tight_layout()
    path_file = Path(path_file)
    path_file.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path_file, dpi=80)
    plt.close(fig)
    return path_file


__all__ = ["plot_configuration_space", "plot_trajectory"]
