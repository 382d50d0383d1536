"""The trajectory node's pre-flight clearance check refuses unsafe folds."""
from dataclasses import replace

import pytest

from morpho_model.paths import config_path
from morpho_model.vehicle import load_vehicle
from morpho_trajectory.mission import load_mission
from morpho_trajectory.safety import check_clearance
from morpho_trajectory.trajectory import solve_mission
from morpho_trajectory.world import load_world

V = load_vehicle()
WORLD = load_world(config_path("worlds/gap_course.yaml"))
MISSION = load_mission(config_path("missions/gap_course.yaml"))


def test_planned_gap_mission_passes():
    check = check_clearance(solve_mission(MISSION, V), WORLD, V, margin_m=0.02)
    assert check.ok and check.min_clearance_m >= 0.02


def test_unfolding_inside_the_entrance_is_refused():
    unfolded = replace(MISSION, waypoints=[replace(w, alpha_rad=0.0) for w in MISSION.waypoints])
    check = check_clearance(solve_mission(unfolded, V), WORLD, V)
    assert not check.ok and check.min_clearance_m < 0
    assert "entrance" in check.obstacle
    assert "need >= 0.0 mm" in check.describe(0.0)
