"""The viewer's edge (morpho_msgs_py.viz) and the visualizer's core (morpho_bringup.scene), without
ROS processes: frames, marker contents, caching, the planned path and the trail."""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from morpho_bringup import scene
from morpho_model.footprint import width_m
from morpho_model.parts import rotor_mounts_frd, vehicle_shape
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py import frames, viz

V = load_vehicle()


def R_of(q) -> np.ndarray:
    return Rotation.from_quat(q).as_matrix()


def test_static_transforms_resolve_the_stack_frames():
    st = {(t.parent, t.child): t for t in viz.static_transforms(rotor_mounts_frd(V))}
    # map_ned in map: north (x_ned) is map's y, down is -z
    R = R_of(st[("map", "map_ned")].rotation)
    assert R @ [1, 0, 0] == pytest.approx([0, 1, 0]) and R @ [0, 1, 0] == pytest.approx([1, 0, 0])
    for key in (("base_link", "base_link_frd"), ("fc", "imu_frd")):
        assert R_of(st[key].rotation) == pytest.approx(np.diag([1.0, -1.0, -1.0]))
    # rotor 0 at +l on the upper arm, its axis (z, FLU) up and tilted toward the joint by delta
    r0 = st[("upper_arm", "rotor_0")]
    assert r0.translation == pytest.approx((V.geometry.arm_length_m, 0.0, 0.0))
    z = R_of(r0.rotation)[:, 2]
    d = V.geometry.motor_tilt_rad
    assert z == pytest.approx([-math.sin(d), 0.0, math.cos(d)])


def test_body_transform_is_the_odometry_in_enu_flu():
    rng = np.random.default_rng(4)
    for _ in range(5):
        q = Rotation.random(random_state=rng).as_quat()
        p = rng.normal(size=3)
        tf = viz.body_transform(p, q)
        assert (tf.parent, tf.child) == ("map", "base_link")
        assert tf.translation == pytest.approx([p[1], p[0], -p[2]])
        R_enu_flu = frames.NED_FROM_ENU @ R_of(q) @ frames.FRD_FROM_FLU
        assert R_of(tf.rotation) == pytest.approx(R_enu_flu)
    # facing east in NED (yaw 90 deg) = facing +x in ENU (yaw 0)
    tf = viz.body_transform([0, 0, 0], frames.quat_from_yaw(math.pi / 2))
    assert R_of(tf.rotation) == pytest.approx(np.eye(3), abs=1e-12)


def test_transform_stamped():
    msg = viz.transform_stamped(12.25, viz.Tf("map", "base_link", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0)))
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 250_000_000)
    assert msg.header.frame_id == "map" and msg.child_frame_id == "base_link"
    assert msg.transform.translation.z == 3.0 and msg.transform.rotation.w == 1.0


def test_vehicle_markers_reuse_points_until_alpha_changes():
    cache = scene.ShapeCache(V)
    vm = viz.VehicleMarkers()
    s0 = cache.at(0.0)
    arr = vm.update(1.0, np.zeros(3), np.array([0, 0, 0, 1.0]), s0)
    pts = arr.markers[6].points                                    # the footprint
    assert arr.markers[6].ns == "footprint"
    ys = [p.y for p in pts]
    assert max(ys) - min(ys) == pytest.approx(width_m(0.0, V))
    assert cache.at(0.0005) is s0                                   # within eps: same shape, same points
    arr = vm.update(1.1, np.ones(3), np.array([0, 0, 0, 1.0]), cache.at(0.0005))
    assert arr.markers[6].points is pts
    s1 = cache.at(1.0)
    arr = vm.update(1.2, np.ones(3), np.array([0, 0, 0, 1.0]), s1)
    ys = [p.y for p in arr.markers[6].points]
    assert max(ys) - min(ys) == pytest.approx(width_m(1.0, V))
    assert arr.markers[0].header.stamp.nanosec == 200_000_000
    assert "alpha 57.3 deg" in arr.markers[8].text
    assert arr.markers[9].scale.x == 0.0                            # no setpoint yet: hidden


def test_world_markers_in_enu():
    arr = viz.world_markers([("w", (1.0, -2.0, -3.0), (2.0, 0.0, 0.0))], (-1, -3, -3), (7, 3, 0),
                            (0, 0, -1.2), (6, 1, -1.2))
    assert arr.markers[0].action == viz.Marker.DELETEALL
    wall = next(m for m in arr.markers if m.ns == "walls")
    assert (wall.pose.position.x, wall.pose.position.y, wall.pose.position.z) == (-1.0, 1.5, 1.5)
    assert (wall.scale.x, wall.scale.y, wall.scale.z) == (2.0, 1.0, 3.0)
    goal = next(m for m in arr.markers if m.ns == "start_goal" and m.id == 1)
    assert (goal.pose.position.x, goal.pose.position.y, goal.pose.position.z) == (1.0, 6.0, 1.2)
    bounds = next(m for m in arr.markers if m.ns == "bounds")
    xs = {p.x for p in bounds.points}
    assert xs == {-3.0, 3.0} and len(bounds.points) == 24


def test_path_view_of_the_gap_course():
    path = scene.load_path(V, "config/missions/gap_course.yaml", footprint_spacing_m=0.5)
    assert path.pos_ned.shape[1] == 3 and len(path.pos_ned) > 100
    # the narrowest footprint along the path is the fold through the 330 mm entrance
    widths = [np.ptp(ring[:, 1]) for ring, _ in path.footprints]
    assert min(widths) < 0.33 < max(widths)
    arr = viz.path_markers(path.pos_ned, path.waypoints_ned, path.footprints)
    line = next(m for m in arr.markers if m.ns == "path")
    assert len(line.points) == len(path.pos_ned)
    ff = next(m for m in arr.markers if m.ns == "path_footprints")
    assert len(ff.points) == sum(2 * len(r) for r, _ in path.footprints)
    assert scene.load_path(V) is None


def test_trail():
    tr = scene.Trail(step_m=0.1, max_points=3)
    assert tr.add([0, 0, 0]) and not tr.add([0.05, 0, 0]) and tr.add([0.1, 0, 0])
    for x in (0.25, 0.4):
        tr.add([x, 0, 0])
    assert tr.array()[:, 0] == pytest.approx([0.1, 0.25, 0.4])       # oldest dropped
    m = viz.TrailMarker().update(3.0, tr.array())
    assert [p.y for p in m.markers[0].points] == pytest.approx([0.1, 0.25, 0.4])   # north -> ENU y
    with pytest.raises(ValueError):
        scene.Trail(step_m=0.0)


def test_visualizer_specs_have_descriptions_and_ranges():
    for s in scene.VISUALIZER_SPECS:
        assert s.description
        if isinstance(s.default, (int, float)) and not isinstance(s.default, bool):
            assert s.lo is not None and s.hi is not None and s.lo <= s.default <= s.hi, s.name


def test_shape_at_known_angles():
    assert vehicle_shape(0.0, V).width_m == pytest.approx(0.447, abs=0.5e-3)
    assert vehicle_shape(math.pi / 2, V).width_m == pytest.approx(0.1384)


# --- the Foxglove layout ---------------------------------------------------------------------------

LAYOUT = Path(__file__).resolve().parents[1] / "config" / "foxglove" / "morpho_layout.json"


def layout_panels(layout) -> list[str]:
    """Panel ids in the layout tree (Foxglove's mosaic: an id, or {first, second, direction})."""
    def walk(node):
        if isinstance(node, str):
            return [node]
        assert node["direction"] in ("row", "column") and 0 < node.get("splitPercentage", 50) < 100
        return walk(node["first"]) + walk(node["second"])
    return walk(layout["layout"])


def layout_paths(layout) -> list[str]:
    """Every topic or message path a panel reads."""
    out = []
    for pid, cfg in layout["configById"].items():
        kind = pid.split("!")[0]
        if kind == "3D":
            out += list(cfg["topics"])
        elif kind == "Plot":
            out += [p["value"] for p in cfg["paths"]]
        elif kind == "RawMessages":
            out.append(cfg["topicPath"])
        elif kind == "DiagnosticSummary":
            out.append(cfg["topicToRender"])
    return out


def split_path(path: str, topics) -> tuple[str, list[str]]:
    """'/a/b.c.d[0].e' -> ('/a/b', ['c', 'd[0]', 'e']) for the longest contract topic prefix."""
    topic = max((t for t in topics if path == t or path.startswith(t + ".")), key=len)
    rest = path[len(topic) + 1:]
    return topic, rest.split(".") if rest else []


def test_foxglove_layout_is_well_formed_and_reads_contract_topics():
    import json
    import re

    from rosbags.typesys import Stores, get_typestore
    from rosbags.typesys.store import Nodetype

    from morpho_msgs_py.topics import TOPICS

    layout = json.loads(LAYOUT.read_text())
    assert set(layout) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    panels = layout_panels(layout)
    assert sorted(panels) == sorted(layout["configById"]), "every panel placed once, none missing"
    kinds = {p.split("!")[0] for p in panels}
    assert {"3D", "Plot", "DiagnosticSummary", "RawMessages"} <= kinds
    scene = layout["configById"]["3D!morpho"]
    assert scene["followTf"] == "map"
    assert set(scene["topics"]) == {"/morpho/viz/vehicle", "/morpho/viz/world", "/morpho/viz/path",
                                    "/morpho/viz/trail"}
    frames_shown = {k.split(":", 1)[1] for k, v in scene["transforms"].items() if v["visible"]}
    assert frames_shown == {"map", "base_link", "upper_arm", "lower_arm", "fc"}
    ts = get_typestore(Stores.ROS2_JAZZY)
    for path in layout_paths(layout):
        topic, fields = split_path(path, TOPICS)
        assert topic in TOPICS, path
        msgtype = TOPICS[topic].type
        for f in fields:                           # each field exists in the message definition
            m = re.fullmatch(r"(\w+)(\[\d+\])?", f)
            assert m, (path, f)
            defs = dict(ts.fielddefs[msgtype][1])
            assert m.group(1) in defs, f"{path}: {msgtype} has no field {m.group(1)!r}"
            kind, spec = defs[m.group(1)]
            if m.group(2):
                assert kind in (Nodetype.SEQUENCE, Nodetype.ARRAY), (path, f)
                kind, spec = spec[0]
            msgtype = spec if kind == Nodetype.NAME else None
            if msgtype is None:
                assert f is fields[-1], f"{path}: {f} is a number, not a message"


def test_params_file_is_the_specs_defaults():
    import yaml

    data = yaml.safe_load((Path(__file__).resolve().parents[1] / "config" / "params" / "visualizer.yaml").read_text())
    values = data["/**"]["ros__parameters"]
    assert values == {s.name: s.default for s in scene.VISUALIZER_SPECS}


RVIZ = Path(__file__).resolve().parents[1] / "config" / "rviz" / "morpho.rviz"


def test_rviz_config_shows_every_marker_topic_with_matching_qos():
    # RViz2 matches a subscription only if its durability is compatible: a transient-local
    # display on a volatile publisher shows nothing, a volatile one misses latched markers
    import yaml
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from morpho_msgs_py.qos import qos_for
    from morpho_msgs_py.topics import TOPICS

    cfg = yaml.safe_load(RVIZ.read_text())
    vm = cfg["Visualization Manager"]
    assert vm["Global Options"]["Fixed Frame"] == "map"
    displays = vm["Displays"]
    assert any(d["Class"] == "rviz_default_plugins/TF" for d in displays)
    shown = {}
    for d in displays:
        if d["Class"] == "rviz_default_plugins/MarkerArray":
            shown[d["Topic"]["Value"]] = d["Topic"]
    marker_topics = {n for n, t in TOPICS.items() if t.type == "visualization_msgs/msg/MarkerArray"}
    assert set(shown) == marker_topics
    for name, topic in shown.items():
        q = qos_for(name)
        latched = q.durability == DurabilityPolicy.TRANSIENT_LOCAL
        assert topic["Durability Policy"] == ("Transient Local" if latched else "Volatile"), name
        assert topic["Reliability Policy"] == ("Reliable" if q.reliability == ReliabilityPolicy.RELIABLE
                                               else "Best Effort"), name


def test_visualizer_status_levels():
    from morpho_bringup.scene import visualizer_status

    assert visualizer_status(5.0, None, 1.0)[0] == "stale"
    assert visualizer_status(5.0, 4.5, 1.0) == ("ok", "drawing")
    level, message = visualizer_status(5.0, 3.5, 1.0)
    assert level == "warn" and "1.5 s" in message
