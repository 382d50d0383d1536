"""The topic contract (TOPICS, and the README table generated from it) names every node
that really subscribes to a topic, and only those: checked against the node sources."""
import re
from pathlib import Path

import pytest

from morpho_msgs_py.topics import TOPICS

SRC = Path(__file__).resolve().parents[2]
# process name in the contract -> source files of its subscriptions
NODES = {
    "state_estimator": ["morpho_control/morpho_control/state_estimator_node.py"],
    "position_controller": ["morpho_control/morpho_control/position_controller_node.py"],
    "attitude_controller": ["morpho_control/morpho_control/attitude_controller_node.py"],
    "px4_bridge": ["morpho_mavlink_bridge/morpho_mavlink_bridge/px4_bridge_node.py"],
    "trajectory_generator": ["morpho_trajectory/morpho_trajectory/trajectory_generator_node.py"],
    "sim": ["morpho_sim/morpho_sim/sim_node.py"],
    "runner": ["morpho_bringup/morpho_bringup/watch.py"],
    "visualizer": ["morpho_bringup/morpho_bringup/visualizer_node.py"],
}
# subscriptions whose topic is a parameter or a constant
PARAM_TOPICS = {"mocap_topic": "/mocap/pose", "upper_topic": "/mocap/upper_arm", "DIAGNOSTICS_TOPIC": "/diagnostics"}


def subscriptions(node: str) -> set[str]:
    topics = set()
    for rel in NODES[node]:
        text = (SRC / rel).read_text()
        # a subscription of its own (rclpy's, or morpho_msgs_py.qos.subscription on a contract
        # topic), or a tap on the recorder's raw subscription (the runner)
        for m in re.finditer(r"(?:create_subscription\(\s*\w+\s*,|\bsubscription\(\s*[\w.]+\s*,\s*\w+\s*,"
                             r"|recorder\.tap\()\s*([^,]+),", text):
            arg = m.group(1).strip()
            if arg[0] in "\"'":
                topics.add(arg.strip("\"'"))
            else:
                topics.add(PARAM_TOPICS[arg.split(".")[-1]])
    return topics


def consumers(topic: str) -> set[str]:
    return {c.split(" (")[0].strip() for c in TOPICS[topic].consumers.split(",")} & set(NODES)


@pytest.mark.parametrize("node", sorted(NODES))
def test_every_subscription_is_in_the_contract(node):
    for topic in subscriptions(node):
        assert topic in TOPICS, f"{node} subscribes to {topic}, which the contract does not list"
        assert node in consumers(topic), f"{node} subscribes to {topic} but is not among its consumers"


@pytest.mark.parametrize("topic", sorted(TOPICS))
def test_every_listed_consumer_subscribes(topic):
    for node in consumers(topic):
        assert topic in subscriptions(node), f"{topic} lists {node} as a consumer, but it does not subscribe"
