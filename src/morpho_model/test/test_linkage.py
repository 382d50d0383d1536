"""Tests for morpho_model.linkage (four-bar of the actuated rotary joint). Plain pytest."""
import math

import numpy as np
import pytest

from morpho_model.linkage import (
    AsBuilt,
    Linkage,
    as_built,
    forward,
    inverse,
    joint_positions,
    servo_rate_to_alpha_rate,
    synthesize,
    toggle_angles,
    transmission_angle,
)

MM = 1e-3
A_PAPER, B_PAPER, C_PAPER, D_PAPER = 24.33 * MM, 35.69 * MM, 35.0 * MM, 42.48 * MM
R160, R90 = math.radians(160.0), math.radians(90.0)


@pytest.fixture(scope="module")
def published():
    return Linkage.from_lengths(A_PAPER, B_PAPER, C_PAPER, D_PAPER)


@pytest.fixture(scope="module")
def synthesized():
    return synthesize(A_PAPER, C_PAPER)


@pytest.fixture(scope="module", params=["published", "synthesized", "mirror"])
def linkage(request, published, synthesized):
    if request.param == "published":
        return published
    if request.param == "synthesized":
        return synthesized
    return synthesize(A_PAPER, C_PAPER, toggle_shift_sign=-1)


def _law_of_cosines(opp, s1, s2):
    return math.acos((s1 * s1 + s2 * s2 - opp * opp) / (2 * s1 * s2))


# --- synthesis -------------------------------------------------------------------------

def test_synthesis_meets_requirements(synthesized):
    ab = as_built(synthesized)
    assert ab.is_crank_rocker
    assert abs(ab.output_swing_rad - R90) < 1e-6
    assert abs(ab.input_range_rad - R160) < 1e-6
    assert abs(ab.alpha_max_rad - R90) < 1e-6
    assert abs(ab.toggle_shift_rad - math.radians(20.0)) < 1e-6   # paper's "+20 deg"
    for v in (synthesized.a_m, synthesized.b_m, synthesized.c_m, synthesized.d_m):
        assert v > 0
    # The kinematics (not only the closed form) reach 0 and pi/2 at the two servo limits.
    assert forward(synthesized, 0.0) == pytest.approx(0.0, abs=1e-12)
    assert forward(synthesized, R160) == pytest.approx(R90, abs=1e-9)


def test_synthesis_values_vs_paper(synthesized):
    b_mm, d_mm = synthesized.b_m / MM, synthesized.d_m / MM
    # Values actually computed from the corrected eqs. 1-2:
    assert b_mm == pytest.approx(35.686, abs=0.01)
    assert d_mm == pytest.approx(45.810, abs=0.01)
    # b agrees with the paper's 35.69 mm; d does NOT reproduce the paper's 42.48 mm.
    assert abs(b_mm - 35.69) < 0.01
    assert abs(d_mm - 42.48) > 3.0


def test_synthesis_satisfies_corrected_paper_equations(synthesized):
    """Eqs. 1-2 (law of sines, eq. 2 with its missing sine restored) hold for the result."""
    a, b, c, d = synthesized.a_m, synthesized.b_m, synthesized.c_m, synthesized.d_m
    eps = _law_of_cosines(c, b - a, d)
    gam = _law_of_cosines(b - a, c, d)
    assert math.degrees(eps) == pytest.approx(15.519, abs=0.01)
    assert math.degrees(gam) == pytest.approx(4.980, abs=0.01)
    k1 = c / math.sin(eps)
    assert (b - a) / math.sin(gam) == pytest.approx(k1, rel=1e-9)
    assert d / math.sin(math.pi - eps - gam) == pytest.approx(k1, rel=1e-9)
    e2, g2 = eps + math.radians(20), gam + math.radians(90)
    k2 = c / math.sin(e2)
    assert (a + b) / math.sin(g2) == pytest.approx(k2, rel=1e-9)
    assert d / math.sin(math.pi - e2 - g2) == pytest.approx(k2, rel=1e-9)


def test_synthesis_mirror_solution():
    m = synthesize(A_PAPER, C_PAPER, toggle_shift_sign=-1)
    ab = as_built(m)
    assert m.b_m / MM == pytest.approx(35.686, abs=0.01)
    assert m.d_m / MM == pytest.approx(40.402, abs=0.01)
    assert abs(ab.input_range_rad - R160) < 1e-6 and abs(ab.output_swing_rad - R90) < 1e-6
    assert abs(ab.toggle_shift_rad + math.radians(20.0)) < 1e-6


@pytest.mark.parametrize("inp, out", [(math.radians(20), math.radians(90)),
                                      (math.radians(160), math.radians(179))])
def test_synthesis_infeasible_raises(inp, out):
    with pytest.raises(ValueError):
        synthesize(A_PAPER, C_PAPER, input_range_rad=inp, output_range_rad=out)


def test_synthesis_bad_arguments_raise():
    with pytest.raises(ValueError):
        synthesize(-A_PAPER, C_PAPER)
    with pytest.raises(ValueError):
        synthesize(A_PAPER, C_PAPER, input_range_rad=math.radians(200))


# --- as built --------------------------------------------------------------------------

def test_as_built_published_dimensions(published):
    ab = as_built(published)
    assert isinstance(ab, AsBuilt)
    assert ab.is_crank_rocker
    assert math.degrees(ab.output_swing_rad) == pytest.approx(88.3767, abs=1e-3)   # not 90
    assert math.degrees(ab.input_range_rad) == pytest.approx(172.1437, abs=1e-3)   # not 160
    assert math.degrees(ab.toggle_shift_rad) == pytest.approx(-7.8563, abs=1e-3)   # not +20
    assert math.degrees(ab.alpha_max_rad) == pytest.approx(88.3767, abs=1e-3)      # < pi/2
    assert math.degrees(ab.min_transmission_rad) == pytest.approx(29.7346, abs=1e-3)
    assert math.degrees(ab.max_transmission_rad) == pytest.approx(124.5083, abs=1e-3)
    assert abs(ab.output_swing_rad - R90) > math.radians(1.0)
    assert abs(ab.input_range_rad - R160) > math.radians(10.0)


def test_as_built_matches_independent_closed_form(published):
    a, b, c, d = A_PAPER, B_PAPER, C_PAPER, D_PAPER
    swing = _law_of_cosines(b + a, c, d) - _law_of_cosines(b - a, c, d)
    shift = _law_of_cosines(c, b + a, d) - _law_of_cosines(c, b - a, d)
    ab = as_built(published)
    assert ab.output_swing_rad == pytest.approx(swing, abs=1e-12)
    assert ab.input_range_rad == pytest.approx(math.pi - abs(shift), abs=1e-12)
    # and the kinematics agree with the closed form at the upper servo limit
    assert forward(published, ab.input_range_rad) == pytest.approx(swing, abs=1e-9)


def test_as_built_synthesized_transmission(synthesized):
    ab = as_built(synthesized)
    assert math.degrees(ab.min_transmission_rad) == pytest.approx(49.5005, abs=1e-3)
    assert math.degrees(ab.max_transmission_rad) == pytest.approx(165.7451, abs=1e-3)
    mu = transmission_angle(synthesized, np.linspace(0, ab.input_range_rad, 20001))
    assert mu.min() >= ab.min_transmission_rad - 1e-12
    assert mu.max() <= ab.max_transmission_rad + 1e-12
    assert mu.min() == pytest.approx(ab.min_transmission_rad, abs=1e-5)
    assert mu.max() == pytest.approx(ab.max_transmission_rad, abs=1e-5)


def test_non_crank_rocker():
    # a is not the shortest link: triple-rocker, no toggle triangles.
    lk = Linkage.from_lengths(0.05, 0.02, 0.03, 0.04)
    ab = as_built(lk)
    assert ab.is_crank_rocker is False
    assert math.isnan(ab.output_swing_rad)
    with pytest.raises(ValueError, match="crank-rocker"):
        forward(lk, 0.1)
    with pytest.raises(ValueError):
        toggle_angles(0.05, 0.02, 0.03, 0.04)


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_invalid_lengths_raise(bad):
    with pytest.raises(ValueError):
        Linkage(A_PAPER, bad, C_PAPER, D_PAPER)


# --- kinematics ------------------------------------------------------------------------

def test_end_points(linkage):
    amax = linkage.alpha_max_rad
    assert inverse(linkage, 0.0) == pytest.approx(0.0, abs=1e-7)
    assert inverse(linkage, amax) == pytest.approx(linkage.input_range_rad, abs=1e-7)
    assert forward(linkage, inverse(linkage, 0.0)) == pytest.approx(0.0, abs=1e-12)
    assert forward(linkage, inverse(linkage, amax)) == pytest.approx(amax, abs=1e-12)


def test_round_trip_alpha(linkage):
    alpha = np.linspace(0.0, linkage.alpha_max_rad, 501)
    assert np.max(np.abs(forward(linkage, inverse(linkage, alpha)) - alpha)) < 1e-10


def test_round_trip_servo(linkage):
    # inverse is ill-conditioned at the toggles (d alpha/d servo = 0), so stay inside.
    s = np.linspace(0.02, linkage.input_range_rad - 0.02, 401)
    assert np.max(np.abs(inverse(linkage, forward(linkage, s)) - s)) < 1e-9


def test_scalar_in_scalar_out(published):
    assert isinstance(forward(published, 0.5), float)
    assert isinstance(inverse(published, 0.5), float)
    assert isinstance(transmission_angle(published, 0.5), float)
    assert isinstance(servo_rate_to_alpha_rate(published, 0.5, 1.0), float)
    assert forward(published, np.array([0.5, 1.0])).shape == (2,)


def test_monotonic(linkage):
    s = np.linspace(0.0, linkage.input_range_rad, 5001)
    alpha = forward(linkage, s)
    assert np.all(np.diff(alpha) > 0)
    assert alpha[0] == pytest.approx(0.0, abs=1e-12)
    assert alpha[-1] == pytest.approx(linkage.alpha_max_rad, abs=1e-9)


def test_loop_closure(linkage):
    s = np.linspace(0.0, linkage.input_range_rad, 101)
    p = joint_positions(linkage, s)
    n = np.linalg.norm
    assert np.allclose(n(p["A"] - p["O"], axis=-1), linkage.a_m, atol=1e-12)
    assert np.allclose(n(p["B"] - p["A"], axis=-1), linkage.b_m, atol=1e-12)
    assert np.allclose(n(p["B"] - p["P"], axis=-1), linkage.c_m, atol=1e-12)
    assert np.allclose(n(p["P"] - p["O"], axis=-1), linkage.d_m, atol=1e-12)
    # toggles: |OB| = b - a at alpha = 0 and b + a at alpha_max
    ob = n(p["B"], axis=-1)
    assert ob[0] == pytest.approx(linkage.b_m - linkage.a_m, abs=1e-10)
    assert ob[-1] == pytest.approx(linkage.b_m + linkage.a_m, abs=1e-10)


def test_physical_limit_under_full_rotation(linkage):
    """Paper requirement: even a runaway servo keeps alpha inside [0, alpha_max]."""
    s = np.linspace(-4 * math.pi, 4 * math.pi, 40001)
    alpha = forward(linkage, s, full_rotation=True)
    assert alpha.min() >= 0.0 and alpha.max() <= linkage.alpha_max_rad
    assert alpha.max() == pytest.approx(linkage.alpha_max_rad, abs=1e-6)


def test_out_of_range_raises(published):
    R, amax = published.input_range_rad, published.alpha_max_rad
    for bad in (-0.01, R + 0.01, float("nan")):
        with pytest.raises(ValueError):
            forward(published, bad)
    with pytest.raises(ValueError, match="outside"):
        forward(published, np.array([0.1, R + 0.01]))
    for bad in (-0.01, amax + 0.01, R90):   # the published linkage cannot reach pi/2
        with pytest.raises(ValueError):
            inverse(published, bad)
    with pytest.raises(ValueError):
        transmission_angle(published, R + 0.01)
    with pytest.raises(ValueError):
        servo_rate_to_alpha_rate(published, -0.01, 1.0)


def test_transmission_angle_in_open_interval(linkage):
    mu = transmission_angle(linkage, np.linspace(0.0, linkage.input_range_rad, 2001))
    assert np.all(mu > 0.0) and np.all(mu < math.pi)


def test_transmission_angle_matches_positions(linkage):
    s = np.linspace(0.0, linkage.input_range_rad, 51)
    p = joint_positions(linkage, s)
    u, v = p["A"] - p["B"], p["P"] - p["B"]
    cosmu = np.sum(u * v, axis=-1) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
    assert np.allclose(transmission_angle(linkage, s), np.arccos(cosmu), atol=1e-9)


# --- rates -----------------------------------------------------------------------------

def test_rate_finite_difference(linkage):
    h = 1e-6
    s = np.linspace(0.01, linkage.input_range_rad - 0.01, 97)
    fd = (forward(linkage, s + h) - forward(linkage, s - h)) / (2 * h)
    an = servo_rate_to_alpha_rate(linkage, s, 1.0)
    assert np.allclose(an, fd, rtol=1e-6, atol=1e-8)
    assert np.all(an > 0)
    # linear in the servo rate, and zero at the two toggles
    assert np.allclose(servo_rate_to_alpha_rate(linkage, s, 3.5), 3.5 * an)
    ends = servo_rate_to_alpha_rate(linkage, np.array([0.0, linkage.input_range_rad]), 1.0)
    assert np.allclose(ends, 0.0, atol=1e-6)
