"""Mutation checks: break an important core and the key test's check function must report it.

Each key test is written as ``check_xxx(...) -> list[str]`` (problems), asserted empty by
the real test (src/morpho_sim/test/test_closed_loop.py, src/morpho_model/test/test_px4_mixer.py)
and asserted non-empty here with the core monkeypatched. A check that still passes on a
broken controller would be a test that cannot fail. Cheap: short runs, ~20 s CPU in all.
"""
import importlib.util
import math
from dataclasses import replace
from pathlib import Path

import numpy as np

import morpho_control.attitude as attitude_mod
import morpho_model.px4_mixer as mixer_mod
import morpho_control.position as position_mod
from morpho_control.attitude import AttitudeGains
from morpho_model.frames import rot_z
from morpho_model.geometry import effectiveness_matrix
from morpho_model.vehicle import load_vehicle
from morpho_sim.closed_loop import run_closed_loop
from morpho_sim.step_response import attitude_step

ROOT = Path(__file__).resolve().parents[1]
V = load_vehicle()


def _load(name, rel):
    spec = importlib.util.spec_from_file_location(name, ROOT / rel)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


CL = _load("_mut_closed_loop_tests", "src/morpho_sim/test/test_closed_loop.py")
MX = _load("_mut_mixer_tests", "src/morpho_model/test/test_px4_mixer.py")


def test_adaptive_scaling_set_to_one_is_caught(monkeypatch):
    """eq. (25) without its factors is the fixed law: the folded step no longer matches."""
    a0 = attitude_step(V, 0.0, "adaptive").metrics
    monkeypatch.setattr(attitude_mod, "adaptation_factors", lambda alpha, vehicle, pitch="consistent": (1.0, 1.0))
    ad = attitude_step(V, math.pi / 2, "adaptive").metrics
    assert CL.check_adaptation_equalises(ad, a0) != []


def test_position_derivative_sign_flip_is_caught(monkeypatch):
    real = position_mod.desired_force

    def flipped(mass_kg, g, a_d, e_p, e_v, e_int, gains):
        return real(mass_kg, g, a_d, e_p, -np.asarray(e_v), e_int, gains)

    monkeypatch.setattr(position_mod, "desired_force", flipped)
    res = run_closed_loop(V, CL._hover_ref(0.0), 6.0, seed=0)
    assert CL.check_hover(res, 0.0) != []


def test_mixer_effectiveness_at_the_wrong_alpha_is_caught(monkeypatch):
    """The mixer's normalisation built on B(pi/4) instead of B(0)."""
    monkeypatch.setattr(mixer_mod, "effectiveness_matrix", lambda alpha, v: effectiveness_matrix(math.pi / 4, v))
    broken = mixer_mod.Px4Mixer(V)
    problems = [p for w in MX.FEASIBLE[1:] for p in MX.check_mixer_reproduces_wrench(broken, np.array(w, float))]
    assert problems


def test_imu_to_body_rotation_off_by_half_alpha_is_caught(monkeypatch):
    """eq. (18)/(22) with Rz(alpha) instead of Rz(alpha/2): at pi/2 the body frame is
    believed 45 deg away from where it is."""
    monkeypatch.setattr(attitude_mod, "fc_to_body_rotation", lambda alpha: rot_z(float(alpha)))
    res = run_closed_loop(V, CL._hover_ref(math.pi / 2), 8.0, seed=0)
    assert CL.check_hover(res, math.pi / 2) != []


def test_the_old_attitude_integral_clamp_is_caught(monkeypatch):
    """The clamp before issue 14 (ki 0.3 / 0.1, limit 0.3 rad s: 0.09 N m) cannot hold the
    0.16 N m a 2 cm lower-arm C.O.M. offset needs at alpha = 0."""
    g = AttitudeGains.from_vehicle(V)
    old = replace(g, ki=np.array([0.3, 0.3, 0.1]), integral_limit_rad_s=0.3)
    res, att, pos = CL.fly_recording(monkeypatch, V, CL._hover_ref(0.0), CL.TRIM_S, noise=False,
                                     attitude_gains=old,
                                     plant_kwargs={"arm_com_offsets_m": CL.COM_OFFSETS_M})
    problems = CL.check_trim(res, att, pos, 0.0)
    assert any("integral holds" in p for p in problems), problems


def test_integrating_no_large_error_is_caught(monkeypatch):
    """Without the i-factor's floor a 30 % motor loss is held by the P term with a 0.2 rad
    attitude error, the integral never takes over (the 0.34 m steady error)."""
    monkeypatch.setattr(attitude_mod, "INTEGRAL_MIN_FACTOR", 0.0)
    res, att, pos = CL.fly_motor_loss(monkeypatch, 0.0, 0)
    assert CL.check_motor_loss_trim(res, att, pos, 0.0, 0) != []


def test_the_old_attitude_integral_clamp_is_caught_on_a_motor_loss(monkeypatch):
    """The clamp before issue 14 (0.09 / 0.03 N m) leaves a 30 % motor loss untrimmed."""
    old_att = replace(AttitudeGains.from_vehicle(V), ki=np.array([0.3, 0.3, 0.1]), integral_limit_rad_s=0.3)
    res, att, pos = CL.fly_motor_loss(monkeypatch, 0.0, 0, attitude_gains=old_att)
    assert CL.check_motor_loss_trim(res, att, pos, 0.0, 0) != []
