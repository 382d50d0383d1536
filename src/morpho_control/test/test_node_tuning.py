"""Gains are tunable at run time through ROS parameters; out-of-range values are refused."""
import sys

import pytest
from rcl_interfaces.srv import GetParameters, SetParameters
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

    # 1.0: a stable xy triple with kv = 3, ki = 2 (0.5 would be kv kp = 1.5 < ki, refused)
    ok = set_value(1.0)
    assert ok.successful, ok.reason
    bad = set_value(-1.0)
    assert not bad.successful and gain in bad.reason
    ros_probe.spin_for(0.3)
    assert proc.poll() is None
    assert f"gain {gain} = 1.0" in processes.log_text(proc)


# The combination the vehicle loader refuses (kv kp = 0.1 < ki = 50, Routh-Hurwitz) is refused
# by the node too: at start (exit 2, naming the gain) and through set_parameters.
UNSTABLE_XY = ("gains.xy.kp:=1.0", "gains.xy.kv:=0.1", "gains.xy.ki:=50.0")


def test_unstable_position_gains_stop_the_node_at_start(processes):
    args = [sys.executable, "-m", "morpho_control.position_controller_node", "--ros-args"]
    for a in UNSTABLE_XY:
        args += ["-p", a]
    proc = processes.start(args, "unstable")
    assert proc.wait(timeout=30) == 2
    log = processes.log_text(proc)
    assert "gains.xy." in log and "kv * kp > ki" in log and "Traceback" not in log


def test_unstable_position_gains_refused_in_flight(processes, ros_probe):
    proc = processes.start([sys.executable, "-m", "morpho_control.position_controller_node"], "pc")
    client = ros_probe.node.create_client(SetParameters, "/position_controller/set_parameters")
    assert ros_probe.spin_until(client.service_is_ready, 30.0), processes.log_text(proc)
    params = [Parameter(n, value=float(v)).to_parameter_msg()
              for n, v in (a.split(":=") for a in UNSTABLE_XY)]
    for _ in range(3):
        fut = client.call_async(SetParameters.Request(parameters=params))
        if ros_probe.spin_until(fut.done, 10.0):
            break
    # rclpy's service sets them one at a time: kp 1.0 with kv 3, ki 2 is stable (3 > 2) and
    # taken; kv 0.1 then makes kv kp = 0.1 < 2, and ki 50 makes 3 < 50: both refused
    results = fut.result().results
    assert results[0].successful, results[0].reason
    for r in results[1:]:
        assert not r.successful and "kv * kp > ki" in r.reason
    get = ros_probe.node.create_client(GetParameters, "/position_controller/get_parameters")
    assert ros_probe.spin_until(get.service_is_ready, 10.0)
    fut = get.call_async(GetParameters.Request(names=["gains.xy.kv", "gains.xy.ki"]))
    assert ros_probe.spin_until(fut.done, 10.0)
    assert [v.double_value for v in fut.result().values] == [3.0, 2.0]     # the vehicle file's
    ros_probe.spin_for(0.3)
    assert proc.poll() is None
