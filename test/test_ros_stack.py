"""The ROS 2 install itself works: two rclpy nodes in separate processes exchange a message.

If the wheels, the RMW or loopback discovery are broken, this fails loudly.
"""
import time

import pytest

pytestmark = pytest.mark.ros

TALKER = r"""
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("smoke_talker")
pub = node.create_publisher(String, "/smoke/chatter", 10)
deadline = time.monotonic() + 40.0
while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
if pub.get_subscription_count() == 0:
    print("no subscriber matched", flush=True); sys.exit(3)
for i in range(200):
    pub.publish(String(data=f"hello {i}"))
    rclpy.spin_once(node, timeout_sec=0.02)
node.destroy_node(); rclpy.shutdown()
"""

LISTENER = r"""
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node("smoke_listener")
got = []
node.create_subscription(String, "/smoke/chatter", lambda m: got.append(m.data), 10)
deadline = time.monotonic() + 40.0
while not got and time.monotonic() < deadline:
    rclpy.spin_once(node, timeout_sec=0.05)
print("received:", got[:1], flush=True)
node.destroy_node(); rclpy.shutdown()
sys.exit(0 if got and got[0].startswith("hello ") else 4)
"""


def test_two_processes_exchange_a_standard_message(processes):
    listener = processes.python(LISTENER, "listener")
    talker = processes.python(TALKER, "talker")
    deadline = time.monotonic() + 60.0
    while listener.poll() is None and time.monotonic() < deadline:
        time.sleep(0.1)
    assert listener.poll() == 0, processes.log_text(listener) + "\n--- talker ---\n" + processes.log_text(talker)
    talker.wait(timeout=30)
    assert talker.returncode == 0, processes.log_text(talker)
    assert "received: ['hello" in processes.log_text(listener)
