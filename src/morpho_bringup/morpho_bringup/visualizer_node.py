"""ROS 2 node `visualizer`: the folding vehicle, the world, the planned path and the flown trail
as visualization_msgs/MarkerArray in the fixed frame ``map`` (ENU), for RViz2 and Foxglove.

Thin shell over :mod:`morpho_bringup.scene` (what is drawn) and :mod:`morpho_msgs_py.viz`
(the markers, ENU/FLU). It never sits in the control path and is built not to load it:

* no callback per sample: the subscriptions (``/morpho/odometry``, ``/morpho/fold/state``,
  and with ``show_setpoint`` ``/morpho/trajectory/setpoint``) belong to a helper node
  ``visualizer_inputs`` that no executor spins; they keep the newest sample only (keep last
  1, best effort, so they match any publisher) and the timer takes it, as rclpy's own
  ``wait_for_message`` takes from its subscription. Measured against raw subscriptions with
  a callback each: 3.1 % against 5.0 % of a core at 130 + 50 + 50 samples/s;
* ``/morpho/viz/vehicle`` comes from a ``rate_hz`` timer (10 Hz default) that updates
  prebuilt markers in place (poses and a label; the point lists only when alpha moved);
* ``/morpho/viz/world`` and ``/morpho/viz/path`` (from ``world_file`` / ``mission_file``, the
  files the trajectory generator flies) are published once, latched (transient local), when
  the clock runs; ``/morpho/viz/trail`` at ``trail_rate_hz``;
* where tf2_msgs is installed (a ROS 2 install), ``base_link -> upper_arm/lower_arm/fc`` at
  the current alpha on ``/tf`` with each vehicle update and the fixed frames on
  ``/tf_static`` (latched), the robot_state_publisher part; the estimator broadcasts
  ``map -> base_link``. Without tf2_msgs (the PyPI wheels) the recorder writes both into the bags.
* its status (STALE until odometry arrives, WARN when odometry stopped, else OK;
  :func:`morpho_bringup.scene.visualizer_status`) goes to ``/diagnostics`` at 2 Hz.

A bad file or parameter stops the node with exit code 2 naming it, like every node.
"""
from __future__ import annotations

import sys

import rclpy
from nav_msgs.msg import Odometry
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory
from visualization_msgs.msg import MarkerArray

from morpho_model.config import ConfigError
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import convert, viz
from morpho_msgs_py.node_params import ParameterError, clock_ready, declare_specs, run_node
from morpho_msgs_py.qos import NEWEST, TF, TF_STATIC, qos_for
from morpho_msgs_py.status_pub import StatusPublisher

try:
    from tf2_msgs.msg import TFMessage
except ImportError:     # no tf2_msgs wheel on PyPI: no live /tf there (bags get theirs from the recorder)
    TFMessage = None

from .scene import VISUALIZER_SPECS, ShapeCache, Trail, load_path, visualizer_status, world_boxes

VEHICLE, WORLD, PATH, TRAIL = "/morpho/viz/vehicle", "/morpho/viz/world", "/morpho/viz/path", "/morpho/viz/trail"

def newest(sub):
    """The newest message waiting on ``sub`` (a subscription no executor takes from), or None."""
    msg = None
    with sub.handle:
        while True:
            got = sub.handle.take_message(sub.msg_type, sub.raw)
            if got is None:
                return msg
            msg = got[0]


def _unused(_msg) -> None:
    """The subscriptions' callback: never called (no executor spins their node)."""


class VisualizerNode(Node):
    def __init__(self, **node_options):
        super().__init__("visualizer", **node_options)
        v = declare_specs(self, VISUALIZER_SPECS)
        try:
            self.vehicle = load_vehicle(v["vehicle_file"] or None)
        except ConfigError as exc:
            raise ParameterError(self.get_name(), "vehicle_file", v["vehicle_file"], str(exc)) from None
        self.world = None
        if v["world_file"]:
            from morpho_trajectory.world import load_world

            try:
                self.world = load_world(v["world_file"])
            except (ConfigError, ValueError, OSError) as exc:
                raise ParameterError(self.get_name(), "world_file", v["world_file"], str(exc)) from None
        try:
            self.path = load_path(self.vehicle, v["mission_file"], self.world, v["margin_m"],
                                  v["path_footprint_spacing_m"])
        except (ConfigError, ValueError, OSError) as exc:
            name = "mission_file" if v["mission_file"] else "world_file"
            raise ParameterError(self.get_name(), name, v[name], str(exc)) from None

        self.shapes = ShapeCache(self.vehicle)
        self.markers = viz.VehicleMarkers()
        self.trail = Trail(v["trail_step_m"], v["trail_max_points"])
        self.trail_markers = viz.TrailMarker()
        self.alpha = self.vehicle.fold.alpha_min_rad
        self.setpoint_ned = None
        self.latched_sent = False
        self.counts = {"rejected": 0}

        self.pubs = {name: self.create_publisher(MarkerArray, name, qos_for(name))
                     for name in (VEHICLE, WORLD, PATH, TRAIL)}
        # same context, same command-line remappings; no parameter services, no rosout
        self.inputs = rclpy.create_node(f"{self.get_name()}_inputs", context=self.context,
                                        start_parameter_services=False, enable_rosout=False)
        self.odom_sub = self.inputs.create_subscription(Odometry, "/morpho/odometry", _unused, NEWEST)
        self.fold_sub = self.inputs.create_subscription(JointState, "/morpho/fold/state", _unused, NEWEST)
        self.setpoint_sub = None
        if v["show_setpoint"]:
            self.setpoint_sub = self.inputs.create_subscription(MultiDOFJointTrajectory, "/morpho/trajectory/setpoint",
                                                                _unused, NEWEST)
        self.create_timer(1.0 / v["rate_hz"], self.on_timer)
        self.create_timer(1.0 / v["trail_rate_hz"], self.on_trail_timer)
        self.status_pub = StatusPublisher(self)
        self.odometry_stale_s = v["odometry_stale_s"]
        self.create_timer(0.5, self.on_status)
        self.last_odom_t = None
        self.tf_pub = None
        if TFMessage is not None:
            from morpho_model.parts import rotor_mounts_frd

            self.tf_pub = self.create_publisher(TFMessage, "/tf", TF)
            self.tf_static_pub = self.create_publisher(TFMessage, "/tf_static", TF_STATIC)
            self.tf_static_pub.publish(TFMessage(transforms=[
                viz.transform_stamped(0.0, tf) for tf in viz.static_transforms(rotor_mounts_frd(self.vehicle))]))
        what = [f"world {v['world_file']}" if self.world else "no world",
                f"path of {len(self.path.pos_ned)} points" if self.path else "no path"]
        self.get_logger().info(f"markers on /morpho/viz/* in frame map (ENU) at {v['rate_hz']:g} Hz; "
                               + ", ".join(what))

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _take(self, sub, read):
        """``read`` of the newest message on ``sub``; None if there is none or it is unusable."""
        msg = newest(sub)
        if msg is None:
            return None
        try:
            return read(msg)
        except convert.NonFiniteMessage as exc:
            self.counts["rejected"] += 1
            self.get_logger().warn(f"not drawn: {exc}", throttle_duration_sec=2.0)
            return None

    def publish_latched(self, t: float) -> None:
        if self.world is not None:
            w = self.world
            self.pubs[WORLD].publish(viz.world_markers(world_boxes(w), w.bounds_min_ned, w.bounds_max_ned,
                                                       w.start_ned, w.goal_ned, t))
        if self.path is not None:
            self.pubs[PATH].publish(viz.path_markers(self.path.pos_ned, self.path.waypoints_ned,
                                                     self.path.footprints, t))
        self.latched_sent = True

    def on_timer(self) -> None:
        if not clock_ready(self):          # use_sim_time before the first /clock
            return
        if not self.latched_sent:
            self.publish_latched(self.now_s())
        alpha = self._take(self.fold_sub, lambda m: convert.fold_from_msg(m)[1])
        if alpha is not None:
            self.alpha = alpha
        if self.setpoint_sub is not None:
            sp = self._take(self.setpoint_sub, convert.trajectory_setpoint_from_msg)
            if sp is not None:
                self.setpoint_ned = sp.pos_ned
        odom = self._take(self.odom_sub, convert.odometry_from_msg)
        if odom is None:            # nothing new: the viewers keep the last picture
            return
        self.trail.add(odom.pos_ned)
        self.last_odom_t = self.now_s()      # when it came (its stamp may be on another clock)
        shape = self.shapes.at(self.alpha)
        self.pubs[VEHICLE].publish(self.markers.update(odom.t, odom.pos_ned, odom.quat_xyzw, shape,
                                                       self.setpoint_ned))
        if self.tf_pub is not None:
            self.tf_pub.publish(TFMessage(transforms=[viz.transform_stamped(odom.t, tf)
                                                      for tf in viz.part_transforms(shape)]))

    def on_status(self) -> None:
        if not clock_ready(self):
            return
        t = self.now_s()
        values = {"alpha_rad": f"{self.alpha:.3f}", "rejected": self.counts["rejected"],
                  "trail_points": len(self.trail.points), "latched_sent": str(self.latched_sent).lower(),
                  "odometry_age_s": "" if self.last_odom_t is None else f"{t - self.last_odom_t:.3f}"}
        level, message = visualizer_status(t, self.last_odom_t, self.odometry_stale_s)
        self.status_pub.publish(t, level, message, values)

    def on_trail_timer(self) -> None:
        if not (self.trail.changed and len(self.trail.points) >= 2 and clock_ready(self)):
            return
        self.trail.changed = False
        self.pubs[TRAIL].publish(self.trail_markers.update(self.now_s(), self.trail.array()))

    def on_shutdown(self) -> None:
        self.inputs.destroy_node()


def main(args=None) -> int:
    return run_node(VisualizerNode, args)


if __name__ == "__main__":
    sys.exit(main())
