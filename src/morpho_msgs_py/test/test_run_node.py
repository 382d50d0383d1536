"""node_params.run_node's exit codes at a stop (one rclpy context per test)."""
import pytest
import rclpy
from rclpy.node import Node
from std_msgs.msg import String

from morpho_msgs_py.node_params import run_node


def test_a_publish_cut_by_the_shutdown_is_a_clean_stop():
    # what SIGINT does to a node with its own loop (the simulator): rclpy's handler shuts the
    # context down while the loop is about to publish; the publish raises RCLError
    def spin(node, executor):
        pub = node.create_publisher(String, "/morpho_test/run_node", 1)
        rclpy.shutdown()
        pub.publish(String(data="late"))

    assert run_node(lambda: Node("run_node_stop"), [], spin) == 0


def test_an_error_while_the_context_is_up_is_raised():
    def spin(node, executor):
        raise RuntimeError("a real failure")

    with pytest.raises(RuntimeError, match="a real failure"):
        run_node(lambda: Node("run_node_fail"), [], spin)
    assert not rclpy.ok()                        # run_node shut the context down on its way out
