"""The control nodes' parameters and loops, defined once (no rclpy).

Each node declares exactly these specs (``morpho_msgs_py.node_params.declare_specs``), and
the node, the ROS-free closed loop and the rosbag replay harness build their loop with the
same builder from the same values: no mirrored defaults anywhere.
"""
from __future__ import annotations

import numpy as np

from morpho_msgs_py.frames import CONVENTIONS
from morpho_msgs_py.param_spec import ParameterError, ParamSpec

from .attitude import CONTROLLERS, AttitudeController, AttitudeGains
from .estimator import EstimatorParams
from .loops import AttitudeLoop, PositionLoop
from .position import PositionController, PositionGains, position_gains_unstable

VEHICLE_FILE = ParamSpec("vehicle_file", "", "vehicle YAML ('' = the shipped MorphoCopter 4-2)")


def position_specs(vehicle) -> tuple[ParamSpec, ...]:
    """position_controller (after ``vehicle_file``); gain defaults from the vehicle file."""
    g = vehicle.gains
    return (
        ParamSpec("rate_hz", 120.0, "nominal odometry rate: the controller runs on every odometry sample; its "
                  "integration step is the sample interval, at most 2 / rate_hz [Hz]", 10.0, 1000.0),
        ParamSpec("odometry_timeout_s", 0.1, "odometry older than this stops the output [s]", 0.005, 5.0),
        ParamSpec("setpoint_timeout_s", 0.2, "trajectory setpoint older than this: hold position [s]", 0.005, 5.0),
        ParamSpec("max_speed_xy_mps", 1.25 * vehicle.limits.max_speed_mps, "horizontal speed limit of the "
                  "position feedback (MPC_XY_VEL_MAX) [m/s]", 0.1, 20.0),
        ParamSpec("max_speed_z_mps", 1.25 * vehicle.limits.max_speed_mps, "vertical speed limit of the position "
                  "feedback (MPC_Z_VEL_MAX) [m/s]", 0.1, 20.0),
        ParamSpec("max_accel_xy_mps2", 5.0, "horizontal acceleration limit (MPC_ACC_HOR_MAX) [m/s^2]", 0.1, 30.0),
    ) + tuple(
        ParamSpec(f"gains.{axis}.{name}", float(default), f"position gain {name} for {axis} (eq. 11)", 0.0, 100.0,
                  tunable=True)
        for axis, pid in (("xy", g.position_xy), ("z", g.position_z))
        for name, default in (("kp", pid.kp), ("ki", pid.ki), ("kv", pid.kd)))


def position_gains(vehicle, values: dict) -> PositionGains:
    v = values
    return PositionGains(kp=np.array([v["gains.xy.kp"]] * 2 + [v["gains.z.kp"]]),
                         kv=np.array([v["gains.xy.kv"]] * 2 + [v["gains.z.kv"]]),
                         ki=np.array([v["gains.xy.ki"]] * 2 + [v["gains.z.ki"]]),
                         integral_limit_m_s=vehicle.gains.integral_limit_position_m_s)


def check_position_gains(values: dict, changed: dict | None = None, node: str = "position_controller") -> None:
    """Raise :class:`ParameterError` when the position gains in ``values`` updated by
    ``changed`` ({name: value}, e.g. one ``set_parameters`` call) are unstable on an axis
    (:func:`morpho_control.position.position_gains_unstable`, the vehicle loader's rule).
    The error names the changed gain of that axis (or its ki when none changed)."""
    v = dict(values)
    v.update(changed or {})
    for axis in ("xy", "z"):
        names = [f"gains.{axis}.{n}" for n in ("kp", "kv", "ki")]
        why = position_gains_unstable(*(float(v[n]) for n in names))
        if why is not None:
            name = next((n for n in names if changed and n in changed), names[2])
            raise ParameterError(node, name, v[name], f"with the other gains of '{axis}': {why}")


def build_position_loop(vehicle, values: dict) -> PositionLoop:
    check_position_gains(values)
    ctrl = PositionController(vehicle, position_gains(vehicle, values), max_speed_xy_mps=values["max_speed_xy_mps"],
                              max_speed_z_mps=values["max_speed_z_mps"], max_accel_xy_mps2=values["max_accel_xy_mps2"])
    return PositionLoop(ctrl, values["rate_hz"],
                        values["odometry_timeout_s"], values["setpoint_timeout_s"])


def attitude_specs(vehicle) -> tuple[ParamSpec, ...]:
    """attitude_controller (after ``vehicle_file``); gain defaults from the vehicle file."""
    g = vehicle.gains
    return (
        ParamSpec("controller", "adaptive", "attitude law: adaptive | fixed | allocation", choices=CONTROLLERS),
        ParamSpec("rate_hz", 250.0, "nominal IMU rate: the controller runs on every IMU sample; its integration "
                  "step is the sample interval, at most 2 / rate_hz [Hz]", 50.0, 2000.0),
        ParamSpec("setpoint_timeout_s", 0.1, "attitude setpoint older than this: safe output [s]", 0.005, 5.0),
        ParamSpec("imu_timeout_s", 0.05, "IMU older than this: no output [s]", 0.002, 5.0),
        ParamSpec("failsafe_thrust_fraction", 0.9, "safe output thrust without accelerometer data, fraction of "
                  "the weight", 0.0, 1.0),
        ParamSpec("failsafe_descent_mps", 0.5, "safe output: descent speed held from the IMU [m/s]", 0.1, 3.0),
        ParamSpec("failsafe_idle_after_s", 10.0, "safe output without accelerometer data: idle thrust after this "
                  "long [s] (with it, the touchdown detector decides)", 1.0, 120.0),
    ) + tuple(
        ParamSpec(f"gains.{axis}.{name}", float(default), f"attitude gain {name} for {axis} at alpha = 0 (eq. 23)",
                  0.0, 100.0, tunable=True)
        for axis, pid in (("roll_pitch", g.attitude_roll_pitch), ("yaw", g.attitude_yaw))
        for name, default in (("kp", pid.kp), ("ki", pid.ki), ("kd", pid.kd)))


def attitude_gains(vehicle, values: dict) -> AttitudeGains:
    v, rp, y = values, "gains.roll_pitch.", "gains.yaw."
    return AttitudeGains(kp=np.array([v[rp + "kp"]] * 2 + [v[y + "kp"]]),
                         ki=np.array([v[rp + "ki"]] * 2 + [v[y + "ki"]]),
                         kd=np.array([v[rp + "kd"]] * 2 + [v[y + "kd"]]),
                         integral_limit_rad_s=vehicle.gains.integral_limit_attitude_rad_s)


def build_attitude_loop(vehicle, values: dict) -> AttitudeLoop:
    from morpho_model.geometry import effectiveness_matrix

    ctrl = AttitudeController(vehicle, values["controller"], attitude_gains(vehicle, values))
    return AttitudeLoop(ctrl, values["rate_hz"], effectiveness_matrix(0.0, vehicle), values["setpoint_timeout_s"],
                        values["imu_timeout_s"], values["failsafe_thrust_fraction"], values["failsafe_descent_mps"],
                        failsafe_idle_after_s=values["failsafe_idle_after_s"])


_E = EstimatorParams()

#: state_estimator
ESTIMATOR_SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("mocap_convention", "enu", "world/body convention of the mocap pose: enu (z up, FLU body), ned, or "
              "yup (x north, y up, z east)", choices=CONVENTIONS),
    ParamSpec("mocap_topic", "/mocap/pose", "topic of the mocap rigid body (vrpn_mocap: "
              "/vrpn_mocap/<tracker>/pose; mocap4r2: /rigid_bodies)"),
    ParamSpec("mocap_message", "pose_stamped", "message on mocap_topic: pose_stamped (geometry_msgs/PoseStamped: "
              "vrpn_mocap, NatNet drivers, the simulator) or mocap4r2_rigid_bodies (mocap4r2_msgs/RigidBodies, "
              "needs mocap4r2_msgs installed; the body named mocap_rigid_body)",
              choices=("pose_stamped", "mocap4r2_rigid_bodies")),
    ParamSpec("mocap_rigid_body", "1", "with mocap_message mocap4r2_rigid_bodies: the rigid_body_name to follow "
              "(mocap4r2's OptiTrack driver names a body by its Motive streaming ID)"),
    ParamSpec("marker_on_lower_arm", True, "the rigid body is defined on the lower arm (yawed +alpha/2 from the "
              "body frame)"),
    ParamSpec("pos_noise_m", _E.pos_noise_m, "mocap position noise, 1 sigma [m]", 1e-5, 0.5),
    ParamSpec("accel_noise_mps2", _E.accel_noise_mps2, "process noise: white acceleration [m/s^2]", 0.01, 100.0),
    ParamSpec("gate_sigma", _E.gate_sigma, "outlier gate in innovation standard deviations", 1.0, 100.0),
    ParamSpec("jump_m", _E.jump_m, "never reject a sample closer than this to the prediction [m]", 0.001, 10.0),
    ParamSpec("reinit_after", _E.reinit_after, "consecutive outliers before re-initialising", 1, 1000),
    ParamSpec("freeze_samples", _E.freeze_samples, "identical poses in a row that mean a frozen tracker", 2, 10000),
    ParamSpec("predict_s", _E.predict_s, "sample age beyond which odometry is a prediction [s]", 0.001, 1.0),
    ParamSpec("stale_s", _E.stale_s, "sample age beyond which odometry stops [s]", 0.002, 10.0),
    ParamSpec("watchdog_rate_hz", 50.0, "rate of dropout prediction and staleness checks [Hz]", 5.0, 1000.0),
    ParamSpec("mocap_upper_arm_topic", "", "topic of a second rigid body on the upper arm, defined aligned with "
              "the body at alpha = 0 like the main one: alpha measured from the two arms' relative yaw, "
              "published on /morpho/fold/measured ('' = off; same message type, convention and QoS as "
              "mocap_topic)"),
    ParamSpec("mocap_upper_arm_rigid_body", "2", "with mocap_message mocap4r2_rigid_bodies: the rigid_body_name "
              "of the upper-arm body"),
    ParamSpec("publish_tf", True, "broadcast map -> base_link (ENU / FLU) on /tf with every odometry sample, "
              "where tf2_msgs is installed (a ROS 2 install; the PyPI wheels have none, and the recorder "
              "writes /tf into the bags instead)"),
)


def estimator_params(values: dict) -> EstimatorParams:
    return EstimatorParams(**{k: values[k] for k in ("pos_noise_m", "accel_noise_mps2", "gate_sigma", "jump_m",
                                                     "reinit_after", "freeze_samples", "predict_s", "stale_s")})


def readme_tables(vehicle) -> str:
    """The three nodes' parameter tables of morpho_control/README.md (``python -m
    morpho_control.params`` prints them; test_params_readme.py compares)."""
    from morpho_msgs_py.param_spec import markdown_table

    return ("`state_estimator`:\n\n" + markdown_table(ESTIMATOR_SPECS)
            + "\n`position_controller`:\n\n" + markdown_table(position_specs(vehicle))
            + "\n`attitude_controller`:\n\n" + markdown_table(attitude_specs(vehicle)))


if __name__ == "__main__":
    from morpho_model.vehicle import load_vehicle

    print(readme_tables(load_vehicle()), end="")

