"""Paper-style figures of a flight (from :class:`FlightData`): desired vs actual with the
fold marked, the X-Y path over the world, and the hover error histogram with cumulative
probability."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .flight_data import FlightData
from .metrics import fold_events


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _legend(ax) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="best")


def plot_timeseries(flight: FlightData, path: Path) -> Path:
    plt = _plt()
    o, s = flight.odometry, flight.trajectory
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    t0 = min([a.t[0] for a in (o, s) if len(a)] or [0.0])
    for k, name in enumerate(("x (north)", "y (east)", "z (down)")):
        ax = axes[k]
        if len(s):
            ax.plot(s.t - t0, s.values["pos_ned"][:, k], "--", label="desired")
        if len(o):
            ax.plot(o.t - t0, o.values["pos_ned"][:, k], label="actual")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(alpha=0.3)
    _legend(axes[0])
    fsp, fs = flight.fold_setpoint, flight.fold_state
    if len(fsp):
        axes[3].plot(fsp.t - t0, fsp.values["alpha_rad"], "--", label="commanded")
    if len(fs):
        axes[3].plot(fs.t - t0, fs.values["alpha_rad"], label="estimated")
    axes[3].set_ylabel("alpha [rad]")
    lo, hi = axes[3].get_ylim()
    if hi - lo < 0.1:
        axes[3].set_ylim(lo - 0.05, hi + 0.05)
    axes[3].set_xlabel("time [s]")
    axes[3].grid(alpha=0.3)
    _legend(axes[3])
    src = fsp if len(fsp) else fs
    for ev in fold_events(src.t, src.values["alpha_rad"]):
        for ax in axes:
            ax.axvspan(ev["t_start"] - t0, ev["t_end"] - t0, color="k", alpha=0.08)
    fig.suptitle("Desired vs actual (shaded: folding)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_xy(flight: FlightData, path: Path, world=None) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 6))
    if world is not None:
        for b in world.obstacles:
            lo, hi = b.min_ned, b.max_ned
            ax.add_patch(plt.Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], color="tab:red", alpha=0.6))
        lo, hi = world.bounds_min_ned, world.bounds_max_ned
        ax.add_patch(plt.Rectangle((lo[1], lo[0]), hi[1] - lo[1], hi[0] - lo[0], fill=False, color="tab:red"))
    s, o = flight.trajectory, flight.odometry
    if len(s):
        ax.plot(s.values["pos_ned"][:, 1], s.values["pos_ned"][:, 0], "--", label="desired")
    if len(o):
        ax.plot(o.values["pos_ned"][:, 1], o.values["pos_ned"][:, 0], label="actual")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    _legend(ax)
    ax.set_title("X-Y path")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_error_histogram(flight: FlightData, path: Path) -> Path:
    plt = _plt()
    o, s = flight.odometry, flight.trajectory
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.8))
    if len(o) > 1 and len(s) > 1:
        sel = (o.t >= s.t[0]) & (o.t <= s.t[-1])
        des = np.stack([np.interp(o.t[sel], s.t, s.values["pos_ned"][:, k]) for k in range(3)], axis=1)
        err = o.values["pos_ned"][sel] - des
        exy = np.hypot(err[:, 0], err[:, 1])
        ax1.hist(exy, bins=40, color="tab:blue", alpha=0.7)
        ax1b = ax1.twinx()
        xs = np.sort(exy)
        ax1b.plot(xs, np.arange(1, len(xs) + 1) / max(len(xs), 1), color="k")
        ax1b.set_ylabel("cumulative probability")
        ax2.hist(err[:, 2], bins=40, color="tab:green", alpha=0.7)
    ax1.set_xlabel("X-Y error [m]")
    ax1.set_ylabel("samples")
    ax2.set_xlabel("Z error [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def plot_flight(flight: FlightData, out_dir, world=None) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return [plot_timeseries(flight, out / "timeseries.png"), plot_xy(flight, out / "xy.png", world),
            plot_error_histogram(flight, out / "error_histogram.png")]
