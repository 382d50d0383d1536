"""Mission files: validation errors, round trip, the shipped missions."""
import numpy as np
import pytest

from morpho_model.config import ConfigError
from morpho_model.paths import config_path
from morpho_trajectory.feasibility import check_feasibility
from morpho_trajectory.mission import load_mission, mission_from_dict, save_mission
from morpho_trajectory.trajectory import solve_mission

OK = {"waypoints": [{"t": 0.0, "pos": [0, 0, -1.2]}, {"t": 4.0, "pos": [2, 0, -1.2], "alpha": 1.5708}]}


def with_(**changes):
    data = {"waypoints": [dict(w) for w in OK["waypoints"]]}
    for key, value in changes.items():
        if key.startswith("wp1_"):
            if value is None:
                data["waypoints"][1].pop(key[4:], None)
            else:
                data["waypoints"][1][key[4:]] = value
        else:
            data[key] = value
    return data


@pytest.mark.parametrize("data, field, reason", [
    (with_(order="crackle"), "order", "must be one of"),
    (with_(wp1_pos=[1, 2]), "waypoints[1].pos", "list of 3"),
    (with_(wp1_pos=None), "waypoints[1].pos", "missing"),
    (with_(wp1_t=-1.0), "waypoints[1].t", ">= 0"),
    (with_(wp1_t=0.0), "waypoints[1].t", "increase"),
    (with_(wp1_alpha=2.0), "waypoints[1].alpha", "<="),
    (with_(wp1_yaw="north"), "waypoints[1].yaw", "number"),
    (with_(wp1_stop="yes"), "waypoints[1].stop", "true or false"),
    (with_(wp1_speed=1.0), "waypoints[1].speed", "unknown key"),
    (with_(waypoint=[]), "waypoint", "unknown key"),
    (with_(start_vel=[0, 0]), "start_vel", "list of 3"),
    (with_(speed=0.0), "speed", "> 0"),
    ({"waypoints": [{"pos": [0, 0, -1]}]}, "waypoints", "at least 2"),
    ({"waypoints": "none"}, "waypoints", "list"),
    ({"waypoints": [{"t": 1.0, "pos": [0, 0, -1]}, {"pos": [1, 0, -1]}]}, "waypoints[0].t", "first waypoint"),
    ({"waypoints": [{"pos": [0, 0, -1]}, {"pos": [1, 0, float("nan")]}]}, "waypoints[1].pos[2]", "finite"),
])
def test_validation_errors_name_file_field_and_value(data, field, reason):
    with pytest.raises(ConfigError) as err:
        mission_from_dict(data, "mission.yaml")
    assert err.value.file == "mission.yaml" and err.value.field == field
    assert reason in str(err.value) and str(err.value).startswith("mission.yaml: field '")


def test_file_errors(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_mission(tmp_path / "none.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("waypoints: [\n")
    with pytest.raises(ConfigError, match="malformed YAML"):
        load_mission(bad)


def test_round_trip(tmp_path):
    m = mission_from_dict({"order": "jerk", "alpha": 0.3, "speed": 0.7, "start_vel": [0.1, 0, 0],
                           "description": "round trip", "waypoints": [
                               {"pos": [0, 0, -1.2], "yaw": 0.5},
                               {"t": 3.0, "pos": [1.25, -0.5, -1.0], "alpha": 1.0, "stop": True},
                               {"pos": [2, 0, -1.2]}]})
    path = save_mission(m, tmp_path / "m.yaml", header="generated\nby a test")
    text = path.read_text()
    assert text.startswith("# generated\n# by a test\n")
    back = load_mission(path)
    assert back.waypoints == m.waypoints and back.order == "jerk" and back.alpha_rad == 0.3
    assert back.speed_mps == 0.7 and back.start_vel_ned == (0.1, 0.0, 0.0) and back.description == "round trip"


@pytest.mark.parametrize("name", ["hover", "figure8", "diamond", "fold_unfold", "gap_course"])
def test_shipped_missions_are_valid_and_feasible(vehicle, name):
    mission = load_mission(config_path(f"missions/{name}.yaml"))
    traj = solve_mission(mission, vehicle)
    check_feasibility(traj, vehicle)
    assert np.allclose(traj.sample(0.0).vel_ned, 0.0)


@pytest.mark.parametrize("name, extent_m, duration_s", [("figure8", (1.0, 2.0), 20.0), ("diamond", (2.0, 2.0), 22.0)])
def test_paper_shapes_at_constant_altitude(vehicle, name, extent_m, duration_s):
    traj = solve_mission(load_mission(config_path(f"missions/{name}.yaml")), vehicle)
    s = traj.sample_many(np.linspace(0, traj.duration_s, 2001))
    assert np.allclose(s["pos_ned"][:, 2], -1.2)
    span = s["pos_ned"][:, :2].max(axis=0) - s["pos_ned"][:, :2].min(axis=0)
    assert np.allclose(span, extent_m, atol=0.1) and traj.duration_s == duration_s


@pytest.mark.parametrize("alpha", [0.0, 0.7854, 1.0, 1.5708])
def test_shapes_are_parameterised_by_alpha(vehicle, alpha):
    for name in ("hover", "figure8", "diamond"):
        m = load_mission(config_path(f"missions/{name}.yaml")).with_default_alpha(alpha)
        traj = solve_mission(m, vehicle)
        a = traj.sample_many(np.linspace(0, traj.duration_s, 50))["alpha_rad"]
        assert np.allclose(a, min(alpha, vehicle.fold.alpha_max_rad))
        check_feasibility(traj, vehicle)
