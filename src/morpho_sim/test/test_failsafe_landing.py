"""The safe descent lands from any height of the flight area (closed loop, noisy sensors).

Mocap is lost 3 s into a hover at 1, 4 and 8 m and never comes back. The attitude loop flies
its damped descent on the IMU alone; the accelerometer bias it learnt from the odometry before
the loss keeps the descent rate honest over the 16 s down from 8 m. PX4's MPC_LAND_SPEED
(0.7 m/s) is the touchdown speed a PX4 landing allows; the test holds the descent to it.
After touchdown the loop detects the landing and idles the rotors (PX4's land detector then
disarms), so the vehicle stays down.
"""
import math

import numpy as np
import pytest

from morpho_control.landing import ImuVelocity
from morpho_model.vehicle import load_vehicle
from morpho_sim.closed_loop import Reference, run_closed_loop
from morpho_sim.faults import FaultSchedule, parse_fault_spec

V = load_vehicle()
MPC_LAND_SPEED = 0.7          # PX4's default landing speed [m/s]
DESCENT = 0.5                 # the attitude loop's failsafe_descent_mps default


def lose_mocap_in_hover(height_m, seed, alpha=0.0):
    ref = lambda t: Reference(np.array([0.0, 0.0, -height_m]), alpha_rad=alpha)
    seconds = 3.0 + height_m / DESCENT + 8.0
    return run_closed_loop(V, ref, seconds, seed=seed, initial_pos_ned=(0.0, 0.0, -height_m),
                           initial_alpha_rad=alpha,
                           faults=FaultSchedule([parse_fault_spec("mocap_dropout@3:1000")]))


def landing_problems(r) -> list[str]:
    """What is wrong with a failsafe landing (empty: it landed as it should)."""
    problems = []
    if r.crashed:
        problems.append(f"crashed: {r.crash_reason}")
    if r.ground_impact_speed_mps == 0.0:
        problems.append("never touched down")
    if r.ground_impact_speed_mps > MPC_LAND_SPEED:
        problems.append(f"touchdown at {r.ground_impact_speed_mps:.2f} m/s > {MPC_LAND_SPEED}")
    if r.pos_ned[-1, 2] < -0.01:
        problems.append(f"not on the ground at the end (z = {r.pos_ned[-1, 2]:.2f} m)")
    idle = 4 * V.rotors.thrust_min_n + 0.05 * V.weight_n
    if r.rotor_cmd_n[-1].sum() > idle:
        problems.append(f"rotors not idle after landing: {r.rotor_cmd_n[-1].sum():.2f} N")
    return problems


@pytest.mark.parametrize("height_m", [1.0, 4.0, 8.0])
@pytest.mark.parametrize("seed", [0, 3])
def test_mocap_loss_lands_gently_from_any_height(height_m, seed):
    r = lose_mocap_in_hover(height_m, seed)
    assert r.safe_output[-1], "the safe output was not flying at the end"
    assert landing_problems(r) == []


def test_folded_vehicle_lands_from_8_m():
    assert landing_problems(lose_mocap_in_hover(8.0, 3, alpha=math.pi / 2)) == []


def test_without_the_learnt_bias_the_8_m_descent_is_too_fast(monkeypatch):
    # Mutation check: the descent integrating the raw accelerometer from zero speed (what the
    # loop did before it learnt the bias) drifts over 16 s; the landing check must catch it.
    def start_blind(self, t):
        self.bias_mps2, self.vel_ned, self.active = np.zeros(3), np.zeros(3), True

    monkeypatch.setattr(ImuVelocity, "start", start_blind)
    results = [lose_mocap_in_hover(8.0, seed) for seed in (0, 3)]
    assert any(landing_problems(r) for r in results)
