"""Property-based tests (hypothesis) for the parsers and the controllers (issue 8).

Parsers: any mapping, any damaged leaf of a shipped file and any text never raise anything
but ConfigError; valid missions round-trip through save/load. Controllers: for every finite,
in-range input no NaN/inf comes out and every output stays within its limits.
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from morpho_model.config import ConfigError, load_yaml_mapping
from morpho_model.paths import config_dir
from morpho_model.vehicle import load_vehicle, vehicle_from_dict
from morpho_trajectory.mission import (Mission, Waypoint, load_mission, mission_from_dict,
                                       mission_to_dict, save_mission)
from morpho_trajectory.world import world_from_dict

CFG = config_dir()
SETTINGS = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
VEHICLE = load_vehicle()
VEHICLE_DATA = yaml.safe_load((CFG / "vehicles" / "morphocopter_4_2.yaml").read_text())
MISSION_DATA = yaml.safe_load((CFG / "missions" / "fold_unfold.yaml").read_text())
WORLD_DATA = yaml.safe_load((CFG / "worlds" / "gap_course.yaml").read_text())

# --------------------------------------------------------------------------- parsers

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**6, 10**6), st.floats(allow_nan=True),
                    st.text(max_size=8))
values = st.recursive(scalars, lambda inner: st.one_of(
    st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=6), inner, max_size=4)), max_leaves=12)
KEYS = ["name", "mass_kg", "geometry", "waypoints", "pos", "t", "alpha", "start", "goal", "obstacles",
        "min", "max", "bounds", "order", "speed", "rotors", "spin", "fold", "linkage", "gains"]
mappings = st.dictionaries(st.one_of(st.sampled_from(KEYS), st.text(max_size=6)), values, max_size=8)
PARSERS = {"vehicle": vehicle_from_dict, "mission": mission_from_dict, "world": world_from_dict}
SHIPPED = {"vehicle": VEHICLE_DATA, "mission": MISSION_DATA, "world": WORLD_DATA}


def _only_config_error(parse, data):
    try:
        parse(data, "fuzz.yaml")
    except ConfigError as exc:
        assert exc.file == "fuzz.yaml" and exc.field and str(exc).startswith("fuzz.yaml: field '")


@pytest.mark.parametrize("fmt", sorted(PARSERS))
@SETTINGS
@given(data=st.one_of(mappings, values))
@example(data={"waypoints": [], "": None})            # an empty key is named too (found by CI)
@example(data={"waypoints": [{"": 1.0, "pos": [0, 0, -1]}]})
def test_any_data_gives_a_result_or_a_config_error(fmt, data):
    _only_config_error(PARSERS[fmt], data)


def _leaves(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _leaves(v, path + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _leaves(v, path + (i,))
    yield path


@pytest.mark.parametrize("fmt", sorted(PARSERS))
@SETTINGS
@given(st.data())
def test_one_damaged_field_of_a_shipped_file(fmt, data):
    """Replace or delete one item anywhere in a valid file: a result or a ConfigError."""
    doc = copy.deepcopy(SHIPPED[fmt])
    paths = [p for p in _leaves(doc) if p]
    path = data.draw(st.sampled_from(paths))
    node = doc
    for key in path[:-1]:
        node = node[key]
    if data.draw(st.booleans()):
        node[path[-1]] = data.draw(values)
    else:
        del node[path[-1]]
    _only_config_error(PARSERS[fmt], doc)


@SETTINGS
@given(text=st.one_of(st.text(max_size=200), st.binary(max_size=200).map(lambda b: b.decode("latin-1"))),
       raw=st.binary(max_size=64))
def test_any_file_content_gives_a_mapping_or_a_config_error(tmp_path, text, raw):
    for content in (text.encode("utf-8", "surrogatepass"), raw):
        path = tmp_path / "f.yaml"
        path.write_bytes(content)
        try:
            assert isinstance(load_yaml_mapping(path), dict)
        except ConfigError as exc:
            assert exc.file == str(path)


coord = st.floats(-50.0, 50.0, allow_nan=False)
waypoint = st.builds(
    dict, pos=st.lists(coord, min_size=3, max_size=3),
    yaw=st.one_of(st.none(), st.floats(-3.1, 3.1)), alpha=st.one_of(st.none(), st.floats(0.0, math.pi / 2)),
    stop=st.booleans())


@SETTINGS
@given(wps=st.lists(waypoint, min_size=2, max_size=6), timed=st.booleans(), order=st.sampled_from(["snap", "jerk"]),
       alpha=st.one_of(st.none(), st.floats(0.0, math.pi / 2)), speed=st.one_of(st.none(), st.floats(0.1, 5.0)))
def test_valid_missions_round_trip_through_save_and_load(tmp_path, wps, timed, order, alpha, speed):
    waypoints = [Waypoint(tuple(w["pos"]), float(i * 2.0) if timed else None, w["yaw"], w["alpha"], w["stop"])
                 for i, w in enumerate(wps)]
    m = Mission(order, waypoints, alpha_rad=alpha, speed_mps=speed, description="prop")
    back = load_mission(save_mission(m, tmp_path / "m.yaml", header="round trip\nsecond line"))
    assert back.order == m.order and back.description == "prop" and len(back.waypoints) == len(wps)
    for a, b in zip(m.waypoints, back.waypoints):
        assert np.allclose(a.pos_ned, b.pos_ned, atol=1e-4) and a.stop == b.stop
        for x, y, tol in ((a.t, b.t, 1e-3), (a.yaw_rad, b.yaw_rad, 1e-4), (a.alpha_rad, b.alpha_rad, 1e-4)):
            assert (x is None) == (y is None) and (x is None or abs(x - y) <= tol)
    assert mission_to_dict(load_mission(save_mission(back, tmp_path / "m2.yaml"))) == mission_to_dict(back)


# --------------------------------------------------------------------------- controllers

from morpho_control.attitude import CONTROLLERS, AttitudeController  # noqa: E402
from morpho_control.loops import AttitudeLoop, PositionLoop, PositionTargets  # noqa: E402
from morpho_model.px4_mixer import Px4Mixer  # noqa: E402
from morpho_control.position import PositionController  # noqa: E402
from morpho_model.geometry import effectiveness_matrix  # noqa: E402

vec = lambda lim: st.lists(st.floats(-lim, lim, allow_nan=False), min_size=3, max_size=3).map(np.array)  # noqa: E731
quats = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda q: np.linalg.norm(q) > 0.1).map(lambda q: np.asarray(q) / np.linalg.norm(q))
rotations = quats.map(lambda q: Rotation.from_quat(q).as_matrix())
alphas = st.floats(VEHICLE.fold.alpha_min_rad, VEHICLE.fold.alpha_max_rad)
dts = st.floats(1e-4, 0.05)


def _finite(*arrays):
    return all(np.all(np.isfinite(np.asarray(a, dtype=float))) for a in arrays)


@SETTINGS
@given(steps=st.lists(st.tuples(dts, vec(100.0), vec(20.0), vec(100.0), vec(5.0), vec(20.0),
                                st.floats(-10.0, 10.0)), min_size=1, max_size=8))
def test_position_controller_output_finite_and_within_limits(steps):
    ctrl = PositionController(VEHICLE)
    tilt = ctrl.max_tilt_rad
    for dt, p, v, p_d, v_d, a_d, yaw in steps:
        out = ctrl.update(dt, p, v, p_d, v_d, a_d, yaw)
        assert _finite(out.f_des_ned, out.R_des, out.thrust_n, out.e_int, out.tilt_rad)
        up = -out.f_des_ned[2]
        assert ctrl.thrust_min_n - 1e-9 <= up and out.thrust_n <= ctrl.thrust_max_n + 1e-6
        assert out.tilt_rad <= tilt + 1e-6
        assert np.allclose(out.R_des.T @ out.R_des, np.eye(3), atol=1e-9) and np.linalg.det(out.R_des) > 0
        assert np.all(np.abs(out.e_int) <= ctrl.gains.integral_limit_m_s + 1e-12)
        # the thrust axis of R_des is the force direction: body -z along f_des
        assert np.allclose(-out.R_des[:, 2] * out.thrust_n, out.f_des_ned, atol=1e-6)


f_des_in_range = st.tuples(st.floats(-15.0, 15.0), st.floats(-15.0, 15.0), st.floats(-40.0, 0.0)).map(np.array)


@pytest.mark.parametrize("mode", CONTROLLERS)
@SETTINGS
@given(steps=st.lists(st.tuples(dts, rotations, vec(20.0), alphas, rotations, f_des_in_range),
                      min_size=1, max_size=6))
def test_attitude_controller_output_finite_for_each_mode(mode, steps):
    ctrl = AttitudeController(VEHICLE, mode)
    r = VEHICLE.rotors
    for dt, R, w, alpha, R_des, f_des in steps:
        out = ctrl.update(dt, R, w, alpha, R_des, f_des)
        assert _finite(out.thrust_n, out.torque_frd, out.e_R, out.tau_prime, out.gain_factors)
        assert out.thrust_n >= 0.0
        assert np.all(np.abs(out.e_R) <= 1.0 + 1e-9)          # vee(R_d^T R - R^T R_d)/2: |.| <= 1
        assert np.all(np.abs(ctrl.e_int) <= ctrl.gains.integral_limit_rad_s + 1e-12)
        if mode == "allocation":
            assert _finite(out.rotor_thrusts_n)
            assert np.all(out.rotor_thrusts_n >= r.thrust_min_n - 1e-6)
            assert np.all(out.rotor_thrusts_n <= r.thrust_max_n + 1e-6)
        else:
            assert out.rotor_thrusts_n is None


@SETTINGS
@given(events=st.lists(st.tuples(st.floats(0.0, 0.3), st.integers(0, 3), vec(50.0), vec(10.0), quats,
                                 st.floats(-3.0, 3.0), st.booleans()), min_size=1, max_size=15))
def test_position_loop_tick_never_outputs_nan(events):
    loop = PositionLoop(PositionController(VEHICLE), 100.0)
    t = 0.0
    for gap, kind, a, b, q, yaw, armed in events:
        t += gap
        if kind == 0:
            loop.on_odometry(t, a, b, q)
        elif kind == 1:
            loop.on_setpoint(t, PositionTargets(a, b, np.clip(b, -5, 5), yaw))
        elif kind == 2:
            loop.on_armed(armed)
        cmd = loop.tick(t)
        if cmd is None:
            assert not loop.odometry_fresh(t)
        else:
            assert _finite(cmd.R_des, cmd.f_des_over_m_ned)
            assert np.linalg.norm(cmd.f_des_over_m_ned) * VEHICLE.mass_kg <= loop.ctrl.thrust_max_n + 1e-6


B0 = effectiveness_matrix(0.0, VEHICLE)


@pytest.mark.parametrize("mode", CONTROLLERS)
@SETTINGS
@given(events=st.lists(st.tuples(st.floats(0.0, 0.2), st.integers(0, 3), quats, vec(20.0), vec(30.0),
                                 rotations, alphas, st.booleans()), min_size=1, max_size=15))
def test_attitude_loop_tick_never_outputs_nan(mode, events):
    loop = AttitudeLoop(AttitudeController(VEHICLE, mode), 250.0, B0)
    t = 0.0
    for gap, kind, q, w, acc, R_des, alpha, armed in events:
        t += gap
        if kind == 0:
            loop.on_imu(t, q, w, acc if armed else None)
        elif kind == 1:
            loop.on_setpoint(t, R_des, np.array([0.0, 0.0, -VEHICLE.gravity_mps2]) + 0.1 * acc)
        elif kind == 2:
            loop.on_fold(alpha)
        else:
            loop.on_armed(armed)
        cmd = loop.tick(t)
        if cmd is not None:
            assert _finite(cmd.thrust_n, cmd.torque_frd)
            assert cmd.thrust_n >= 0.0
            if loop.in_failsafe:      # the damped descent never asks for more than 1.3 m g upward
                assert cmd.thrust_n <= 1.3 * VEHICLE.weight_n / math.cos(math.radians(89)) + 1e-6


any_float = st.floats(allow_nan=True, allow_infinity=True)


@SETTINGS
@given(controls=st.lists(any_float, min_size=4, max_size=4), thrust=st.floats(0.0, 60.0), torque=vec(5.0))
def test_mixer_outputs_within_rotor_limits(controls, thrust, torque):
    mixer = Px4Mixer(VEHICLE)
    r = VEHICLE.rotors
    out = mixer.mix(controls)                       # PX4 treats NaN as 0 and clips the rest
    assert _finite(out) and np.all(out >= r.thrust_min_n - 1e-9) and np.all(out <= r.thrust_max_n + 1e-9)
    c = mixer.normalize(thrust, torque)
    assert _finite(c) and np.all(np.abs(c[:3]) <= 1.0) and 0.0 <= c[3] <= 1.0
    out = mixer.mix(c)
    assert _finite(out) and np.all(out >= r.thrust_min_n - 1e-9) and np.all(out <= r.thrust_max_n + 1e-9)
    if not mixer.last_saturated and np.all(np.abs(c[:3]) < 1.0) and 0.0 < c[3] < 1.0:
        assert np.allclose(mixer.wrench_at_alpha0(c), [thrust, *torque], atol=1e-6)   # exact inverse


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_controllers_reject_non_finite_input(bad):
    """The counterpart of the properties above: non-finite input is a ValueError, never NaN out."""
    ctrl = PositionController(VEHICLE)
    with pytest.raises(ValueError):
        ctrl.update(0.01, [0, 0, bad], np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.0)
    for mode in CONTROLLERS:
        with pytest.raises(ValueError):
            AttitudeController(VEHICLE, mode).update(0.004, np.eye(3), [bad, 0, 0], 0.0, np.eye(3), [0, 0, -17])
    with pytest.raises(ValueError):
        Px4Mixer(VEHICLE).normalize(bad, np.zeros(3))
