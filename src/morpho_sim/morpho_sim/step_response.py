"""Attitude step responses on the plant: does the alpha adaptation (eq. 25) matter?

Pure numpy. The inner loop alone -- attitude controller at 250 Hz, PX4 mixer (or direct
allocation), plant at 1 kHz, IMU -- is given a step in desired roll (or pitch) with the
collective force held at the hover value, and the body (midline) angle is recorded.
Figures: 10-90 % rise time, overshoot, 2 % settling time and the integral of the absolute
error (IAE) over the window.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from morpho_control.attitude import AttitudeController
from morpho_model.frames import euler_frd_from_R
from morpho_model.px4_mixer import Px4Mixer

from .plant import Plant
from .sensors import Imu

__all__ = ["StepResponse", "attitude_step", "step_metrics"]


@dataclass
class StepResponse:
    t: np.ndarray
    angle_rad: np.ndarray
    step_rad: float
    metrics: dict


def step_metrics(t: np.ndarray, y: np.ndarray, step: float) -> dict:
    """Rise time (10-90 %), overshoot (fraction of the step), 2 % settling time, IAE (rad s)."""
    yn = y / step
    def first(cond):
        idx = np.flatnonzero(cond)
        return float(t[idx[0]]) if idx.size else math.nan
    t10, t90 = first(yn >= 0.1), first(yn >= 0.9)
    outside = np.flatnonzero(np.abs(yn - 1.0) > 0.02)
    settle = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < len(t) else (
        math.nan if outside.size else float(t[0]))
    iae = float(np.sum(np.abs(step - y)[:-1] * np.diff(t)))
    return {"rise_time_s": t90 - t10, "overshoot_frac": float(max(0.0, np.max(yn) - 1.0)),
            "settling_time_s": settle, "iae_rad_s": iae}


def attitude_step(vehicle, alpha_rad: float, controller: str = "adaptive", *, axis: int = 0,
                  step_rad: float = math.radians(10.0), duration_s: float = 1.5,
                  physics_hz: float = 1000.0, attitude_hz: float = 250.0, noise: bool = False,
                  seed: int = 0, plant_kwargs: dict | None = None) -> StepResponse:
    """Step of ``step_rad`` in roll (axis 0) or pitch (axis 1) at fold angle ``alpha_rad``."""
    if axis not in (0, 1):
        raise ValueError(f"axis must be 0 (roll) or 1 (pitch), got {axis!r}")
    plant = Plant(vehicle, physics_hz, seed, drag=None, **(plant_kwargs or {}))
    plant.reset((0.0, 0.0, -50.0), 0.0, alpha_rad)
    alpha = plant.fold.alpha_rad
    imu = Imu(attitude_hz, noise=noise, seed=seed)
    ac = AttitudeController(vehicle, controller)
    mixer = Px4Mixer(vehicle)
    c, s = math.cos(step_rad), math.sin(step_rad)
    R_des = (np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]]) if axis == 0
             else np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]]))
    f_des = np.array([0.0, 0.0, -vehicle.weight_n])
    n_att = int(round(physics_hz / attitude_hz))
    n = int(round(duration_s * physics_hz))
    ts, ys = [], []
    for k in range(n + 1):
        if k % n_att == 0:
            smp = imu.sample(plant.t, plant.R_fc, plant.omega_fc)
            out = ac.update(1.0 / attitude_hz, smp.R_fc, smp.gyro_frd, alpha, R_des, f_des)
            cmd = (out.rotor_thrusts_n if out.rotor_thrusts_n is not None
                   else mixer.mix(mixer.normalize(out.thrust_n, out.torque_frd)))
            plant.set_command(cmd)
        ts.append(plant.t)
        ys.append(euler_frd_from_R(plant.R)[axis])
        if k < n:
            plant.advance(1)
    t = np.asarray(ts)
    y = np.asarray(ys)
    return StepResponse(t, y, step_rad, step_metrics(t, y, step_rad))
