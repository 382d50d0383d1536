"""The bench deployment split across two hosts: two network namespaces joined by a veth pair.

Onboard computer (namespace ``mo<pid>``): the simulator (standing in for PX4 and the
vehicle), px4_bridge and attitude_controller. Ground station (namespace ``mg<pid>``): the
runner with its recorder, state_estimator, position_controller, trajectory_generator.
DDS crosses the veth over UDP (static peers, no multicast, no shared memory), so cutting
the veth really separates the two sides.

* the split flies the hover mission: every node is discovered across the link, the
  traffic goes through the veth, and the onboard timeouts do not hold (the latency across
  the link stays below the attitude controller's setpoint timeout; at most brief
  CPU-starvation episodes, which the graph has without the split too);
* the link is cut mid-flight: the onboard side fails safe by itself (attitude controller:
  damped descent, touchdown below 1 m/s, stays down; the MAVLink link to PX4 is never
  lost, so PX4 never needs its own failsafe) and the ground-side runner names the cause.

Needs root (CAP_NET_ADMIN, CAP_SYS_ADMIN) and iproute2; CI runs as root. The cross-link
latency itself is measured in bench/bench_split.py.
"""
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import GRAPH_SPEED, fresh_domain_env, sim_events
from conftest import node_log as log

from morpho_bringup import netns

pytestmark = [pytest.mark.ros, pytest.mark.slow,
              pytest.mark.skipif(os.geteuid() != 0, reason="network namespaces need root")]

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "test" / "missions" / "hover_1m.yaml"
ONBOARD_NODES = ("sim", "px4_bridge", "attitude_controller")
GROUND_NODES = ("state_estimator", "position_controller", "trajectory_generator", "visualizer")


@pytest.fixture(scope="module")
def pair():
    tag = os.getpid() % 100000
    p = netns.SplitPair(f"mg{tag}", f"mo{tag}")
    netns.delete_pair(p)             # a pair left by a killed earlier session with this pid
    netns.create_pair(p)             # fails loudly (NetnsError) if root cannot make namespaces
    yield p
    netns.delete_pair(p)
    assert not netns.exists(p.ground) and not netns.exists(p.onboard)


def run_cmd(pair, tmp_path, *extra):
    out = tmp_path / "run"
    cmd = netns.exec_prefix(pair.ground) + [
        sys.executable, "-m", "morpho_bringup.cli", "run", "--onboard-netns", pair.onboard,
        "--mission", str(MISSION), "--out", str(out), "--speed", GRAPH_SPEED, "--no-plots", *extra]
    return cmd, out


UDP_RX = """
import socket, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.bind((sys.argv[1], 47999)); s.settimeout(1.5)
try:
    print(s.recvfrom(64)[0].decode())
except socket.timeout:
    print("timeout")
"""
UDP_TX = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
for _ in range(10):
    s.sendto(b"hello", (sys.argv[1], 47999)); time.sleep(0.1)
"""


def udp_across(pair) -> str:
    rx = subprocess.Popen(netns.exec_prefix(pair.onboard) + [sys.executable, "-c", UDP_RX, pair.onboard_addr],
                          stdout=subprocess.PIPE, text=True)
    time.sleep(0.3)
    subprocess.run(netns.exec_prefix(pair.ground) + [sys.executable, "-c", UDP_TX, pair.onboard_addr],
                   check=True, timeout=30)
    return rx.communicate(timeout=30)[0].strip()


def test_the_pair_is_two_hosts_and_the_cut_separates_them(pair):
    assert netns.ipv4_addresses(pair.ground) == [pair.ground_addr]
    assert netns.ipv4_addresses(pair.onboard) == [pair.onboard_addr]
    assert not netns.same_netns(os.getpid(), pair.onboard)
    assert udp_across(pair) == "hello" and netns.link_is_up(pair.onboard, pair.onboard_dev)
    netns.set_link(pair, up=False)
    try:
        assert not netns.link_is_up(pair.onboard, pair.onboard_dev)
        assert udp_across(pair) == "timeout"
    finally:
        netns.set_link(pair, up=True)
    assert udp_across(pair) == "hello"


def test_the_runner_refuses_to_start_inside_the_onboard_namespace(pair, tmp_path):
    r = subprocess.run(netns.exec_prefix(pair.onboard) + [
        sys.executable, "-m", "morpho_bringup.cli", "run", "--onboard-netns", pair.onboard,
        "--out", str(tmp_path / "run")], cwd=REPO, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stdout + r.stderr
    assert "--onboard-netns" in r.stderr and "the runner itself runs in that namespace" in r.stderr
    assert not (tmp_path / "run").exists()


def test_split_flight_discovers_across_the_link_and_flies(pair, tmp_path):
    before = netns.link_counters(pair.onboard, pair.onboard_dev)
    cmd, out = run_cmd(pair, tmp_path, "--quiet")
    r = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=300, env=fresh_domain_env())
    text = r.stdout + r.stderr
    assert r.returncode == 0, text[-3000:]
    after = netns.link_counters(pair.onboard, pair.onboard_dev)

    # each side where it belongs, and every node discovered across the link
    for name in ONBOARD_NODES:
        assert re.search(rf"{name} \(pid \d+\) runs in network namespace '{pair.onboard}'", text), text
    for name in GROUND_NODES:
        assert f"starting {name}\n" in text and f"starting {name} (onboard)" not in text
    discovered = dict(re.findall(r"\] (\w+) discovered after ([0-9.]+) s", text))
    assert sorted(discovered) == sorted(ONBOARD_NODES + GROUND_NODES)
    print("discovery [s]:", discovered)

    # the DDS traffic went through the veth (nothing through shared memory): the onboard side
    # sent IMU, mocap, wrench and status; it received setpoints and odometry
    sent, received = after["tx_bytes"] - before["tx_bytes"], after["rx_bytes"] - before["rx_bytes"]
    print(f"veth traffic: onboard -> ground {sent / 1e6:.1f} MB, ground -> onboard {received / 1e6:.1f} MB")
    assert sent > 2e6 and received > 1e6

    # latency across the link does not hold the onboard side in its timeouts: the bridge
    # never saw a stale setpoint, and the attitude controller's safe output in flight (before
    # the vehicle disarmed; afterwards the runner stops the ground nodes) is at most brief.
    # Brief episodes happen without the split too: the graph keeps ~1.9 of this machine's 2
    # cores busy (measured per process), and a 0.10-0.14 s stall of the position controller
    # (seen in 2 of 7 split flights checked and in a normal `make demo`) passes its 0.1 s timeout;
    # how many such stalls a flight has depends on the machine's load (a fresh-clone run had
    # four, 4-44 ms each). A link whose latency reached the timeout would keep the safe output
    # on for most of the flight, so the bound is on each episode's length and on the share of
    # the flight spent in them, not on their number.
    (t_disarm, _), = sim_events(out, r"^Disarmed")
    (t_armed, _), = sim_events(out, r"^Armed")
    att = log(out, "attitude_controller")
    starts = [float(t) for t in re.findall(r"\]: ([0-9.]+): attitude setpoint stale", att)]
    ends = [float(t) for t in re.findall(r"\]: ([0-9.]+): setpoints back", att)]
    episodes = [(a, min([b for b in ends if b > a], default=t_disarm)) for a in starts if a < t_disarm]
    print("safe-output episodes in flight [s]:", episodes)
    in_safe_output = sum(b - a for a, b in episodes)
    print(f"in safe output {in_safe_output:.3f} s of {t_disarm - t_armed:.1f} s armed")
    assert all(b - a < 0.5 for a, b in episodes), episodes      # seen: 0.004-0.23 s
    assert in_safe_output < 0.05 * (t_disarm - t_armed), episodes
    m = json.loads((out / "metrics.json").read_text())
    # a stale setpoint in flight only when the simulator stopped waiting for the stack (a
    # lockstep timeout: the machine was too busy for the stack to answer within
    # lockstep_timeout_s). Before arming one may be: the first wrench crosses the link while
    # the graph is still starting (seen once in a fresh clone under load), nothing flies it.
    bridge = log(out, "px4_bridge")
    armed_at = bridge.find("arm: ACCEPTED")
    assert armed_at >= 0, bridge[-2000:]
    if m["sim"]["lockstep"]["timeouts"] == 0:
        assert "stale" not in bridge[armed_at:], bridge[armed_at:][-2000:]
    assert m["mission"]["completed"] and m["failure"] is None
    assert m["tracking"]["max_err_m"] < 0.25          # the runner's default --max-error
    assert not sim_events(out, "^CRASH")


def test_link_cut_the_onboard_side_fails_safe(pair, tmp_path):
    cmd, out = run_cmd(pair, tmp_path)
    stdout = tmp_path / "stdout.txt"
    with open(stdout, "w") as fh:
        proc = subprocess.Popen(cmd, cwd=REPO, stdout=fh, stderr=subprocess.STDOUT, text=True,
                                env=fresh_domain_env())
    try:
        deadline = time.monotonic() + 120
        while "armed (mode" not in stdout.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, stdout.read_text()[-3000:]
            time.sleep(0.2)
        assert "armed (mode" in stdout.read_text(), stdout.read_text()[-3000:]
        time.sleep(6.0 / float(GRAPH_SPEED))              # climbed to the 1 m hover (6 s simulated)
        netns.set_link(pair, up=False)                    # pull the cable
        rc = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        netns.set_link(pair, up=True)
    text = stdout.read_text()
    assert rc == 1, text[-3000:]

    # the ground station names the cause and leaves the vehicle to its onboard failsafe
    assert "onboard side unreachable" in text and f"namespace '{pair.onboard}' is down" in text, text[-3000:]
    assert "leaving the vehicle" in text
    m = json.loads((out / "metrics.json").read_text())
    assert "onboard side unreachable" in m["failure"]

    # the onboard side: the attitude controller's damped descent, a soft touchdown, down for good
    att = log(out, "attitude_controller")
    # the last episode is the cut's (it never ends); brief CPU-stall episodes may come before
    fs = re.findall(r"\]: ([0-9.]+): attitude setpoint stale, safe output \(damped descent\)", att)
    assert fs, att[-2000:]
    t_fs = float(fs[-1])
    touchdowns = [(t, float(s.split()[2])) for t, s in sim_events(out, "^touchdown at") if t > t_fs]
    assert len(touchdowns) == 1, touchdowns           # and no lift-off afterwards
    t_td, speed = touchdowns[0]
    print(f"safe output at {t_fs:.2f} s, touchdown {t_td - t_fs:.2f} s later at {speed:.2f} m/s")
    assert speed < 1.0 and not sim_events(out, "^CRASH")   # damped descent at 0.5 m/s: measured 0.45
    # the MAVLink side never broke: PX4 stayed in OFFBOARD on the bridge's stream of the
    # safe output (no PX4 failsafe was needed), and the bridge never lost its link
    assert not sim_events(out, "^Failsafe")
    assert len(sim_events(out, "^mode OFFBOARD")) == 1
    assert "link lost" not in log(out, "px4_bridge")
