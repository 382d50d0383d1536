"""Figures like the paper's, from scenario runs (matplotlib, Agg backend).

* hover: XY error histogram with the cumulative probability on the right axis (paper
  Fig. "hover RMSE histogram") and the Z error histogram;
* perturbation: X-Y scatter of the positions with the 0.2 m circle (paper Fig. 4c);
* figure8 / diamond: desired and actual X-Y paths at each alpha (paper Figs. shape-8,
  diamond);
* morph / gap / any mission: time series of desired vs actual x, y, z and the fold angle,
  with the fold commands marked (paper Fig. "gap passing trajectories"); with a world, the
  X-Y path over the walls.
Each function writes one PNG and returns its path.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

__all__ = ["plot_runs", "plot_hover_evaluation"]

#: paper IV-A: probability of hovering within 0.1 m (X-Y) in the experiments
PAPER_WITHIN_0_1M = {0.0: 0.90, math.pi / 2: 0.82}

_COLORS = ["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _label(run) -> str:
    if run.alpha_rad is None:
        return run.controller
    return f"alpha = {run.alpha_rad:.3g} rad ({math.degrees(run.alpha_rad):.0f} deg)"


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    _plt().close(fig)
    return path


def plot_hover(runs, path: Path) -> Path:
    plt = _plt()
    fig, (ax1, ax3) = plt.subplots(1, 2, figsize=(10, 4))
    ax2 = ax1.twinx()
    for i, r in enumerate(runs):
        e = r.result.errors_m()
        exy = np.hypot(e[:, 0], e[:, 1])
        c = _COLORS[i % len(_COLORS)]
        ax1.hist(exy, bins=40, alpha=0.45, color=c, label=_label(r), density=True)
        xs = np.sort(exy)
        ax2.plot(xs, np.arange(1, xs.size + 1) / xs.size, color=c, lw=1.5)
        ax3.hist(e[:, 2], bins=40, alpha=0.45, color=c, label=_label(r), density=True)
    ax1.set_xlabel("X-Y error (m)")
    ax1.set_ylabel("density")
    ax2.set_ylabel("cumulative probability")
    ax2.set_ylim(0, 1.02)
    ax2.axvline(0.1, color="k", ls=":", lw=1)
    ax1.set_title("hover: X-Y error")
    ax1.legend(loc="center right", fontsize=8)
    ax3.set_xlabel("Z error (m)")
    ax3.set_title("hover: Z error")
    return _save(fig, path)


def plot_perturbation(runs, path: Path) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5.5, 5))
    for i, r in enumerate(runs):
        p = r.result.pos_ned
        step = max(1, len(p) // 1500)
        ax.scatter(p[::step, 1], p[::step, 0], s=3, alpha=0.4, color=_COLORS[i % len(_COLORS)],
                   label=_label(r))
    th = np.linspace(0, 2 * math.pi, 200)
    ax.plot(0.2 * np.cos(th), 0.2 * np.sin(th), "k--", lw=1, label="0.2 m")
    ax.set_aspect("equal")
    ax.set_xlabel("East y (m)")
    ax.set_ylabel("North x (m)")
    ax.set_title("perturbation: fan wind + rod pushes")
    ax.legend(fontsize=8, markerscale=3)
    return _save(fig, path)


def plot_xy(runs, path: Path, title: str) -> Path:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 5))
    r0 = runs[0].result
    ax.plot(r0.pos_des_ned[:, 1], r0.pos_des_ned[:, 0], "k--", lw=1.2, label="desired")
    for i, r in enumerate(runs):
        p = r.result.pos_ned
        ax.plot(p[:, 1], p[:, 0], color=_COLORS[i % len(_COLORS)], lw=1.2, label=_label(r))
    ax.set_aspect("equal")
    ax.set_xlabel("East y (m)")
    ax.set_ylabel("North x (m)")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return _save(fig, path)


def _fold_marks(res):
    """Times where the fold command starts or stops changing."""
    a = res.alpha_des_rad
    moving = np.abs(np.diff(a)) > 1e-6
    edges = np.flatnonzero(np.diff(moving.astype(int)) != 0) + 1
    marks = list(res.t[edges])
    if moving.size and moving[0]:
        marks.insert(0, res.t[0])
    return marks


def plot_timeseries(run, path: Path, title: str) -> Path:
    plt = _plt()
    res = run.result
    has_world = run.world is not None and res.world
    fig = plt.figure(figsize=(11, 5.5) if has_world else (8, 6.5))
    gs = fig.add_gridspec(4, 2 if has_world else 1)
    axes = [fig.add_subplot(gs[i, 0]) for i in range(4)]
    names = ("x (m)", "y (m)", "z (m)")
    for i in range(3):
        axes[i].plot(res.t, res.pos_des_ned[:, i], "k--", lw=1, label="desired")
        axes[i].plot(res.t, res.pos_ned[:, i], color="tab:blue", lw=1.2, label="actual")
        axes[i].set_ylabel(names[i])
    axes[3].plot(res.t, res.alpha_des_rad, "k--", lw=1, label="command")
    axes[3].plot(res.t, res.alpha_rad, color="tab:red", lw=1.2, label="alpha")
    axes[3].set_ylabel("alpha (rad)")
    axes[3].set_xlabel("t (s)")
    for ax in axes:
        for m in _fold_marks(res):
            ax.axvline(m, color="k", lw=0.6, alpha=0.5)
    axes[0].legend(fontsize=8, loc="upper right")
    axes[0].set_title(title)
    if has_world:
        ax = fig.add_subplot(gs[:, 1])
        from matplotlib.patches import Rectangle

        boxes = np.asarray(_world_boxes(run.world))
        for b in boxes:
            ax.add_patch(Rectangle((b[0, 1], b[0, 0]), b[1, 1] - b[0, 1], b[1, 0] - b[0, 0],
                                   color="tab:red", alpha=0.6))
        ax.plot(res.pos_des_ned[:, 1], res.pos_des_ned[:, 0], "k--", lw=1, label="desired")
        ax.plot(res.pos_ned[:, 1], res.pos_ned[:, 0], color="tab:blue", lw=1.2, label="actual")
        ax.set_aspect("equal")
        ax.set_xlabel("East y (m)")
        ax.set_ylabel("North x (m)")
        ax.set_title(f"min clearance {np.min(res.clearance_m) * 1000:.0f} mm")
        ax.legend(fontsize=8)
    return _save(fig, path)


def _world_boxes(world):
    from .plant import world_boxes

    return world_boxes(world)


def plot_runs(scenario: str, runs, out_dir) -> Path:
    """The scenario's figure for a list of runs (one per alpha) into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"sim_{scenario}.png"
    if scenario == "hover":
        return plot_hover(runs, path)
    if scenario == "perturbation":
        return plot_perturbation(runs, path)
    if scenario in ("figure8", "diamond"):
        return plot_xy(runs, path, f"{scenario}: desired and actual X-Y at each alpha")
    return plot_timeseries(runs[0], path, f"{scenario}: desired vs actual, fold marked")


def plot_hover_evaluation(evaluation, path) -> Path:
    """Cumulative probability of the X-Y hover error, pooled over the seeds of each
    (alpha, controller) of :func:`morpho_sim.scenarios.hover_evaluation`, with the paper's
    experimental points (0.90 / 0.82 within 0.1 m) marked."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.2))
    styles = {"adaptive": "-", "fixed": "--", "allocation": ":"}
    for i, ((alpha, ctrl), summ) in enumerate(sorted(evaluation.items())):
        exy = np.concatenate([np.hypot(r.result.errors_m()[:, 0], r.result.errors_m()[:, 1])
                              for r in summ["runs"]])
        xs = np.sort(exy)
        c = _COLORS[[0.0, math.pi / 2].index(alpha) if alpha in (0.0, math.pi / 2) else 2]
        ax.plot(xs, np.arange(1, xs.size + 1) / xs.size, styles.get(ctrl, "-"), color=c, lw=1.6,
                label=f"alpha = {math.degrees(alpha):.0f} deg, {ctrl}: {summ['frac_mean']:.2f} "
                      f"+- {summ['frac_std']:.2f} within 0.1 m ({len(summ['runs'])} seeds)")
    for alpha, p in PAPER_WITHIN_0_1M.items():
        ax.plot([0.1], [p], "o", ms=8, mfc="none", color=_COLORS[[0.0, math.pi / 2].index(alpha)],
                label=f"paper, alpha = {math.degrees(alpha):.0f} deg: {p:.2f}")
    ax.axvline(0.1, color="0.6", lw=0.8)
    ax.set_xlim(0, 0.25)
    ax.set_ylim(0, 1.01)
    ax.set_xlabel("X-Y error (m)")
    ax.set_ylabel("cumulative probability")
    ax.set_title("hover in the lab conditions (morpho_sim.scenarios.LAB)")
    ax.legend(fontsize=7, loc="lower right")
    ax.grid(alpha=0.3)
    return _save(fig, Path(path))
