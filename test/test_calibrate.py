"""Thrust calibration (issue 25 items 3 and 5): the simulator's wrong thrust map, the estimator
recovering it, the calibrated vehicle file through the bridge, and `morpho calibrate thrust`."""
import json
import math
import os
from dataclasses import replace

import numpy as np
import pytest

os.environ["MAVLINK20"] = "1"

from morpho_bringup.calibrate import (CalibrationError, HoverCriteria, calibrate_bag, estimate_thrust_scale,  # noqa: E402
                                      main, thrust_from_attitude_setpoints, write_calibrated_vehicle)
from morpho_model.geometry import effectiveness_matrix  # noqa: E402
from morpho_model.paths import default_vehicle_path  # noqa: E402
from morpho_model.vehicle import load_vehicle  # noqa: E402
from morpho_sim.closed_loop import Reference, run_closed_loop  # noqa: E402
from morpho_sim.mismatch import Mismatch, Ranges, draw  # noqa: E402
from morpho_sim.plant import Plant  # noqa: E402

DATA = os.path.join(os.path.dirname(__file__), "data")
HOVER_BAG = os.path.join(DATA, "hover_a0", "bag")
T_UP, T_HOLD, T_DOWN, T_END = 3.0, 13.0, 16.0, 18.0     # take-off, hover until, landed by, end


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


def _smooth(s: float) -> float:
    s = min(1.0, max(0.0, s))
    return s * s * s * (10 - 15 * s + 6 * s * s)        # min-jerk 0 -> 1


def hover_flight(t: float) -> Reference:
    """Ground -> 1 m in T_UP s, hover, back to the ground by T_DOWN: a calibration flight with a
    take-off and a landing the estimator has to leave out."""
    if t < T_HOLD:
        z = -_smooth(t / T_UP)
    else:
        z = -1.0 + _smooth((t - T_HOLD) / (T_DOWN - T_HOLD))
    return Reference(np.array([0.0, 0.0, z]))


def fly(vehicle, k: float, seed: int = 0):
    return run_closed_loop(vehicle, hover_flight, T_END, seed=seed, initial_pos_ned=np.zeros(3),
                           plant_kwargs={"thrust_scale": k})


def odometry_like(r, seed: int):
    """The closed loop logs the true state; the estimator's odometry in a bag is noisier.
    Noise at or above what the state estimator publishes in simulation (hover_a0: 1 sigma of
    v_z 0.01 m/s): 0.5 mm, 0.02 m/s, 0.1 deg."""
    rng = np.random.default_rng(seed)
    n = len(r.t)
    pos = r.pos_ned + rng.normal(0.0, 5e-4, (n, 3))
    vel = r.vel_ned + rng.normal(0.0, 0.02, (n, 3))
    q = r.quat_xyzw + rng.normal(0.0, 0.5 * math.radians(0.1), (n, 4))
    return pos, vel, q / np.linalg.norm(q, axis=1, keepdims=True)


def commanded_thrust(vehicle, r):
    # the collective thrust the attitude loop asked for: row 0 of B(0) on the mixer's rotor thrusts
    return r.rotor_cmd_n @ effectiveness_matrix(0.0, vehicle)[0]


# --- the simulated wrong thrust map ---------------------------------------------------------

def test_plant_thrust_scale_multiplies_every_rotors_thrust_per_command(vehicle):
    cmd = np.array([4.0, 5.0, 6.0, 4.5])
    a = Plant(vehicle, 500.0, 0)
    b = Plant(vehicle, 500.0, 0, thrust_scale=1.15)
    for p in (a, b):
        p.reset((0.0, 0.0, -5.0))
        p.step(cmd, dt=0.5)                  # 0.5 s = 17 motor time constants: settled
    # the lag's residual after 17 time constants is e^-17 ~ 4e-8 of the step
    np.testing.assert_allclose(b.thrusts, 1.15 * cmd, rtol=1e-6)
    np.testing.assert_allclose(a.thrusts, cmd, rtol=1e-6)
    for bad in (0.0, -1.0, float("nan"), 5.0, True):
        with pytest.raises(ValueError, match="thrust_scale"):
            Plant(vehicle, 500.0, 0, thrust_scale=bad)


def test_default_thrust_scale_is_bit_identical(vehicle):
    a = Plant(vehicle, 500.0, 0)
    b = Plant(vehicle, 500.0, 0, thrust_scale=1.0)
    for p in (a, b):
        p.reset((0.0, 0.0, -1.0))
        p.step([4.7, 4.9, 4.8, 5.1], dt=0.3)
    assert a.y == b.y and a.thrusts.tolist() == b.thrusts.tolist()


def test_mismatch_draws_the_thrust_map_last_and_only_when_asked():
    old = draw(11)
    new = draw(11, Ranges(thrust_scale_frac=0.2))
    assert old.thrust_scale == 1.0 and "thrust_scale" not in old.to_kwargs()["plant_kwargs"]
    # appended to the stream: every other knob of the seed is unchanged
    assert replace(new, thrust_scale=1.0) == old
    ks = [draw(s, Ranges(thrust_scale_frac=0.2)).thrust_scale for s in range(400)]
    assert 0.8 <= min(ks) < 0.82 and 1.18 < max(ks) <= 1.2
    assert new.to_kwargs()["plant_kwargs"]["thrust_scale"] == new.thrust_scale
    assert 0.0 <= new.factors(Ranges(thrust_scale_frac=0.2))["thrust_scale"] <= 1.0
    # a result written before the knob existed reads as the nominal map
    d = old.to_dict()
    d.pop("thrust_scale")
    assert Mismatch.from_dict(d) == old
    with pytest.raises(ValueError, match="thrust_scale_frac"):
        Ranges(thrust_scale_frac=1.5)


def test_campaign_file_selects_the_thrust_map(tmp_path):
    from morpho_model.config import ConfigError
    from morpho_sim.campaign import load_campaign_config

    src = default_vehicle_path().parent.parent / "campaign" / "default.yaml"
    text = src.read_text()
    f = tmp_path / "c.yaml"
    f.write_text(text.replace("\nranges:\n", "\nranges:\n  thrust_scale_frac: 0.2\n", 1))
    assert load_campaign_config(f).ranges.thrust_scale_frac == 0.2
    f.write_text(text.replace("\nranges:\n", "\nranges:\n  thrust_scale_frac: 0.7\n", 1))
    with pytest.raises(ConfigError, match="thrust_scale_frac"):
        load_campaign_config(f)


# --- the estimator on the ROS-free closed loop ---------------------------------------------

def _drawn():
    return draw(4, Ranges(thrust_scale_frac=0.2)).thrust_scale


@pytest.mark.parametrize("k", [0.8, 1.0, 1.2, _drawn()])
def test_calibration_recovers_the_thrust_factor_within_3_percent(vehicle, k):
    r = fly(vehicle, k, seed=2)
    assert not r.crashed
    pos, vel, q = odometry_like(r, 7)
    cal = estimate_thrust_scale(r.t, pos, vel, q, r.t, commanded_thrust(vehicle, r),
                                mass_kg=vehicle.mass_kg, gravity_mps2=vehicle.gravity_mps2)
    assert abs(cal.thrust_scale - k) / k < 0.03, (k, cal)
    # the take-off and the landing are left out: every window lies in the hold
    assert all(T_UP - 0.5 <= a and b <= T_HOLD + 0.5 for a, b in cal.segments), cal.segments
    assert cal.hover_s >= 6.0
    # its own uncertainty says it meets the 3 %
    assert cal.std_error / cal.thrust_scale < 0.01


def test_a_calibrated_flight_measures_against_its_own_scale(vehicle):
    """A bag flown with thrust_scale k0 measures real / k0-modelled thrust: the new scale is k0 x that."""
    r = fly(vehicle, 0.9, seed=1)
    T = commanded_thrust(vehicle, r)
    a = estimate_thrust_scale(r.t, r.pos_ned, r.vel_ned, r.quat_xyzw, r.t, T, mass_kg=vehicle.mass_kg)
    # the same data, as if the bridge had divided by 0.95 and the stack therefore asked 0.95 x the thrust
    b = estimate_thrust_scale(r.t, r.pos_ned, r.vel_ned, r.quat_xyzw, r.t, 0.95 * T,
                              mass_kg=vehicle.mass_kg, prior_scale=0.95)
    assert b.ratio == pytest.approx(a.ratio / 0.95, rel=1e-9)
    assert b.thrust_scale == pytest.approx(a.thrust_scale, rel=1e-9)


def test_attitude_setpoint_thrust_is_eq24(vehicle):
    rng = np.random.default_rng(0)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    f = rng.normal(size=(5, 3))
    t = np.arange(5.0)
    _, T = thrust_from_attitude_setpoints(t, f, t, q, 2.0)
    from morpho_model.frames import quat_xyzw_to_R

    want = [2.0 * f[i] @ -quat_xyzw_to_R(q[i])[:, 2] for i in range(5)]
    np.testing.assert_allclose(T, want, rtol=1e-12)


def test_no_hover_is_refused_with_the_reason(vehicle):
    r = fly(vehicle, 1.0)
    T = commanded_thrust(vehicle, r)
    on_ground = r.t > T_DOWN + 0.3                       # landed: the ground carries the weight
    with pytest.raises(CalibrationError, match="no steady hover"):
        estimate_thrust_scale(r.t[on_ground], r.pos_ned[on_ground], r.vel_ned[on_ground],
                              r.quat_xyzw[on_ground], r.t, T, mass_kg=vehicle.mass_kg, ground_z_ned=0.0)
    climb = r.t < T_UP
    with pytest.raises(CalibrationError, match="no steady hover"):
        estimate_thrust_scale(r.t[climb], r.pos_ned[climb], r.vel_ned[climb], r.quat_xyzw[climb], r.t, T,
                              mass_kg=vehicle.mass_kg, ground_z_ned=0.0)
    # not armed (the bridge's status) in the hover: nothing to use either
    with pytest.raises(CalibrationError, match="no steady hover"):
        estimate_thrust_scale(r.t, r.pos_ned, r.vel_ned, r.quat_xyzw, r.t, T, mass_kg=vehicle.mass_kg,
                              armed=([0.0, T_UP + 1.0], [True, False]))
    with pytest.raises(ValueError, match="min_hover_s"):
        HoverCriteria(min_hover_s=0.1, window_s=0.5)


# --- the calibrated vehicle through the bridge and the simulated PX4 -----------------------

def fly_through_bridge(bridge_vehicle, true_k: float, hover_s: float = 10.0):
    """The bridge core (attitude mode: SET_ATTITUDE_TARGET, the thrust through
    ActuatorScaling.throttle) and the simulated PX4 v1.13 exchanging MAVLink in lockstep; the
    plant's thrust map is ``true_k`` x the model; the stack's position controller (the z
    integrator under test) holds 1 m on the true state. Returns the hover's log."""
    from pymavlink.dialects.v20 import common as mav

    from morpho_control.position import PositionController
    from morpho_mavlink_bridge.core import BridgeConfig, BridgeCore
    from morpho_sim.px4_sitl import Px4Sitl, SitlConfig

    nominal = load_vehicle()
    cfg = SitlConfig(sensor_noise=False)
    sitl = Px4Sitl(nominal, cfg, plant=Plant(nominal, rate_hz=cfg.physics_rate_hz, thrust_scale=true_k))
    core = BridgeCore(BridgeConfig(setpoint_mode="attitude"), bridge_vehicle, 0.0)
    to_px4, to_bridge = mav.MAVLink(None), mav.MAVLink(None)
    to_px4.robust_parsing = to_bridge.robust_parsing = True
    pc = PositionController(bridge_vehicle)
    target = np.array([0.0, 0.0, -1.0])
    offboard, log = [], {k: [] for k in ("t", "pos", "vel", "quat", "f", "e_int")}
    armed_at, arm_requested, k = None, False, 0

    def to_sitl(msgs):
        for m in msgs or []:
            for rm in to_px4.parse_buffer(m.pack(core.enc)) or []:
                sitl.handle(rm)

    while sitl.t < 20.0 + hover_s:
        sitl.step(1)
        t = sitl.t
        for m in sitl.drain():
            for rm in to_bridge.parse_buffer(m.pack(sitl.enc)) or []:
                core.on_mavlink(t, rm)
        s = sitl.plant.state
        if k % 8 == 0:                                   # the position loop at 125 Hz
            # on the ground before arming: hold the integrator at zero, as the node does
            if armed_at is None:
                pc.reset()
            out = pc.update(8 * sitl.dt, s.pos_ned, s.vel_ned, target, np.zeros(3), np.zeros(3), 0.0)
            to_sitl(core.on_attitude_setpoint(t, t, out.R_des, out.f_des_ned / bridge_vehicle.mass_kg))
            if armed_at is not None:
                for key, val in (("t", t - armed_at), ("pos", s.pos_ned), ("vel", s.vel_ned), ("quat", s.quat_xyzw),
                                 ("f", out.f_des_ned / bridge_vehicle.mass_kg), ("e_int", out.e_int)):
                    log[key].append(np.array(val, dtype=float))
        if k % 2 == 0:
            to_sitl(core.tick(t))
        if k % 250 == 0:
            to_sitl([core.heartbeat()])
        if not offboard and core.link.up and core.offboard.stream_duration(t) > 1.2:
            offboard.append(None)
            core.request("offboard", t, on_done=lambda res: offboard.__setitem__(0, res))
        if not arm_requested and offboard and offboard[0] is not None and offboard[0].success:
            arm_requested = True
            core.request("arm", t)
        if armed_at is None and sitl.armed:
            armed_at = t
        if armed_at is not None and t - armed_at >= 4.0 + hover_s:
            break
        k += 1
    assert armed_at is not None, core.arm_blocker()
    assert not sitl.plant.crashed, sitl.plant.crash_reason
    return {key: np.array(v) for key, v in log.items()}


def test_calibrated_vehicle_file_removes_the_steady_z_integrator_offset(vehicle, tmp_path):
    true_k = 0.85                          # motors 15 % weaker than the model: beyond the z authority
    ki = vehicle.gains.position_z.ki
    lim = vehicle.gains.integral_limit_position_m_s
    g = vehicle.gravity_mps2
    need = (1.0 / true_k - 1.0) * g        # the z trim the uncalibrated vehicle needs, m/s^2
    assert need > ki * lim                 # the premise: more than the integrator can give

    before = fly_through_bridge(vehicle, true_k)
    steady = before["t"] > 8.0
    z_int = before["e_int"][steady, 2]
    assert np.all(np.abs(z_int) >= 0.999 * lim)          # wound to its limit ...
    sag = before["pos"][steady, 2].mean() + 1.0
    # ... and the rest is a steady position error: (need - ki lim) / kp below the target
    assert sag == pytest.approx((need - ki * lim) / vehicle.gains.position_z.kp, rel=0.25)

    # calibrate on that flight (attitude mode: the thrust by eq. (24) from the attitude setpoints)
    t_T, T = thrust_from_attitude_setpoints(before["t"], before["f"], before["t"], before["quat"], vehicle.mass_kg)
    cal = estimate_thrust_scale(before["t"], before["pos"], before["vel"], before["quat"], t_T, T,
                                mass_kg=vehicle.mass_kg, gravity_mps2=g, ground_z_ned=0.0)
    assert abs(cal.thrust_scale - true_k) / true_k < 0.03
    cal.bag = "sim"
    cal.mpc_thr_hover = 0.5
    out = write_calibrated_vehicle(default_vehicle_path(), tmp_path / "cal.yaml", cal)
    calibrated = load_vehicle(out)
    assert calibrated.rotors.thrust_scale == round(cal.thrust_scale, 4)

    after = fly_through_bridge(calibrated, true_k)
    steady = after["t"] > 8.0
    trim = ki * after["e_int"][steady, 2].mean()
    # what is left is only the calibration's own error: g (k_cal / k_true - 1), at most 3 % of g
    assert trim == pytest.approx(-g * (calibrated.rotors.thrust_scale / true_k - 1.0), abs=0.02 * g)
    assert abs(trim) < 0.03 * g < need / 5
    assert abs(after["pos"][steady, 2].mean() + 1.0) < 0.01


# --- the vehicle file ---------------------------------------------------------------------

def _cal(k=0.9123, bag="x/bag"):
    from morpho_bringup.calibrate import ThrustCalibration

    return ThrustCalibration(thrust_scale=k, std_error=0.001, spread=0.002, ratio=k, prior_scale=1.0,
                             n_windows=10, hover_s=5.0, bag=bag, mpc_thr_hover=0.5)


def test_the_written_vehicle_is_the_source_plus_one_validated_line(tmp_path):
    src = default_vehicle_path()
    out = write_calibrated_vehicle(src, tmp_path / "v.yaml", _cal())
    a, b = src.read_text().splitlines(), out.read_text().splitlines()
    assert len(b) == len(a) + 1
    added = [ln for ln in b if "thrust_scale" in ln]
    assert len(added) == 1 and added[0].startswith("  thrust_scale: 0.9123")
    assert [ln for ln in b if ln not in added] == a
    assert load_vehicle(out).rotors.thrust_scale == 0.9123
    # calibrating the calibrated file replaces the line (a duplicate key would be refused)
    again = write_calibrated_vehicle(out, tmp_path / "v2.yaml", _cal(1.05))
    lines = again.read_text().splitlines()
    assert sum("thrust_scale" in ln for ln in lines) == 1 and len(lines) == len(b)
    assert load_vehicle(again).rotors.thrust_scale == 1.05


# --- the CLI on bags -------------------------------------------------------------------------

def test_cli_on_the_golden_hover_bag(tmp_path, capsys):
    """hover_a0 was flown in simulation with the model's own thrust map: k = 1, and PX4's hover
    throttle is the closed form of the linear map."""
    v = load_vehicle()
    out = tmp_path / "cal.yaml"
    assert main(["thrust", HOVER_BAG, "--json", "--out", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    assert abs(d["thrust_scale"] - 1.0) < 0.03
    assert d["thrust_source"] == "/morpho/wrench/setpoint" and d["n_windows"] >= 3
    r = v.rotors
    per_rotor = v.weight_n / (4.0 * math.cos(v.geometry.motor_tilt_rad) * d["thrust_scale"])
    assert d["mpc_thr_hover"] == pytest.approx((per_rotor - r.thrust_min_n) / (r.thrust_max_n - r.thrust_min_n),
                                               abs=1e-9)
    # the throttle the bridge reported sending in the hover agrees with the calibrated map
    assert d["recorded_throttle"] == pytest.approx(d["mpc_thr_hover"], abs=0.01)
    # the segments lie in the hover the mission flew (replay.yaml: the mission starts at 15.48 s,
    # 2 s hover; the take-off before and the descent after it are left out)
    assert all(15.0 <= a and b <= 18.6 for a, b in d["segments"])
    assert load_vehicle(out).rotors.thrust_scale == round(d["thrust_scale"], 4)


def _one_line_error(capsys, argv, match):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("morpho calibrate: error:") and match in err, err


def test_cli_errors_are_one_line_exit_2(tmp_path, capsys):
    _one_line_error(capsys, ["thrust", str(tmp_path / "nope")], "does not exist")
    _one_line_error(capsys, ["thrust", os.path.join(DATA, "shape8_a90", "bag")], "no steady hover")
    _one_line_error(capsys, ["thrust", HOVER_BAG, "--out", str(default_vehicle_path())], "write a copy")
    _one_line_error(capsys, ["thrust", HOVER_BAG, "--vehicle", str(tmp_path / "nope.yaml")], "nope.yaml")
    _one_line_error(capsys, ["thrust", HOVER_BAG, "--min-hover", "nan"], "--min-hover")
    _one_line_error(capsys, [], "morpho calibrate thrust BAG")
    empty = tmp_path / "empty_bag"
    _write_bag(empty, wrench=[(1.0, 17.0), (1.01, 17.0)])
    _one_line_error(capsys, ["thrust", str(empty)], "no /morpho/odometry")
    assert main(["thrust", "--help"]) == 0
    assert "thrust_scale" in capsys.readouterr().out


def _write_bag(path, odometry=(), wrench=(), armed=()):
    """A small rosbag2 (MCAP) with the topics the calibration reads, via rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    T = ts.types

    def header(t):
        sec = int(math.floor(t))
        return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9))),
                                        frame_id="map_ned")

    V3, Q, P = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"], T["geometry_msgs/msg/Point"]
    cov = np.zeros(36)
    items = []
    for t, p, v, q in odometry:
        msg = T["nav_msgs/msg/Odometry"](
            header=header(t), child_frame_id="base_link_frd",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=T["geometry_msgs/msg/Pose"](
                position=P(x=p[0], y=p[1], z=p[2]), orientation=Q(x=q[0], y=q[1], z=q[2], w=q[3])), covariance=cov),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=T["geometry_msgs/msg/Twist"](
                linear=V3(x=v[0], y=v[1], z=v[2]), angular=V3(x=0.0, y=0.0, z=0.0)), covariance=cov))
        items.append((t, "/morpho/odometry", "nav_msgs/msg/Odometry", msg))
    for t, thrust in wrench:
        msg = T["geometry_msgs/msg/WrenchStamped"](header=header(t), wrench=T["geometry_msgs/msg/Wrench"](
            force=V3(x=0.0, y=0.0, z=-thrust), torque=V3(x=0.0, y=0.0, z=0.0)))
        items.append((t, "/morpho/wrench/setpoint", "geometry_msgs/msg/WrenchStamped", msg))
    for t, flag in armed:
        kv = [T["diagnostic_msgs/msg/KeyValue"](key="armed", value="true" if flag else "false"),
              T["diagnostic_msgs/msg/KeyValue"](key="flying_mode", value="actuator_control")]
        st = T["diagnostic_msgs/msg/DiagnosticStatus"](level=0, name="px4_bridge", message="", hardware_id="",
                                                       values=kv)
        items.append((t, "/morpho/px4/status", "diagnostic_msgs/msg/DiagnosticArray",
                      T["diagnostic_msgs/msg/DiagnosticArray"](header=header(t), status=[st])))
    items.sort(key=lambda x: x[0])
    with Writer(path, version=8, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for t, topic, typ, msg in items:
            if topic not in conns:
                conns[topic] = w.add_connection(topic, typ, typestore=ts)
            w.write(conns[topic], int(round(t * 1e9)), ts.serialize_cdr(msg, typ))


def test_cli_recovers_a_simulated_wrong_thrust_map_from_a_bag(vehicle, tmp_path, capsys):
    """A flight with motors 13 % weaker than the model, written as the bag a bench flight gives
    (odometry, wrench setpoints, the bridge's armed status), calibrated by the command."""
    k = 0.87
    r = fly(vehicle, k, seed=5)
    pos, vel, q = odometry_like(r, 3)
    T = commanded_thrust(vehicle, r)
    bag = tmp_path / "bench_hover"
    _write_bag(bag, odometry=zip(r.t, pos, vel, q), wrench=zip(r.t, T),
               armed=[(ti, True) for ti in np.arange(0.0, T_END, 0.5)])
    out = tmp_path / "cal.yaml"
    assert main(["thrust", str(bag), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "thrust_scale" in text and "MPC_THR_HOVER" in text
    est = load_vehicle(out).rotors.thrust_scale
    assert abs(est - k) / k < 0.03, text
    assert calibrate_bag(bag, vehicle).thrust_scale == pytest.approx(est, abs=5e-5)
