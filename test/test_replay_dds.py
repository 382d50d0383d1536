"""DDS replay: the real position and attitude controller processes, fed the golden hover bag's
recorded inputs over DDS one triggering sample at a time (side inputs first, acknowledged),
publish what they published in flight."""
from pathlib import Path

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]

DATA = Path(__file__).resolve().parent / "data"
BAG = DATA / "hover_a0" / "bag"


def _window(node: str):
    """Position controller: from the start of the recording (the node had just started: its
    hold position is known) through arming to 1 s into the trajectory. Attitude controller:
    from 0.5 s before arming (disarmed: its integrators are held at zero) to 1.5 s after."""
    from morpho_bringup.replay import PX4_STATUS, TRAJ_SP, read_topics
    from morpho_msgs_py.diagnostics import status_values

    msgs = read_topics(BAG, [PX4_STATUS, TRAJ_SP])
    if node == "position_controller":
        return (0.0, msgs[TRAJ_SP][0].stamp + 1.0)
    for r in msgs[PX4_STATUS]:
        if status_values(r.msg).get("armed") == "true":
            return (r.stamp - 0.5, r.stamp + 1.5)
    raise AssertionError("the golden hover bag never arms")


@pytest.mark.parametrize("node", ["position_controller", "attitude_controller"])
def test_dds_replay_of_the_real_node(node, tmp_path):
    from morpho_bringup.replay import replay_dds

    r = replay_dds(BAG, node, t_range=_window(node), log_path=tmp_path / f"{node}.log")
    log = (tmp_path / f"{node}.log").read_text(errors="replace")
    assert r.ok, r.summary() + "\n--- node log ---\n" + log[-3000:]
    out = next(iter(r.outputs.values()))
    assert out["compared"] > 100 and out["missing"] <= 0.02 * out["compared"]


def test_dds_replay_detects_a_changed_gain(tmp_path):
    from morpho_bringup.replay import WRENCH, replay_dds

    r = replay_dds(BAG, "attitude_controller", overrides={"gains.roll_pitch.kd": 0.45},
                   t_range=_window("attitude_controller"), log_path=tmp_path / "att.log")
    assert not r.ok
    assert r.first.topic == WRENCH and r.first.field.startswith("torque_frd")


#: node -> (module, class) of every node the replay models
NODE_CLASSES = {
    "position_controller": ("morpho_control.position_controller_node", "PositionControllerNode"),
    "attitude_controller": ("morpho_control.attitude_controller_node", "AttitudeControllerNode"),
    "state_estimator": ("morpho_control.state_estimator_node", "StateEstimatorNode"),
    "trajectory_generator": ("morpho_trajectory.trajectory_generator_node", "TrajectoryGeneratorNode"),
}


@pytest.mark.parametrize("node", list(NODE_CLASSES))
def test_each_node_declares_exactly_its_spec(node):
    """What the node declares (names, defaults, ranges) is its rclpy-free spec, which the
    replay and the closed loop read: a parameter declared outside the spec fails here."""
    import json
    import subprocess
    import sys

    from morpho_bringup.replay import node_specs
    from morpho_model.vehicle import load_vehicle

    specs = node_specs(node, load_vehicle())
    module, cls = NODE_CLASSES[node]
    script = (
        "import json, sys, rclpy\n"
        f"from {module} import {cls} as N\n"
        "rclpy.init(args=['--ros-args', '-p', 'mission_file:=' + sys.argv[1]] if sys.argv[2] == 'trajectory_generator'"
        " else None)\n"
        "n = N()\n"
        "out = {}\n"
        "for name, p in n._parameters.items():\n"
        "    d = n.describe_parameter(name)\n"
        "    r = list(d.floating_point_range) or list(d.integer_range)\n"
        "    out[name] = [p.value, [r[0].from_value, r[0].to_value] if r else None]\n"
        "print(json.dumps(out))\n"
        "n.destroy_node(); rclpy.shutdown()\n")
    proc = subprocess.run([sys.executable, "-c", script, str(DATA / "missions" / "hover_a0.yaml"), node],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    declared = json.loads(proc.stdout.strip().splitlines()[-1])
    for builtin in ("use_sim_time", "start_type_description_service"):
        declared.pop(builtin, None)
    # rclpy's own: a subscription created with QoS overrides allowed (the estimator's mocap topic)
    declared = {k: v for k, v in declared.items() if not k.startswith("qos_overrides.")}
    assert set(declared) == {s.name for s in specs}
    for s in specs:
        value, rng = declared[s.name]
        if s.name != "mission_file":
            assert value == pytest.approx(s.default) if isinstance(s.default, float) else value == s.default, s.name
        if rng is not None:
            assert rng == pytest.approx([s.lo, s.hi]), s.name
