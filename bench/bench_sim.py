"""Simulated seconds per wall second: our closed loop vs RotorPy on a hover, one core.

Ours: `morpho_sim.closed_loop.run_closed_loop`, 60 s hover at alpha = 0 with everything on
(plant RK4 at the physics rate, mocap 120 Hz + estimator, position 100 Hz, attitude 250 Hz,
PX4 mixer, noisy IMU, drag). Anchor, measured in the same run: RotorPy 3.0.0's Multirotor
(hummingbird parameters, its default scipy solve_ivp RK45 integrator) driven by its
SE3Control at every physics step -- how RotorPy's own `simulate` loop runs. Both are
single-threaded Python (one core); each is run ``--repeat`` times and the fastest run is
reported, which removes most of the noise of a shared machine. RotorPy is
timed on a shorter hover (``--rotorpy-seconds``) and reported per step, because 60 s of it
at 1 kHz takes minutes; the per-physics-step ratio is the fair comparison.

    .venv/bin/python bench/bench_sim.py [--physics-hz 500 1000] [--seconds 60] [--rotorpy-seconds 3]
    .venv/bin/python bench/bench_sim.py --quick       # 1 s hover, 0.1 s RotorPy, one run each

Both simulators run at each physics rate given (default 500 Hz -- the closed loop's
default -- and 1000 Hz). Without RotorPy installed (``make bench`` installs it from
requirements-bench.lock) the anchor lines say so and only ours is measured.
"""
from __future__ import annotations

import argparse
import importlib.util
import os
import time

import numpy as np

os.environ.setdefault("MPLBACKEND", "Agg")

ANCHOR_MISSING = "anchor not installed (make bench installs it)"


def rotorpy_installed() -> bool:
    """RotorPy importable? (a broken install still fails loudly when it is imported)"""
    return importlib.util.find_spec("rotorpy") is not None


def bench_ours(seconds: float, physics_hz: float) -> tuple[float, float, dict]:
    from morpho_model.vehicle import load_vehicle
    from morpho_sim.closed_loop import Reference, run_closed_loop

    v = load_vehicle()
    ref = lambda t: Reference(np.array([0.0, 0.0, -1.2]))
    run_closed_loop(v, ref, 0.5, physics_hz=physics_hz)          # warm-up (tables, imports)
    t0 = time.perf_counter()
    res = run_closed_loop(v, ref, seconds, physics_hz=physics_hz)
    wall = time.perf_counter() - t0
    return wall, seconds * physics_hz, res.metrics()


def bench_rotorpy(seconds: float, physics_hz: float) -> tuple[float, float, float]:
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.vehicles.hummingbird_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    x0 = {"x": np.array([0.0, 0.0, 1.2]), "v": np.zeros(3), "q": np.array([0, 0, 0, 1.0]),
          "w": np.zeros(3), "wind": np.zeros(3),
          "rotor_speeds": np.full(4, 1788.53)}
    vehicle = Multirotor(quad_params, initial_state=x0)
    ctrl = SE3Control(quad_params)
    flat = {"x": np.array([0.0, 0.0, 1.2]), "x_dot": np.zeros(3), "x_ddot": np.zeros(3),
            "x_dddot": np.zeros(3), "x_ddddot": np.zeros(3), "yaw": 0.0, "yaw_dot": 0.0}
    dt = 1.0 / physics_hz
    n = int(round(seconds * physics_hz))
    state = dict(x0)
    t0 = time.perf_counter()
    for k in range(n):
        u = ctrl.update(k * dt, state, flat)
        state = vehicle.step(state, u, dt)
    wall = time.perf_counter() - t0
    return wall, n, float(np.linalg.norm(state["x"] - flat["x"]))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--physics-hz", type=float, nargs="+", default=[500.0, 1000.0])
    ap.add_argument("--seconds", type=float, default=None, help="our hover, simulated s (default 60)")
    ap.add_argument("--rotorpy-seconds", type=float, default=None, help="RotorPy's hover (default 3)")
    ap.add_argument("--repeat", type=int, default=None,
                    help="runs per simulator and rate; the fastest is reported (load noise; default 3)")
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: 1 s hover (RotorPy 0.1 s), one run each; every line, rough figures")
    a = ap.parse_args()
    for name, full, quick in (("seconds", 60.0, 1.0), ("rotorpy_seconds", 3.0, 0.1), ("repeat", 3, 1)):
        if getattr(a, name) is None:
            setattr(a, name, quick if a.quick else full)
    anchor = rotorpy_installed()
    print(f"hover, single thread; ours {a.seconds:g} s simulated, RotorPy {a.rotorpy_seconds:g} s; "
          f"fastest of {a.repeat} runs each; load average {os.getloadavg()[0]:.2f}")
    print(f"{'physics':>8}  {'simulator':<44} {'wall s':>7} {'x real time':>12} {'us/step':>9}")
    for hz in a.physics_hz:
        wall, steps, m = min((bench_ours(a.seconds, hz) for _ in range(a.repeat)),
                             key=lambda r: r[0])
        ours_rt = a.seconds / wall
        ours_step_us = wall / steps * 1e6
        print(f"{hz:6.0f}Hz  {'morpho_sim closed loop (full stack, noise)':<44} {wall:7.2f} "
              f"{ours_rt:12.1f} {ours_step_us:9.1f}")
        if anchor:
            r_wall, r_steps, r_err = min((bench_rotorpy(a.rotorpy_seconds, hz)
                                          for _ in range(a.repeat)), key=lambda r: r[0])
            rp_rt = a.rotorpy_seconds / r_wall
            rp_step_us = r_wall / r_steps * 1e6
            print(f"{hz:6.0f}Hz  {'RotorPy Multirotor + SE3Control (RK45)':<44} {r_wall:7.2f} "
                  f"{rp_rt:12.2f} {rp_step_us:9.1f}")
            ratio = f"{rp_step_us / ours_step_us:.1f}x"
            rp_err = f"{r_err * 1000:.2f} mm"
        else:
            print(f"{hz:6.0f}Hz  {'RotorPy Multirotor + SE3Control (RK45)':<44} {ANCHOR_MISSING}")
            ratio = rp_err = "n/a"
        print(f"{'':8}  per-physics-step ratio RotorPy / ours: {ratio};  "
              f"target >= 20x real time {'met' if ours_rt >= 20 else 'NOT met'}; "
              f"hover rmse_xy ours {m['rmse_xy_m'] * 1000:.1f} mm, RotorPy end error {rp_err}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
