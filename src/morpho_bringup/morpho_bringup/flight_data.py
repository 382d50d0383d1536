"""Read a flight bag (rosbag2, MCAP or sqlite3) into numpy arrays. Pure: rosbags (through
:mod:`morpho_bringup.bags`) and :mod:`morpho_msgs_py.convert`, no rclpy.

Works on any bag with the stack's standard topics, simulated or recorded with
``ros2 bag record`` on a real Jazzy system. Times are the messages' header stamps where
the message has one (the bag's receive time otherwise), in seconds.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from morpho_msgs_py import convert
from morpho_msgs_py.diagnostics import level_name

from .bags import bag_messages, cdr_header_stamp, decode, open_bag


@dataclass
class Series:
    t: np.ndarray
    values: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.t)


@dataclass
class FlightData:
    path: Path
    topics: dict          # topic -> {"type", "count", "bag_t" (receive times, s)}
    odometry: Series
    trajectory: Series
    fold_state: Series
    fold_setpoint: Series
    status: list          # (t, topic, {key: value}) of every DiagnosticArray
    duration_s: float

    def receive_times(self, topic: str) -> np.ndarray:
        return self.topics.get(topic, {}).get("bag_t", np.zeros(0))

    def sample_times(self, topic: str) -> np.ndarray:
        """Header stamps of a stamped topic (the samples' own times), else its receive times.
        The recorder's receive times follow its clock, which in simulation moves in /clock
        steps (20 ms): rates and gaps are measured on the stamps."""
        info = self.topics.get(topic, {})
        st = info.get("stamp_t")
        return st if st is not None and len(st) == info.get("count", -1) and len(st) else self.receive_times(topic)


#: message types whose first field is a std_msgs/Header
_STAMPED = frozenset(f"{t}" for t in (
    "geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry", "sensor_msgs/msg/Imu", "sensor_msgs/msg/JointState",
    "trajectory_msgs/msg/MultiDOFJointTrajectory", "geometry_msgs/msg/WrenchStamped",
    "diagnostic_msgs/msg/DiagnosticArray", "sensor_msgs/msg/BatteryState"))
_ODOM, _TRAJ_SP, _FOLD_STATE, _FOLD_SP = ("/morpho/odometry", "/morpho/trajectory/setpoint", "/morpho/fold/state",
                                          "/morpho/fold/setpoint")


def load_flight(path: str | Path) -> FlightData:
    """Deserialize the standard topics of a bag; raises FileNotFoundError/ValueError clearly.
    Messages with NaN/inf in a used field are left out (:mod:`morpho_msgs_py.convert` rejects
    them, as the nodes do) and counted per topic (``topics[t]["rejected"]``)."""
    path = Path(path)
    topics: dict = {}
    odo = {"t": [], "pos": [], "vel": [], "quat": []}
    traj = {"t": [], "pos": [], "vel": [], "acc": [], "yaw": []}
    folds = {_FOLD_STATE: {"t": [], "alpha": []}, _FOLD_SP: {"t": [], "alpha": []}}
    status = []
    t_min, t_max = None, None
    with open_bag(path) as reader:
        for c in reader.connections:
            topics.setdefault(c.topic, {"type": c.msgtype, "count": 0, "bag_t": [], "stamp_t": [], "rejected": 0,
                                        "injected": 0})
        for conn, bag_t_ns, raw in bag_messages(reader, path):
            info = topics[conn.topic]
            info["count"] += 1
            bag_t = bag_t_ns * 1e-9
            info["bag_t"].append(bag_t)
            if conn.msgtype in _STAMPED and (st := cdr_header_stamp(raw)) is not None:
                info["stamp_t"].append(st)
            t_min = bag_t if t_min is None else min(t_min, bag_t)
            t_max = bag_t if t_max is None else max(t_max, bag_t)
            if conn.topic not in (_ODOM, _TRAJ_SP, _FOLD_STATE, _FOLD_SP) and not conn.msgtype.endswith("DiagnosticArray"):
                continue
            msg = decode(reader, path, conn, raw, bag_t_ns)
            if msg.header.frame_id == convert.INJECTED_FRAME_ID:     # the fuzz flight's, not the stack's
                info["injected"] += 1
                continue
            try:
                if conn.topic == _ODOM:
                    o = convert.odometry_from_msg(msg)
                    odo["t"].append(o.t)
                    odo["pos"].append(o.pos_ned)
                    odo["vel"].append(o.vel_ned)
                    odo["quat"].append(o.quat_xyzw)
                elif conn.topic == _TRAJ_SP:
                    sp = convert.trajectory_setpoint_from_msg(msg)
                    traj["t"].append(sp.t)
                    traj["pos"].append(sp.pos_ned)
                    traj["vel"].append(sp.vel_ned)
                    traj["acc"].append(sp.acc_ned)
                    traj["yaw"].append(sp.yaw_rad)
                elif conn.topic in folds:
                    t, alpha, _ = convert.fold_from_msg(msg)
                    folds[conn.topic]["t"].append(t)
                    folds[conn.topic]["alpha"].append(alpha)
                else:
                    t = convert.stamp_to_sec(msg.header.stamp)
                    for st in msg.status:
                        values = {kv.key: kv.value for kv in st.values}
                        values["_name"], values["_message"] = st.name, st.message
                        values["_level"] = level_name(st.level)
                        status.append((t, conn.topic, values))
            except convert.NonFiniteMessage:
                info["rejected"] += 1
    for info in topics.values():
        info["bag_t"] = np.asarray(info["bag_t"])
        info["stamp_t"] = np.asarray(info["stamp_t"])

    def arr(d, k, shape):
        return np.asarray(d[k], dtype=float).reshape(shape)

    n = len(odo["t"])
    odometry = Series(arr(odo, "t", (-1,)), {"pos_ned": arr(odo, "pos", (n, 3)), "vel_ned": arr(odo, "vel", (n, 3)),
                                               "quat_xyzw": arr(odo, "quat", (n, 4))})
    m = len(traj["t"])
    trajectory = Series(arr(traj, "t", (-1,)), {"pos_ned": arr(traj, "pos", (m, 3)), "vel_ned": arr(traj, "vel", (m, 3)),
                                                 "acc_ned": arr(traj, "acc", (m, 3)), "yaw_rad": arr(traj, "yaw", (-1,))})
    fold_state, fold_setpoint = (Series(arr(folds[k], "t", (-1,)), {"alpha_rad": arr(folds[k], "alpha", (-1,))})
                                 for k in (_FOLD_STATE, _FOLD_SP))
    duration = 0.0 if t_min is None else t_max - t_min
    return FlightData(path, topics, odometry, trajectory, fold_state, fold_setpoint, status, duration)
