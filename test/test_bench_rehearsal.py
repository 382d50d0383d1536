"""The bench path, rehearsed: `morpho run --bench` against the simulated PX4, an operator at the services.

As a lab runs it: the simulated PX4 on the wall clock (``clock:=wall``: no /clock, no
lockstep, PX4's own boot-time clock on MAVLink) stands in for the flight controller and the
mocap; `morpho run --bench` starts the stack without auto-arming; a scripted operator calls
the bridge's std_srvs/Trigger services in unlucky orders first (OFFBOARD before anything,
land and disarm on the ground, arm while the MAVLink link is cut, arm twice, disarm in
flight), then in the right one. Every call must be answered and logged, the bridge must
survive all of it, and the flight must then complete.

The link cut is a UDP relay between bridge and simulator that the operator switches off
and on, so it happens exactly between two calls whatever the machine's speed.
"""
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ServiceOperator, fresh_domain_env, stop_runner
from conftest import node_log as log

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
MORPHO = [sys.executable, "-m", "morpho_bringup.cli"]
MISSION = REPO / "test" / "missions" / "hover_1m.yaml"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Relay:
    """UDP between the simulated PX4 (sends to ``from_px4``, listens on ``px4_port``) and the
    bridge (listens on ``bridge_port``); ``cut`` drops everything, both ways."""

    def __init__(self, px4_port: int):
        self.px4_port = px4_port
        self.bridge_port = free_port()
        self.a = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # PX4 side
        self.a.bind(("127.0.0.1", 0))
        self.from_px4 = self.a.getsockname()[1]
        self.b = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)      # bridge side
        self.b.bind(("127.0.0.1", 0))
        self.cut = False
        self.stop = False
        self.dropped = 0
        self.threads = [threading.Thread(target=self._pump, args=(self.a, self.b, ("127.0.0.1", self.bridge_port)),
                                         daemon=True),
                        threading.Thread(target=self._pump, args=(self.b, self.a, ("127.0.0.1", px4_port)),
                                         daemon=True)]
        for t in self.threads:
            t.start()

    def _pump(self, rx, tx, dest):
        rx.settimeout(0.2)
        while not self.stop:
            try:
                data, _ = rx.recvfrom(65536)
            except socket.timeout:
                continue
            except OSError:
                return
            if self.cut:
                self.dropped += 1
                continue
            try:
                tx.sendto(data, dest)
            except OSError:
                pass

    def close(self):
        self.stop = True
        for t in self.threads:
            t.join(timeout=1.0)
        self.a.close()
        self.b.close()


class Operator(ServiceOperator):
    """conftest's operator, plus when /morpho/imu was last heard (``imu_rx``)."""

    def __init__(self):
        super().__init__()
        from sensor_msgs.msg import Imu

        from morpho_msgs_py.qos import qos_for

        self.imu_rx = time.monotonic()
        self.node.create_subscription(Imu, "/morpho/imu", self._imu, qos_for("/morpho/imu"))

    def _imu(self, msg):
        self.imu_rx = time.monotonic()

    def spin(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=0.05)


def rehearse(tmp_path, version, mode_args=(), expect_code=0, operator=True):
    env = fresh_domain_env()
    px4_port = free_port()
    relay = Relay(px4_port)
    sim = subprocess.Popen([sys.executable, "-m", "morpho_sim.sim_node", "--ros-args",
                            "-p", "clock:=wall", "-p", f"px4_version:='{version}'",
                            "-p", f"listen_port:={px4_port}", "-p", f"remote_port:={relay.from_px4}"],
                           cwd=REPO, env=env, stdout=open(tmp_path / "sim.log", "wb"), stderr=subprocess.STDOUT,
                           start_new_session=True)
    out = tmp_path / "run"
    run = subprocess.Popen(MORPHO + ["run", "--bench", "--mission", str(MISSION), "--out", str(out), "--no-plots",
                                     "--fcu-url", f"udpin:127.0.0.1:{relay.bridge_port}", "--max-error", "0.5",
                                     *mode_args],
                           cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           start_new_session=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(run.stdout.readline, "")), daemon=True)
    reader.start()
    os.environ["ROS_DOMAIN_ID"], saved = env["ROS_DOMAIN_ID"], os.environ["ROS_DOMAIN_ID"]
    op = None
    try:
        if operator:
            op = Operator()
            op.procs = [("the simulated PX4 (sim.log)", sim), ("morpho run", run)]
            op.runner_lines = lines
            script(op, relay, run)
        run.wait(timeout=300)
        reader.join(timeout=10)
        stdout = "".join(lines)
        (tmp_path / "run.stdout").write_text(stdout)
    finally:
        os.environ["ROS_DOMAIN_ID"] = saved
        if op is not None:
            op.close()
        stop_runner(run)                          # a failed script: the runner lands and stops its nodes
        sim.terminate()
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
        relay.close()
    assert run.returncode == expect_code, stdout[-4000:]
    return stdout, out, op


def script(op, relay, run):
    # unlucky orders first, while the stack comes up
    op.wait_for(lambda: op.px4.get("link") == "up", 90.0, "the MAVLink link")
    op.call("offboard")                        # maybe before the setpoint stream: answered either way
    # the runner supervises from here on (its nodes are up, it has seen the link)
    op.wait_for(lambda: any("MAVLink heartbeat seen" in line for line in op.runner_lines), 90.0,
                "the runner to see the link")
    op.call("land")                            # on the ground, disarmed
    op.call("disarm")                          # already disarmed
    relay.cut = True                           # the link goes between two calls
    op.wait_for(lambda: op.px4.get("link") == "lost", 15.0, "the bridge to see the link lost")
    r = op.call("arm")
    assert not r.success, r.message
    # keep it cut until the IMU has been silent for 3 s: past the runner's 2 s silence rule,
    # which must wait for the link on the ground instead of ending the session
    op.wait_for(lambda: time.monotonic() - op.imu_rx > 3.0, 15.0, "3 s without IMU")
    relay.cut = False
    op.wait_for(lambda: op.px4.get("link") == "up", 15.0, "the link back")
    op.wait_for(lambda: op.px4.get("streaming") == "true", 30.0, "the setpoint stream")
    # the right order
    op.wait_for(lambda: op.px4.get("param_sync") in ("off", "in sync"), 30.0, "PX4's parameters")
    r = op.call("offboard")
    assert r.success, r.message
    r = op.call("arm")
    assert r.success, r.message
    r = op.call("arm")                         # twice: PX4 answers ACCEPTED, nothing breaks
    assert r.success, r.message
    op.wait_for(lambda: run.poll() is not None or float(op.px4.get("stream_s", 0) or 0) > 4.0, 30.0, "flight")
    r = op.call("disarm")                      # in flight: PX4 refuses
    assert not r.success and ("rejected" in r.message or "DENIED" in r.message), r.message


@pytest.mark.parametrize("version, mode", [("1.13", "actuator_control"), ("1.15", "rates_scheduled")])
def test_bench_session_survives_unlucky_orders_and_then_flies(tmp_path, version, mode):
    stdout, out, op = rehearse(tmp_path, version)
    assert "mission complete" in stdout and "result: OK" in stdout, stdout[-3000:]
    bridge = log(out, "px4_bridge")
    assert f"flying {mode} (auto)" in bridge
    kinds = [k for k, _, _ in op.calls]
    assert kinds == ["offboard", "land", "disarm", "arm", "offboard", "arm", "arm", "disarm"]
    for kind, ok, message in op.calls:                    # every call answered, and logged
        assert message, (kind, ok)
        assert f"service {kind}: {'ok' if ok else 'FAILED'}: {message}" in bridge, (kind, message)
    assert "link lost" in bridge and "MAVLink link to the flight controller lost while disarmed" in stdout
    if mode == "rates_scheduled":
        assert "restoring PX4's original parameters" in bridge or "original parameters restored" in bridge


def test_bench_refuses_a_mode_the_px4_lacks_with_exit_2(tmp_path):
    stdout, out, _ = rehearse(tmp_path, "1.15", ("--setpoint-mode", "actuator_control"), expect_code=2,
                              operator=False)
    assert ("setpoint_mode actuator_control does not work on PX4 1.15.4: SET_ACTUATOR_CONTROL_TARGET was "
            "removed in PX4 v1.14; modes that work: attitude_rates, attitude, rates_scheduled") in stdout
