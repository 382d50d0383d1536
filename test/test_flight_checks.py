"""The runner's in-flight checks: a crash reported by the simulator, an upside-down vehicle."""
import math

import numpy as np

from morpho_bringup.flight_checks import AttitudeWatch, sim_crash, tilt_rad


def quat_about_x(angle):
    return [math.sin(angle / 2), 0.0, 0.0, math.cos(angle / 2)]


def test_sim_crash_names_cause_and_time():
    assert sim_crash({"crashed": "false", "t_s": "3.0"}) is None
    assert sim_crash({}) is None
    text = sim_crash({"crashed": "true", "crash_t_s": "17.204", "crash": "CRASH: ground impact at 2.10 m/s"})
    assert "17.204" in text and "ground impact at 2.10 m/s" in text


def test_tilt_of_known_rotations():
    assert tilt_rad([0, 0, 0, 1]) == 0.0
    assert abs(math.degrees(tilt_rad(quat_about_x(math.radians(30)))) - 30.0) < 1e-9
    assert abs(tilt_rad(quat_about_x(math.pi)) - math.pi) < 1e-9
    # yaw does not tilt; a non-normalised quaternion gives the same tilt
    assert tilt_rad([0, 0, math.sin(1.0), math.cos(1.0)]) < 1e-12
    assert abs(tilt_rad(np.array(quat_about_x(0.5)) * 3.0) - 0.5) < 1e-9
    assert math.isnan(tilt_rad([0, 0, 0, 0]))


def test_upside_down_is_reported_once_after_the_hold_time_and_only_armed():
    w = AttitudeWatch(hold_s=0.3)
    flipped = quat_about_x(math.radians(150))
    assert w.update(0.0, flipped, armed=False) is None      # disarmed: a vehicle carried upside down
    assert w.update(1.0, flipped, armed=True) is None
    assert w.update(1.2, flipped, armed=True) is None
    text = w.update(1.31, flipped, armed=True)
    assert text and "150 deg" in text and "t = 1.000" in text
    assert w.update(1.5, flipped, armed=True) is None        # once


def test_a_brief_flip_below_the_hold_time_is_not_a_loss():
    w = AttitudeWatch(hold_s=0.3)
    assert w.update(0.0, quat_about_x(math.radians(100)), True) is None
    assert w.update(0.2, quat_about_x(math.radians(10)), True) is None     # recovered
    assert w.update(0.4, quat_about_x(math.radians(100)), True) is None
    assert w.update(0.6, quat_about_x(math.radians(100)), True) is None
    assert w.update(0.71, quat_about_x(math.radians(100)), True) is not None
