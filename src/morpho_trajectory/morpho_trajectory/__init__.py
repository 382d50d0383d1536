"""Minimum-snap/jerk trajectories with a fold schedule, mission files and a narrow-gap planner for the MorphoCopter.

Pure numpy/scipy modules (no rclpy): ``mission`` (mission files), ``polynomial`` (the sparse
minimum-derivative solve), ``trajectory`` (solve_mission, sampling), ``fold`` (alpha(t)),
``flatness`` (attitude and feed-forward body rates), ``feasibility`` (vehicle limits),
``world`` and ``clearance`` (obstacles, the real footprint), ``planner`` (narrow-gap
planning), ``safety`` (the pre-flight clearance check), ``takeoff`` (the take-off segment),
``plots`` and ``cli`` (``morpho traj`` / ``morpho plan``). The one ROS module is
``trajectory_generator_node``. See docs/trajectory.md.
"""
