"""The vehicle's parts at alpha (what the visualizer, the recorder's transforms and `morpho bag
animate` draw): known answers from the vehicle file and invariants of the geometry."""
import math

import numpy as np
import pytest

from morpho_model import parts as P
from morpho_model.footprint import length_m, width_m
from morpho_model.geometry import rotor_positions_frd, rotor_thrust_axes_frd
from morpho_model.vehicle import load_vehicle

V = load_vehicle()
ALPHAS = np.linspace(0.0, math.pi / 2, 7)


def extents(outline):
    return np.ptp(outline[:, 0]), np.ptp(outline[:, 1])


def test_footprint_width_known_answers():
    """447 mm wide at alpha = 0 (the X quad), 138 mm folded: the paper's numbers."""
    x0, y0 = extents(P.footprint_outline_frd(0.0, V))
    assert y0 == pytest.approx(0.447, abs=0.5e-3) and x0 == pytest.approx(0.447, abs=0.5e-3)
    x1, y1 = extents(P.footprint_outline_frd(math.pi / 2, V))
    assert y1 == pytest.approx(0.138, abs=0.5e-3)
    assert x1 == pytest.approx(2 * 0.21821 + 0.1384, abs=1e-9)          # 574.8 mm long when folded


@pytest.mark.parametrize("alpha", ALPHAS)
def test_outline_extent_is_width_and_length(alpha):
    x, y = extents(P.footprint_outline_frd(alpha, V, points_per_arc=16))
    assert y == pytest.approx(width_m(alpha, V), abs=1e-12)
    assert x == pytest.approx(length_m(alpha, V), abs=1e-12)
    shape = P.vehicle_shape(alpha, V)
    assert shape.width_m == pytest.approx(width_m(alpha, V))


@pytest.mark.parametrize("alpha", ALPHAS)
def test_outline_encloses_every_envelope_disc(alpha):
    """Every point of every disc is inside the outline (a convex polygon, clockwise in x-y)."""
    ring = P.footprint_outline_frd(alpha, V, points_per_arc=32)
    hubs = rotor_positions_frd(alpha, V)[:, :2]
    r = 0.5 * V.geometry.footprint_diameter_m
    edges = np.roll(ring, -1, axis=0) - ring
    keep = np.linalg.norm(edges, axis=1) > 1e-12
    a, e = ring[keep], edges[keep]
    th = np.linspace(0, 2 * np.pi, 73)
    pts = (hubs[:, None, :] + 0.999 * r * np.stack([np.cos(th), np.sin(th)], axis=1)[None]).reshape(-1, 2)
    # for a ring turning toward +y from +x, the inside is on the left of each edge
    cross = e[None, :, 0] * (pts[:, None, 1] - a[None, :, 1]) - e[None, :, 1] * (pts[:, None, 0] - a[None, :, 0])
    assert np.all(cross >= -1e-12)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_rotors_symmetric(alpha):
    hubs = rotor_positions_frd(alpha, V)
    assert hubs[1, :2] == pytest.approx(-hubs[0, :2])        # rear-left opposite front-right (upper arm)
    assert hubs[3, :2] == pytest.approx(-hubs[2, :2])        # rear-right opposite front-left (lower arm)
    assert hubs[2, :2] == pytest.approx(hubs[0, :2] * [1, -1])   # the arms mirror about body x
    assert np.linalg.norm(hubs[:, :2], axis=1) == pytest.approx([V.geometry.arm_length_m] * 4)


@pytest.mark.parametrize("alpha", ALPHAS)
def test_part_frames_carry_the_rotors(alpha):
    """Arm frame o rotor mount puts each rotor at its hub, its z against the thrust."""
    shape = P.vehicle_shape(alpha, V)
    mounts = P.rotor_mounts_frd(V)
    hubs = rotor_positions_frd(alpha, V)
    axes = rotor_thrust_axes_frd(alpha, V)
    for i, name in enumerate(P.ROTOR_FRAMES):
        arm, pose = mounts[name]
        part = shape.parts[arm]
        assert part.R @ pose.origin + part.origin == pytest.approx(hubs[i], abs=1e-12)
        R = part.R @ pose.R
        assert R[:, 2] == pytest.approx(-axes[i], abs=1e-12)
        assert shape.rotor_R_frd[i] == pytest.approx(R)
        assert np.linalg.det(R) == pytest.approx(1.0)
    assert shape.arms_frd[0] == pytest.approx(hubs[[1, 0]])
    assert shape.arms_frd[1] == pytest.approx(hubs[[3, 2]])


def test_part_frames_known_answers():
    A0 = math.pi / 4
    p0 = P.part_poses_frd(0.0, V)
    assert p0["upper_arm"].R == pytest.approx(P.rot_z(A0))           # toward front-right
    assert p0["lower_arm"].R == pytest.approx(P.rot_z(-A0))          # toward front-left
    assert p0["fc"].R == pytest.approx(np.eye(3))                    # unfolded: the body frame
    assert p0["upper_arm"].origin == pytest.approx([0, 0, -0.030])   # upper rotor plane, above
    assert p0["lower_arm"].origin == pytest.approx([0, 0, 0.015])
    p1 = P.part_poses_frd(math.pi / 2, V)
    assert p1["upper_arm"].R == pytest.approx(np.eye(3), abs=1e-12)  # folded: both arms along x
    assert p1["lower_arm"].R == pytest.approx(np.eye(3), abs=1e-12)
    assert p1["fc"].R == pytest.approx(P.rot_z(math.pi / 4))
    for a in ALPHAS:
        p = P.part_poses_frd(a, V)
        # the flight controller is fixed to the lower arm (+45 deg from it) and yawed alpha/2
        assert p["lower_arm"].R.T @ p["fc"].R == pytest.approx(P.rot_z(math.pi / 4))
        assert p["fc"].R == pytest.approx(P.rot_z(a / 2))
        # the joint angle between the arms' directions is pi/2 - alpha
        c = p["upper_arm"].R[:, 0] @ p["lower_arm"].R[:, 0]
        assert math.acos(c) == pytest.approx(math.pi / 2 - a)


def test_rotor_mounts_tilt_inward():
    d = V.geometry.motor_tilt_rad
    for name, (arm, pose) in P.rotor_mounts_frd(V).items():
        i = int(name[-1])
        assert arm == ("upper_arm" if i in (0, 1) else "lower_arm")
        thrust = -pose.R[:, 2]
        assert thrust[2] == pytest.approx(-math.cos(d))               # up
        assert np.sign(thrust[0]) == -np.sign(pose.origin[0])         # toward the joint
        assert abs(thrust[0]) == pytest.approx(math.sin(d))


def test_outline_in_the_world_turns_with_yaw():
    ring = P.footprint_outline_ned([1.0, 2.0, -1.2], math.pi / 2, 0.8, V)
    north, east = extents(ring)
    assert north == pytest.approx(width_m(0.8, V))       # facing east: the width lies north-south
    assert east == pytest.approx(length_m(0.8, V))
    assert ring.mean(axis=0) == pytest.approx([1.0, 2.0], abs=1e-9)


def test_bad_input():
    with pytest.raises(ValueError, match="points_per_arc"):
        P.footprint_outline_frd(0.0, V, points_per_arc=0)
    with pytest.raises(ValueError, match="alpha"):
        P.vehicle_shape(float("nan"), V)
