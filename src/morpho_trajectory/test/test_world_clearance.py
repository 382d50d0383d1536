"""World files and the real footprint's clearance (rotor discs and arms, yaw and alpha)."""
import math

import numpy as np
import pytest

from morpho_model.config import ConfigError
from morpho_model.footprint import length_m, width_m
from morpho_model.geometry import rotor_positions_frd
from morpho_model.paths import config_path
from morpho_trajectory.clearance import (ARM_HALF_WIDTH_M, clearance_many, footprint_discs_ned,
                                         footprint_hubs_xy, min_clearance_m, segment_box_distance_xy)
from morpho_trajectory.world import load_world, world_from_dict

BASE = {"start": [0, 0, -1.2], "goal": [3, 0, -1.2],
        "obstacles": [{"name": "w", "min": [1, -2, -3], "max": [1.2, 2, 0]}]}


def world_with(**kw):
    d = {**BASE, **kw}
    return d


@pytest.mark.parametrize("data, field, reason", [
    (world_with(obstacles=[{"min": [1, 1, -3], "max": [1, 2, 0]}]), "obstacles[0].max[0]", "greater than min"),
    (world_with(obstacles=[{"min": [1, 1, -3], "max": [2, 2]}]), "obstacles[0].max", "list of 3"),
    (world_with(obstacles=[{"min": [-1, -1, -3], "max": [1, 1, 0]}]), "start", "inside obstacle"),
    (world_with(obstacles=[{"name": "a", "min": [1, 1, -3], "max": [2, 2, 0]},
                           {"name": "a", "min": [1, -2, -3], "max": [2, -1, 0]}]), "obstacles[1].name", "duplicate"),
    (world_with(obstacles=[{"min": [1, 1, -3], "max": [2, 2, 0], "colour": "red"}]), "obstacles[0].colour", "unknown key"),
    (world_with(bounds={"min": [-1, -1, -3], "max": [2, 1, 0]}), "goal", "outside the bounds"),
    (world_with(obstacles="wall"), "obstacles", "list"),
    ({"start": [0, 0, -1]}, "goal", "missing"),
    (world_with(gaol=[1, 1, 1]), "gaol", "unknown key"),
])
def test_world_validation_names_the_field(data, field, reason):
    with pytest.raises(ConfigError) as err:
        world_from_dict(data, "w.yaml")
    assert err.value.field == field and reason in str(err.value) and err.value.file == "w.yaml"


def test_default_bounds_and_shipped_world():
    w = world_from_dict(BASE)
    assert w.bounds_min_ned[0] == pytest.approx(-1.0) and w.bounds_max_ned[0] == pytest.approx(4.0)
    gap = load_world(config_path("worlds/gap_course.yaml"))
    names = [b.name for b in gap.obstacles]
    assert {"entrance_west", "entrance_east", "corridor_west", "corridor_east"} <= set(names)
    boxes = {b.name: b for b in gap.obstacles}
    assert boxes["entrance_east"].min_ned[1] - boxes["entrance_west"].max_ned[1] == pytest.approx(0.330)
    assert boxes["corridor_east"].min_ned[1] - boxes["corridor_west"].max_ned[1] == pytest.approx(0.468)
    assert all(b.min_ned[2] == -3.0 and b.max_ned[2] == 0.0 for b in gap.obstacles)
    extent = np.array(gap.bounds_max_ned[:2]) - np.array(gap.bounds_min_ned[:2])
    assert 4.0 <= extent.min() and extent.max() <= 10.0


@pytest.mark.parametrize("alpha", [0.0, 0.4, 1.0, math.pi / 2])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_hubs_match_the_vehicle_model_rotated_by_yaw(vehicle, alpha, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    body = rotor_positions_frd(alpha, vehicle)[:, :2]
    expected = body @ np.array([[c, s], [-s, c]]) + np.array([1.0, -2.0])
    hubs = footprint_hubs_xy(np.array([[1.0, -2.0, -1.0]]), yaw, alpha, vehicle)[0]
    assert np.allclose(hubs, expected, atol=1e-12)
    discs, r = footprint_discs_ned((1.0, -2.0, -1.0), yaw, alpha, vehicle)
    assert np.allclose(discs[:, :2], expected) and r == pytest.approx(vehicle.geometry.footprint_diameter_m / 2)


@pytest.mark.parametrize("alpha", [0.0, 0.5, 1.2, math.pi / 2])
def test_extent_is_width_and_length(vehicle, alpha):
    discs, r = footprint_discs_ned((0.0, 0.0, -1.0), 0.0, alpha, vehicle)
    assert 2 * (np.abs(discs[:, 1]).max() + r) == pytest.approx(float(width_m(alpha, vehicle)))
    assert 2 * (np.abs(discs[:, 0]).max() + r) == pytest.approx(float(length_m(alpha, vehicle)))
    assert float(width_m(0.0, vehicle)) == pytest.approx(0.447, abs=1e-3)


def slot(width, z=(-3.0, 0.0), length=2.0):
    half = width / 2
    return world_from_dict({"start": [-3, 0, -1.2], "goal": [3, 0, -1.2], "obstacles": [
        {"name": "left", "min": [-length / 2, -3, z[0]], "max": [length / 2, -half, z[1]]},
        {"name": "right", "min": [-length / 2, half, z[0]], "max": [length / 2, 3, z[1]]}]})


@pytest.mark.parametrize("alpha", [0.3, 1.0, math.pi / 2])
def test_clearance_in_a_slot_depends_on_yaw_and_alpha(vehicle, alpha):
    w = slot(0.6)
    aligned = min_clearance_m(w, (0, 0, -1.2), 0.0, alpha, vehicle)
    assert aligned == pytest.approx((0.6 - float(width_m(alpha, vehicle))) / 2, abs=1e-12)
    flipped = min_clearance_m(w, (0, 0, -1.2), math.pi, alpha, vehicle)
    assert flipped == pytest.approx(aligned, abs=1e-12)                  # symmetric under a half turn
    across = min_clearance_m(w, (0, 0, -1.2), math.pi / 2, alpha, vehicle)
    assert across == pytest.approx((0.6 - float(length_m(alpha, vehicle))) / 2, abs=1e-12)
    off = min_clearance_m(w, (0, 0.05, -1.2), 0.0, alpha, vehicle)
    assert off == pytest.approx(aligned - 0.05, abs=1e-12)


def test_obstacles_outside_the_height_band_and_bounds(vehicle):
    low = slot(0.3, z=(-0.5, 0.0))            # walls only up to 0.5 m above the floor
    assert min_clearance_m(low, (0, 0, -1.2), 0.0, 0.0, vehicle) > 1.0
    assert min_clearance_m(low, (0, 0, -0.45), 0.0, 0.0, vehicle) < 0
    w = world_from_dict({"start": [0, 0, -1], "goal": [1, 0, -1], "bounds": {"min": [-1, -1, -3], "max": [2, 1, 0]}})
    r = vehicle.geometry.footprint_diameter_m / 2
    hub = vehicle.geometry.arm_length_m / math.sqrt(2)
    assert min_clearance_m(w, (0, 0.5, -1), 0.0, 0.0, vehicle) == pytest.approx(0.5 - hub - r)


def test_thin_wall_between_the_rotors_is_a_collision(vehicle):
    """Discs alone would let a 10 cm wall pass between front and rear rotors; the arms don't."""
    w = world_from_dict({"start": [-2, 0, -1], "goal": [2, 0, -1],
                         "obstacles": [{"name": "thin", "min": [-0.05, 0.5, -3], "max": [0.05, 0.6, 0]}]})
    pos = (0.0, 0.55, -1.0)
    c = min_clearance_m(w, pos, 0.0, math.pi / 2, vehicle)
    assert c == pytest.approx(-(0.05 + ARM_HALF_WIDTH_M), abs=1e-9)
    discs, r = footprint_discs_ned(pos, 0.0, math.pi / 2, vehicle)
    assert np.all(np.abs(discs[:, 0]) - r > 0.05)                        # the discs really straddle it


def test_segment_box_distance():
    mins, maxs = np.array([[0.4, -0.1]]), np.array([[0.6, 0.1]])
    p0 = np.array([[0.0, 0.0], [0.0, 0.3], [0.5, 0.5], [0.45, 0.0]])
    p1 = np.array([[1.0, 0.0], [1.0, 0.3], [0.5, 0.2], [0.55, 0.0]])
    d = segment_box_distance_xy(p0, p1, mins, maxs)[:, 0]
    assert d[0] == pytest.approx(-0.1) and d[1] == pytest.approx(0.2) and d[2] == pytest.approx(0.1)
    assert d[3] < 0


def test_clearance_many_matches_single_calls(vehicle):
    w = load_world(config_path("worlds/gap_course.yaml"))
    rng = np.random.default_rng(3)
    pos = np.column_stack([rng.uniform(0, 6, 50), rng.uniform(-2, 2, 50), np.full(50, -1.2)])
    yaw, alpha = rng.uniform(-3, 3, 50), rng.uniform(0, 1.5, 50)
    many = clearance_many(w, pos, yaw, alpha, vehicle)
    single = [min_clearance_m(w, p, y, a, vehicle) for p, y, a in zip(pos, yaw, alpha)]
    assert np.allclose(many, single)
