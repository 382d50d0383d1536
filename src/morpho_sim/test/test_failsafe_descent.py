"""The attitude loop's safe output lands the vehicle gently (closed loop on the plant).

Setpoints stop while hovering at 1.2 m: the loop holds the vehicle level and descends at
about failsafe_descent_mps from the integrated IMU, through PX4's fixed mixer as on the
real vehicle, and touches down slower than 1 m/s at every fold angle.
"""
import math

import numpy as np
import pytest

from morpho_control.attitude import AttitudeController
from morpho_control.loops import AttitudeLoop
from morpho_model.px4_mixer import Px4Mixer
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle
from morpho_sim.plant import Plant

V = load_vehicle()


def fly_failsafe(alpha, with_accel=True, seconds=6.0):
    plant = Plant(V, rate_hz=500, seed=1)
    plant.reset(pos_ned=(0.0, 0.0, -1.2), yaw_rad=0.4, alpha_rad=alpha)
    loop = AttitudeLoop(AttitudeController(V, "adaptive"), 250.0, effectiveness_matrix(0.0, V),
                        failsafe_descent_mps=0.5)
    loop.on_fold(alpha)
    mixer = Px4Mixer(V)
    loop.on_setpoint(0.0, np.eye(3), np.array([0.0, 0.0, -V.gravity_mps2]))   # last setpoint at t = 0
    vz_max, touchdown_speed, t = 0.0, None, 0.0
    plant.lift_after_touchdown_m = 0.0
    thrusts = plant.state.rotor_thrusts_n
    while t < seconds:
        s = plant.imu_sample()
        cmd = loop.on_imu(t, s.quat_fc_xyzw, s.gyro_frd, s.accel_frd if with_accel else None)
        thrusts = mixer.mix(mixer.normalize(cmd.thrust_n, cmd.torque_frd))
        z_before, vz = plant.state.pos_ned[2], plant.state.vel_ned[2]
        plant.step(thrusts, alpha, 1.0 / 250)
        t += 1.0 / 250
        vz_max = max(vz_max, vz)
        if touchdown_speed is None and plant.state.pos_ned[2] >= -0.005 and z_before < -0.005:
            touchdown_speed = vz
        if touchdown_speed is not None:
            plant.lift_after_touchdown_m = max(plant.lift_after_touchdown_m, -plant.state.pos_ned[2])
    return plant, loop, vz_max, touchdown_speed


@pytest.mark.parametrize("alpha", [0.0, math.pi / 2])
def test_safe_output_is_a_damped_descent(alpha):
    plant, loop, vz_max, touchdown = fly_failsafe(alpha)
    assert loop.in_failsafe
    assert touchdown is not None, "did not reach the ground in 6 s"
    assert touchdown < 1.0 and vz_max < 1.0
    tilt = math.degrees(math.acos(min(1.0, plant.R_fc[2, 2])))
    assert tilt < 5.0


def test_without_accelerometer_it_still_descends_but_faster():
    _, _, vz_max, touchdown = fly_failsafe(0.0, with_accel=False)
    assert touchdown is not None and touchdown > 1.0   # the constant-thrust fallback is harder


@pytest.mark.parametrize("alpha", [0.0, math.pi / 2])
def test_after_touchdown_it_stays_down_until_idle(alpha):
    # The accelerometer feels the landing shock, so the integrated vertical speed drops to
    # ~0 at touchdown and the loop asks for less than the weight: the vehicle stays down.
    # (Before the plant reported the contact impulse to the IMU, the estimate kept the
    # descent speed, the loop held ~1.0 W on the ground, the accelerometer bias lifted the
    # vehicle off and the idle step at failsafe_idle_after_s dropped it: impact 1.35 m/s.)
    plant, loop, _, touchdown = fly_failsafe(alpha, seconds=13.0)
    assert touchdown is not None and touchdown < 1.0
    assert plant.lift_after_touchdown_m < 0.01, f"lifted off again by {plant.lift_after_touchdown_m:.3f} m"
    assert not plant.crashed, plant.crash_reason
    assert abs(loop.vz_est_mps) < 0.2        # the estimate knows it stopped
