"""Gains are tunable at run time through ROS parameters; out-of-range values are refused."""
import sys

import pytest
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter

pytestmark = pytest.mark.ros


@pytest.mark.parametrize("module,node,gain", [
    ("morpho_control.position_controller_node", "position_controller", "gains.xy.kp"),
    ("morpho_control.attitude_controller_node", "attitude_controller", "gains.roll_pitch.kd"),
])
def test_run_time_gain_change(processes, ros_probe, module, node, gain):
    proc = processes.start([sys.executable, "-m", module], node)
    client = ros_probe.node.create_client(SetParameters, f"/{node}/set_parameters")
    assert ros_probe.spin_until(client.service_is_ready, 30.0), processes.log_text(proc)

    def set_value(value):
        # a response can be lost while the server's response writer is still matching the
        # client's reader (seen once on a loaded machine: service ready, no answer in 10 s);
        # setting a parameter is idempotent, so ask again
        for _ in range(3):
            fut = client.call_async(SetParameters.Request(parameters=[Parameter(gain, value=value).to_parameter_msg()]))
            if ros_probe.spin_until(fut.done, 10.0):
                return fut.result().results[0]
        raise AssertionError(f"no answer to set_parameters({gain}={value}) in 3 tries; " + processes.log_text(proc))

    ok = set_value(0.5)
    assert ok.successful, ok.reason
    bad = set_value(-1.0)
    assert not bad.successful and gain in bad.reason
    ros_probe.spin_for(0.3)
    assert proc.poll() is None
    assert f"gain {gain} = 0.5" in processes.log_text(proc)
