"""DDS latency across the split deployment's link (two network namespaces, veth pair).

Two processes exchange std_msgs/Header messages: a pinger publishes /bench/ping at 200 Hz,
an echo republishes each one on /bench/pong, the pinger times the round trip. Both use the
settings `morpho run --onboard-netns` gives its nodes (LOCALHOST discovery range, static
peers, UDPv4 only). Measured in the same run:

* anchor: pinger and echo in the same namespace (loopback);
* split: the echo in the onboard namespace, the pinger in the ground namespace (veth).

Printed: time from the pinger's start to its first answer (discovery), round trip p50 /
p99 / max, and the one-way figure (round trip / 2). Nothing is asserted. Needs root.
``--quick``: 200 round trips per configuration (1 s at 200 Hz) instead of 4000.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

import numpy as np

from morpho_bringup import netns

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_split_"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

ECHO = r"""
import rclpy
from std_msgs.msg import Header
rclpy.init()
n = rclpy.create_node("bench_split_echo")
pub = n.create_publisher(Header, "/bench/pong", 50)
n.create_subscription(Header, "/bench/ping", pub.publish, 50)
try:
    rclpy.spin(n)
except Exception:
    pass
"""

PINGER = r"""
import json, sys, time
import rclpy
from std_msgs.msg import Header
n_pings = int(sys.argv[1])
t_start = time.monotonic()
rclpy.init()
n = rclpy.create_node("bench_split_pinger")
pub = n.create_publisher(Header, "/bench/ping", 50)
sent, rtt = {}, {}
def on_pong(msg):
    k = int(msg.frame_id)
    if k in sent and k not in rtt:
        rtt[k] = time.monotonic() - sent[k]
n.create_subscription(Header, "/bench/pong", on_pong, 50)

def ping(k):
    sent[k] = time.monotonic()
    pub.publish(Header(frame_id=str(k)))

# discovery: a probe (negative id) every 5 ms until the first answer, at most 60 s
k = -1
while not rtt and time.monotonic() - t_start < 60.0:
    ping(k); k -= 1
    end = time.monotonic() + 0.005
    while time.monotonic() < end:
        rclpy.spin_once(n, timeout_sec=0.0005)
discovery = time.monotonic() - t_start if rtt else None
rtt.clear()
# measurement: n_pings at 200 Hz, then 1 s for the last answers
next_t = time.monotonic()
for i in range(n_pings if discovery is not None else 0):
    ping(i)
    next_t += 0.005
    while time.monotonic() < next_t:
        rclpy.spin_once(n, timeout_sec=0.0005)
end = time.monotonic() + 1.0
while time.monotonic() < end:
    rclpy.spin_once(n, timeout_sec=0.001)
print(json.dumps({"discovery_s": discovery, "sent": n_pings if discovery is not None else 0,
                  "rtt_s": [rtt[i] for i in sorted(rtt) if i >= 0]}))
"""


def measure(pinger_ns: str, echo_ns: str, peers_pinger: list[str], peers_echo: list[str],
            n_pings: int, domain: int) -> dict:
    base = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    echo = subprocess.Popen(netns.exec_prefix(echo_ns) + [sys.executable, "-c", ECHO],
                            env=dict(base, **netns.dds_env(peers_echo)),
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        r = subprocess.run(netns.exec_prefix(pinger_ns) + [sys.executable, "-c", PINGER, str(n_pings)],
                           env=dict(base, **netns.dds_env(peers_pinger)), capture_output=True,
                           text=True, timeout=300)
    finally:
        echo.terminate()
        try:
            echo.wait(timeout=10)
        except subprocess.TimeoutExpired:
            echo.kill()             # only this benchmark's own child
            echo.wait(timeout=10)
    if r.returncode != 0:
        raise RuntimeError(f"pinger failed: {r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def row(name: str, res: dict) -> str:
    rtt = np.array(res["rtt_s"]) * 1e3
    if len(rtt) == 0:
        return f"{name:34s} no answers (discovery failed)"
    lost = res["sent"] - len(rtt)
    disc = res["discovery_s"]
    return (f"{name:34s} {disc:9.2f} {len(rtt):6d} {lost:5d} {np.percentile(rtt, 50):8.3f} "
            f"{np.percentile(rtt, 99):8.3f} {rtt.max():8.3f} {np.percentile(rtt, 50) / 2:9.3f}")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pings", type=int, default=None, help="round trips per configuration (200 Hz; default 4000)")
    ap.add_argument("--quick", action="store_true", help="smoke run: 200 round trips per configuration")
    args = ap.parse_args()
    if args.pings is None:
        args.pings = 200 if args.quick else 4000
    if os.geteuid() != 0:
        print("not measured: network namespaces need root")
        return 0
    tag = os.getpid() % 100000
    pair = netns.SplitPair(f"bg{tag}", f"bo{tag}")
    netns.create_pair(pair)
    try:
        domain = 40 + os.getpid() % 20
        print(f"{args.pings} round trips per configuration at 200 Hz, std_msgs/Header, UDPv4, static peers")
        anchor = measure(pair.onboard, pair.onboard, ["127.0.0.1"], ["127.0.0.1"], args.pings, domain)
        split = measure(pair.ground, pair.onboard, [pair.onboard_addr], [pair.ground_addr], args.pings, domain)
        print()
        print(f"{'configuration':34s} {'disc. s':>9s} {'n':>6s} {'lost':>5s} {'p50 ms':>8s} {'p99 ms':>8s} "
              f"{'max ms':>8s} {'1-way ms':>9s}")
        print(row("anchor: same namespace (loopback)", anchor))
        print(row("split: ground <-> onboard (veth)", split))
        a, s = np.median(anchor["rtt_s"]), np.median(split["rtt_s"])
        print(f"ratio split / anchor at p50: {s / a:.2f}")
    finally:
        netns.delete_pair(pair)
    return 0


if __name__ == "__main__":
    sys.exit(main())
