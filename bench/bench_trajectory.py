"""Benchmark: minimum-snap solve time, morpho_trajectory vs RotorPy's MinSnap, same waypoints.

Both solve x, y, z and yaw as piecewise 7th-order polynomials through the same waypoints with
the same segment times (RotorPy's allocation: distance / v_avg) and rest-to-rest ends.
RotorPy builds dense matrices and solves four QPs with cvxopt (its midpoint speed
constraints are made inactive with v_max = 100); morpho_trajectory solves one sparse linear
system (Richter et al.'s unconstrained form) with four right-hand sides. The "max dx"
column is the largest position difference between the two solutions over 400 samples: the
same optimum up to the QP's tolerance.

Each RotorPy run happens in a child process that is stopped after RotorPy's time budget
(60 s): at 1000 waypoints it builds 8000 x 8000 dense matrices and does not finish in time.

Without RotorPy installed (``make bench`` installs it from requirements-bench.lock) the
anchor columns say so and only ours is measured.

Run:  .venv/bin/python bench/bench_trajectory.py
      .venv/bin/python bench/bench_trajectory.py --quick   # few repeats, RotorPy at 5 and 20 only
"""
from __future__ import annotations

import argparse
import importlib.util
import multiprocessing as mp
import queue as queue_mod
import statistics
import sys
import time
import traceback

import numpy as np

SIZES = (5, 20, 100, 1000)
ROTORPY_BUDGET_S = 60.0
V_AVG = 1.0
#: --quick: RotorPy only on these (tiny) sizes, with this budget; ours on every size, fewer repeats
QUICK_ROTORPY_SIZES = (5, 20)
QUICK_ROTORPY_BUDGET_S = 20.0
ANCHOR_MISSING = "anchor not installed (make bench installs it)"


def rotorpy_installed() -> bool:
    """RotorPy and cvxopt importable? (a broken install still fails loudly in the child)"""
    return all(importlib.util.find_spec(m) is not None for m in ("rotorpy", "cvxopt"))


def waypoints(n: int, seed: int = 0) -> np.ndarray:
    """A 3-D random walk with steps of 0.5 .. 1.5 m (RotorPy drops steps < 0.1 m)."""
    rng = np.random.default_rng(seed + n)
    steps = rng.normal(size=(n - 1, 3))
    steps /= np.linalg.norm(steps, axis=1)[:, None]
    steps *= rng.uniform(0.5, 1.5, (n - 1, 1))
    return np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]) + np.array([0.0, 0.0, -1.2])


def knot_times(points: np.ndarray) -> np.ndarray:
    d = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(d / V_AVG)])


def _rotorpy_child(points, sample_ts, queue):
    try:
        import importlib

        importlib.import_module("cvxopt")      # import time is not part of the measurement
        from rotorpy.trajectories.minsnap import MinSnap

        t0 = time.perf_counter()
        traj = MinSnap(points, yaw_angles=np.zeros(len(points)), v_max=100.0, v_avg=V_AVG, verbose=False)
        elapsed = time.perf_counter() - t0
        xs = np.array([traj.update(t)["x"] for t in sample_ts])
        queue.put((elapsed, xs))
    except BaseException:
        queue.put(("error", traceback.format_exc()))


def time_rotorpy(points, sample_ts, budget_s):
    """(seconds, sampled positions), or None when RotorPy did not finish within ``budget_s``.
    A RotorPy failure (exception, crash) raises RuntimeError instead of passing as a timeout."""
    ctx = mp.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_rotorpy_child, args=(points, sample_ts, queue), daemon=True)
    proc.start()
    result = None
    deadline = time.monotonic() + budget_s + 5.0
    try:
        while time.monotonic() < deadline:
            try:
                result = queue.get(timeout=0.2)
                break
            except queue_mod.Empty:
                if not proc.is_alive():
                    try:                    # it may have put its result just before exiting
                        result = queue.get(timeout=1.0)
                    except queue_mod.Empty:
                        raise RuntimeError(f"RotorPy child died (exit {proc.exitcode}) without a result") from None
                    break
    finally:
        proc.join(timeout=1.0)
        if proc.is_alive():
            proc.terminate()        # only this benchmark's own child
            proc.join(timeout=5.0)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5.0)
    if result is not None and result[0] == "error":
        raise RuntimeError("RotorPy MinSnap failed:\n" + result[1])
    return result


def time_ours(points, times, repeats):
    from morpho_trajectory.polynomial import solve_min_derivative

    values = np.column_stack([points, np.zeros(len(points))])
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        poly = solve_min_derivative(times, values, 4)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs), poly


def time_mission(points, times, vehicle, repeats):
    from morpho_trajectory.mission import Mission, Waypoint
    from morpho_trajectory.trajectory import solve_mission

    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        m = Mission("snap", [Waypoint(tuple(p), float(t)) for p, t in zip(points, times)])
        solve_mission(m, vehicle)
        runs.append(time.perf_counter() - t0)
    return statistics.median(runs)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help=f"smoke run: 3 / 1 repeats, RotorPy only at {' and '.join(map(str, QUICK_ROTORPY_SIZES))} "
                         "waypoints; every line, rough figures")
    a = ap.parse_args()
    from morpho_model.vehicle import load_vehicle

    vehicle = load_vehicle()
    anchor = rotorpy_installed()
    budget = QUICK_ROTORPY_BUDGET_S if a.quick else ROTORPY_BUDGET_S
    if not anchor:
        print(f"RotorPy MinSnap: {ANCHOR_MISSING}; measuring ours only", file=sys.stderr)
    rows = []
    for n in SIZES:
        pts = waypoints(n)
        times = knot_times(pts)
        sample_ts = np.linspace(0.0, times[-1], 400)
        if a.quick:
            ours_s, poly = time_ours(pts, times, repeats=3 if n <= 100 else 1)
            mission_s = time_mission(pts, times, vehicle, repeats=1)
        else:
            ours_s, poly = time_ours(pts, times, repeats=15 if n <= 100 else 7)
            mission_s = time_mission(pts, times, vehicle, repeats=5 if n <= 100 else 3)
        t0 = time.perf_counter()
        if not anchor:
            rp_text, ratio_text, dx_text, rp = "not installed", "-", "-", "skipped"
        elif a.quick and n not in QUICK_ROTORPY_SIZES:
            rp_text, ratio_text, dx_text, rp = "not run (--quick)", "-", "-", "skipped"
        else:
            rp = time_rotorpy(pts, sample_ts, budget)
        wall = time.perf_counter() - t0
        if rp == "skipped":
            pass
        elif rp is None:
            rp_text, ratio_text, dx_text = f"> {budget:.0f} s (stopped)", f"> {budget / ours_s:,.0f}x", "-"
        else:
            rp_s, xs = rp
            dx = np.abs(poly.evaluate(sample_ts)[:, :3] - xs).max()
            rp_text, ratio_text, dx_text = f"{rp_s * 1e3:,.1f} ms", f"{rp_s / ours_s:,.0f}x", f"{dx:.1e} m"
        rows.append((n, ours_s, mission_s, rp_text, ratio_text, dx_text))
        print(f"  n = {n:5d}: ours {ours_s * 1e3:.2f} ms, RotorPy {rp_text} (wall {wall:.1f} s)", file=sys.stderr)

    print()
    print("Minimum-snap solve, x y z yaw, same waypoints and times (median of repeated runs; RotorPy one run)")
    print()
    print("| waypoints | morpho_trajectory (sparse solve) | per waypoint | solve_mission (full) | RotorPy MinSnap (cvxopt) | speed-up | max dx |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    for n, ours_s, mission_s, rp_text, ratio_text, dx_text in rows:
        print(f"| {n} | {ours_s * 1e3:.2f} ms | {ours_s / n * 1e6:.1f} us | {mission_s * 1e3:.1f} ms | {rp_text} | "
              f"{ratio_text} | {dx_text} |")
    print()
    if not anchor:
        print(f"RotorPy MinSnap: {ANCHOR_MISSING}")
    target20 = [r for r in rows if r[0] == 20][0]
    target1000 = [r for r in rows if r[0] == 1000][0]
    print(f"targets: >= 10x faster than RotorPy at 20 waypoints -> {target20[4] if anchor else ANCHOR_MISSING}; "
          f"1000 waypoints under 100 ms -> {target1000[1] * 1e3:.1f} ms")
    print(f"growth 100 -> 1000 waypoints: x{target1000[1] / [r for r in rows if r[0] == 100][0][1]:.1f} "
          "(linear would be x10)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
