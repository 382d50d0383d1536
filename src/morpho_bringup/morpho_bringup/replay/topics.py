"""The topics the replayed nodes read and write, and the fields compared as rotations or angles."""
from __future__ import annotations



NODES = ("position_controller", "attitude_controller", "state_estimator", "trajectory_generator")
MODULES = {
    "position_controller": "morpho_control.position_controller_node",
    "attitude_controller": "morpho_control.attitude_controller_node",
    "state_estimator": "morpho_control.state_estimator_node",
    "trajectory_generator": "morpho_trajectory.trajectory_generator_node",
}
ODOM, TRAJ_SP, ATT_SP, WRENCH = ("/morpho/odometry", "/morpho/trajectory/setpoint",
                                 "/morpho/attitude/setpoint", "/morpho/wrench/setpoint")
IMU, FOLD_STATE, FOLD_SP, PX4_STATUS = ("/morpho/imu", "/morpho/fold/state", "/morpho/fold/setpoint",
                                        "/morpho/px4/status")
MOCAP, TRAJ_STATUS = "/mocap/pose", "/morpho/trajectory/status"

#: Which recorded topics each node reads and writes.
NODE_TOPICS = {
    "position_controller": ((ODOM, TRAJ_SP, PX4_STATUS), (ATT_SP,)),
    "attitude_controller": ((IMU, ATT_SP, FOLD_STATE, PX4_STATUS), (WRENCH,)),
    "state_estimator": ((MOCAP, FOLD_STATE), (ODOM,)),
    "trajectory_generator": ((ODOM, PX4_STATUS), (TRAJ_SP, FOLD_SP)),
}

#: Fields compared as rotations (angle of the relative rotation) or as angles (wrapped).
ROTATION_FIELDS = ("R_des", "attitude")
ANGLE_FIELDS = ("yaw_rad",)
AXES = ("x", "y", "z")
