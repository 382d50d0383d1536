"""Read a flight bag (rosbag2, MCAP or sqlite3) into numpy arrays. Pure: rosbags, no rclpy.

Works on any bag with the stack's standard topics, simulated or recorded with
``ros2 bag record`` on a real Jazzy system. Times are the messages' header stamps where
the message has one (the bag's receive time otherwise), in seconds.
"""
from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore
from scipy.spatial.transform import Rotation

from morpho_msgs_py.diagnostics import level_name


def _stamp(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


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
_STAMP = struct.Struct("<iI")


def load_flight(path: str | Path) -> FlightData:
    """Deserialize the standard topics of a bag; raises FileNotFoundError/ValueError clearly."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"bag {path} does not exist")
    typestore = get_typestore(Stores.ROS2_JAZZY)
    topics: dict = {}
    odo = {"t": [], "pos": [], "vel": [], "quat": []}
    traj = {"t": [], "pos": [], "vel": [], "acc": [], "yaw": []}
    fs = {"t": [], "alpha": []}
    fsp = {"t": [], "alpha": []}
    status = []
    try:
        reader = AnyReader([path], default_typestore=typestore)
        reader.open()
    except Exception as exc:  # rosbags raises its own error types for broken bags
        raise ValueError(f"{path}: not a readable rosbag2 ({exc})") from None
    try:
        for c in reader.connections:
            topics.setdefault(c.topic, {"type": c.msgtype, "count": 0, "bag_t": [], "stamp_t": []})
        t_min, t_max = None, None
        for conn, bag_t_ns, raw in reader.messages():
            info = topics[conn.topic]
            info["count"] += 1
            bag_t = bag_t_ns * 1e-9
            info["bag_t"].append(bag_t)
            if conn.msgtype in _STAMPED and len(raw) >= 12 and raw[1] == 1:
                # std_msgs/Header first: stamp (int32 sec, uint32 nanosec) right after the
                # 4-byte CDR little-endian encapsulation header, no deserialisation needed
                sec, nsec = _STAMP.unpack_from(raw, 4)
                info["stamp_t"].append(sec + nsec * 1e-9)
            t_min = bag_t if t_min is None else min(t_min, bag_t)
            t_max = bag_t if t_max is None else max(t_max, bag_t)
            if conn.topic not in ("/morpho/odometry", "/morpho/trajectory/setpoint", "/morpho/fold/state",
                                  "/morpho/fold/setpoint") and not conn.msgtype.endswith("DiagnosticArray"):
                continue
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == "/morpho/odometry":
                p, q, v = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist.linear
                quat = np.array([q.x, q.y, q.z, q.w])
                R = Rotation.from_quat(quat).as_matrix()
                odo["t"].append(_stamp(msg))
                odo["pos"].append([p.x, p.y, p.z])
                odo["vel"].append(R @ np.array([v.x, v.y, v.z]))
                odo["quat"].append(quat)
            elif conn.topic == "/morpho/trajectory/setpoint" and msg.points and msg.points[0].transforms:
                pt = msg.points[0]
                tr = pt.transforms[0]
                q = tr.rotation
                traj["t"].append(_stamp(msg))
                traj["pos"].append([tr.translation.x, tr.translation.y, tr.translation.z])
                traj["vel"].append([pt.velocities[0].linear.x, pt.velocities[0].linear.y,
                                    pt.velocities[0].linear.z] if pt.velocities else [0, 0, 0])
                traj["acc"].append([pt.accelerations[0].linear.x, pt.accelerations[0].linear.y,
                                    pt.accelerations[0].linear.z] if pt.accelerations else [0, 0, 0])
                traj["yaw"].append(Rotation.from_quat([q.x, q.y, q.z, q.w]).as_euler("ZYX")[0])
            elif conn.topic in ("/morpho/fold/state", "/morpho/fold/setpoint"):
                d = fs if conn.topic == "/morpho/fold/state" else fsp
                if "fold_joint" in msg.name:
                    i = list(msg.name).index("fold_joint")
                    if i < len(msg.position):
                        d["t"].append(_stamp(msg))
                        d["alpha"].append(msg.position[i])
            else:
                for st in msg.status:
                    values = {kv.key: kv.value for kv in st.values}
                    values["_name"], values["_message"] = st.name, st.message
                    values["_level"] = level_name(st.level)
                    status.append((_stamp(msg), conn.topic, values))
    finally:
        reader.close()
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
    fold_state = Series(arr(fs, "t", (-1,)), {"alpha_rad": arr(fs, "alpha", (-1,))})
    fold_setpoint = Series(arr(fsp, "t", (-1,)), {"alpha_rad": arr(fsp, "alpha", (-1,))})
    duration = 0.0 if t_min is None else t_max - t_min
    return FlightData(path, topics, odometry, trajectory, fold_state, fold_setpoint, status, duration)
