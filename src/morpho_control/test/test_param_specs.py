"""The control nodes' parameter specs (morpho_control.params): one definition, used by the node,
the closed loop and the replay harness. That each node declares exactly its spec (names,
defaults, ranges) is test/test_replay_dds.py::test_each_node_declares_exactly_its_spec."""
import pytest

from morpho_control.params import attitude_specs, build_attitude_loop, build_position_loop, position_specs
from morpho_model.vehicle import load_vehicle
from morpho_msgs_py.param_spec import ParameterError, defaults, resolve

pytestmark = pytest.mark.ros
V = load_vehicle()


def test_the_estimator_takes_qos_overrides_on_its_mocap_subscription():
    import rclpy

    from morpho_control.state_estimator_node import StateEstimatorNode

    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = StateEstimatorNode(context=ctx)
        qos = {n for n in node._parameters if n.startswith("qos_overrides.")}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
    assert qos == {f"qos_overrides./mocap/pose.subscription.{p}"
                   for p in ("reliability", "history", "depth", "durability")}


def test_the_builders_make_the_loops_from_spec_values():
    p = build_position_loop(V, defaults(position_specs(V)))
    assert p.dt == pytest.approx(1 / 120.0) and p.ctrl.gains.kp[0] == pytest.approx(V.gains.position_xy.kp)
    values, unknown = resolve("attitude_controller", attitude_specs(V), ("file", {"controller": "fixed"}),
                              ("<overrides>", {"gains.roll_pitch.kp": 2.0, "bogus": 1}))
    a = build_attitude_loop(V, values)
    assert a.ctrl.mode == "fixed" and a.ctrl.gains.kp[0] == 2.0 and unknown == {"bogus": ("<overrides>", 1)}
    with pytest.raises(ParameterError, match="file: attitude_controller: parameter 'rate_hz'"):
        resolve("attitude_controller", attitude_specs(V), ("file", {"rate_hz": 5.0}))
