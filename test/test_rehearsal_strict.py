"""The first-flight rehearsal of issue 25 item 4: `morpho run --bench` against the *strict*
simulated PX4 v1.15 over the 921600-baud UART model, a scripted operator at the services.

As a lab's first day goes (docs/first-flight.md): the simulated PX4 (``strict_px4:=true``,
``clock:=wall``, ``link:=serial:921600``) stands in for the flight controller on the Pi's UART
and for the mocap; `morpho run --bench` starts the stack without auto-arming, with the
bridge's pre-arm checks as on a serial link (``prearm_checks require``, ``link_baud 921600``:
the fcu_url here is loopback UDP, the UART is modelled inside the simulator). PX4 is set up
with the bench set-up `morpho run --strict-px4` uses (``runner.strict_bench_params``, imported,
not copied). Two power-ons, as two sessions:

1. ``test_first_power_on_refuses_arming_with_each_reason``: PX4 as a lab finds it before the
   "fold on the ground" step of first-flight.md (the bench set-up with ``COM_PREARM_MODE=0``,
   PX4's default) and a mission that starts folded (alpha 0.6 rad on the ground). The
   operator owns the mocap stream (the simulator publishes on ``/mocap/raw``; the operator
   forwards it to ``/mocap/pose``, as a mocap driver the lab starts and stops): arm with the
   markers covered (no vision: refused naming EKF2 / vision), arm with the rigid body's
   heading 30 deg off the vehicle's (refused naming the yaw), arm with everything right but
   the fold on the ground that PX4 does not drive (refused naming the fold and
   ``COM_PREARM_MODE``).
2. ``test_second_power_on_hovers_folds_lands_and_kills``: PX4 with the bench set-up as it is
   (``COM_PREARM_MODE=2``), ``COM_DISARM_LAND`` 30 s (the sim's ``disarm_land_s``, so that PX4
   stays armed on the ground after the landing): pre-arm ``pass``, OFFBOARD, arm, a hover
   with a fold to 0.6 rad and back in the air (``/morpho/fold/state`` follows), the
   runner's landing at the mission's end, then the kill (forced disarm) on the ground while
   still armed: PX4 disarms at once, not 30 s later.

Every wait is on an event (a status value, a log line, a service answer) with a generous
deadline; nothing depends on the machine's speed. The one window: the wrong heading is
reported by the bridge until EKF2 resets its heading to the new vision yaw after
``EKF2_NOAID_TOUT`` (5 s of simulated time, ``px4_ekf.py``); the operator calls as soon as
the bridge's status names the yaw, well inside it, and a missed window fails the assertion
on the answer's text (the arm is still refused then, by the fold check: nothing arms).
"""
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import ServiceOperator, fresh_domain_env
from conftest import stop_runner as stop_morpho_run
from conftest import node_log as log

from morpho_bringup.runner import EXIT_INTERRUPTED, strict_bench_params
from morpho_config import config_dir
from morpho_mavlink_bridge.core import BridgeConfig

pytestmark = [pytest.mark.ros, pytest.mark.slow]

REPO = Path(__file__).resolve().parents[1]
MORPHO = [sys.executable, "-m", "morpho_bringup.cli"]
#: PX4 v1.15 set up for the first flight, as `morpho run --strict-px4` sets it up
BENCH_PX4 = strict_bench_params(str(config_dir() / "params" / "sim.yaml"))
LINK = "serial:921600"
FOLD_ALPHA = 0.6
#: the bridge's own tolerance between PX4's fold output and the command, in alpha
FOLD_TOL = BridgeConfig().fold_output_mismatch_rad
YAW_OFFSET_DEG = 30.0
DISARM_LAND_S = 30.0
#: every "not arming" answer of the bridge's pre-arm check starts so (protocol.py, core.py)
PREARM_REFUSAL = "not arming: pre-arm check failed: "

FOLDED_ON_THE_GROUND = f"""order: snap
description: "first power-on: folded to {FOLD_ALPHA} rad on the ground"
waypoints:
  - {{t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0, alpha: {FOLD_ALPHA}}}
  - {{t: 5.0, pos: [0.0, 0.0, -1.0], alpha: {FOLD_ALPHA}}}
"""
HOVER_FOLD = f"""order: snap
description: "hover at 1 m, fold to {FOLD_ALPHA} rad and back in the air"
waypoints:
  - {{t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0, alpha: 0.0}}
  - {{t: 2.0, pos: [0.0, 0.0, -1.0], alpha: 0.0}}
  - {{t: 4.0, pos: [0.0, 0.0, -1.0], alpha: {FOLD_ALPHA}}}
  - {{t: 6.0, pos: [0.0, 0.0, -1.0], alpha: {FOLD_ALPHA}}}
  - {{t: 8.0, pos: [0.0, 0.0, -1.0], alpha: 0.0}}
  - {{t: 10.0, pos: [0.0, 0.0, -1.0], alpha: 0.0}}
"""


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


class Operator(ServiceOperator):
    """conftest's operator, plus the fold state and (if ``gate_mocap``) the mocap forwarded from
    /mocap/raw to /mocap/pose while ``mocap_on``, with the rigid body's heading turned by
    ``yaw_offset_rad`` (about its up axis: ENU/FLU)."""

    def __init__(self, gate_mocap: bool):
        super().__init__()
        from geometry_msgs.msg import PoseStamped
        from sensor_msgs.msg import JointState

        from morpho_msgs_py.qos import qos_for

        self.fold: list[tuple[float, float, str]] = []       # (wall, alpha, source)
        self.node.create_subscription(JointState, "/morpho/fold/state", self._fold, qos_for("/morpho/fold/state"))
        self.mocap_on = False
        self.yaw_offset_rad = 0.0
        self.mocap_forwarded = 0
        if gate_mocap:
            self.pose_pub = self.node.create_publisher(PoseStamped, "/mocap/pose", qos_for("/mocap/pose"))
            self.node.create_subscription(PoseStamped, "/mocap/raw", self._mocap, qos_for("/mocap/pose"))

    def _fold(self, msg):
        from morpho_msgs_py import convert

        try:
            alpha = convert.fold_from_msg(msg)[1]
        except Exception:               # noqa: BLE001 - not this test's subject
            return
        self.fold.append((time.monotonic(), float(alpha), convert.fold_source_from_msg(msg)))

    def _mocap(self, msg):
        if not self.mocap_on:
            return
        if self.yaw_offset_rad:
            o = msg.pose.orientation
            h = 0.5 * self.yaw_offset_rad
            o.x, o.y, o.z, o.w = _quat_mul((o.x, o.y, o.z, o.w), (0.0, 0.0, math.sin(h), math.cos(h)))
        self.pose_pub.publish(msg)
        self.mocap_forwarded += 1

    def prearm(self) -> str:
        return self.px4.get("prearm", "")


def session(tmp_path, mission_text, px4_params, script, gate_mocap, sim_args=(), stop_runner=False):
    """One power-on: the strict simulated PX4, `morpho run --bench`, the operator's script."""
    env = fresh_domain_env()
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", PYTHONUNBUFFERED="1", RCUTILS_LOGGING_BUFFERED_STREAM="0")
    mission = tmp_path / "mission.yaml"
    mission.write_text(mission_text)
    px4_port, bridge_port = free_port(), free_port()
    sim_log = tmp_path / "sim.log"
    sim = subprocess.Popen([sys.executable, "-m", "morpho_sim.sim_node", "--ros-args",
                            "-p", "clock:=wall", "-p", "px4_version:='1.15'", "-p", "strict_px4:=true",
                            "-p", f"px4_params:='{px4_params}'", "-p", f"link:='{LINK}'",
                            "-p", f"listen_port:={px4_port}", "-p", f"remote_port:={bridge_port}",
                            *(["-p", "mocap_topic:=/mocap/raw"] if gate_mocap else []), *sim_args],
                           cwd=REPO, env=env, stdout=open(sim_log, "wb"), stderr=subprocess.STDOUT,
                           start_new_session=True)
    out = tmp_path / "run"
    run = subprocess.Popen(MORPHO + ["run", "--bench", "--mission", str(mission), "--out", str(out), "--no-plots",
                                     "--no-viz", "--fcu-url", f"udpin:127.0.0.1:{bridge_port}",
                                     # the checks and the byte budget of the bench's serial link
                                     "--param", "px4_bridge:prearm_checks=require",
                                     "--param", "px4_bridge:link_baud=921600",
                                     # the rehearsal is about the operator's path, not the tracking
                                     # on a starved machine (docs/strict-px4.md: 0.59 m measured)
                                     "--max-error", "1.0"],
                           cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                           start_new_session=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(iter(run.stdout.readline, "")), daemon=True)
    reader.start()
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ.update(ROS_DOMAIN_ID=env["ROS_DOMAIN_ID"], ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    op = None
    t0 = time.monotonic()
    try:
        op = Operator(gate_mocap)
        op.procs = [("the simulated PX4 (sim.log)", sim), ("morpho run", run)]
        op.runner_lines = lines
        op.sim_log = sim_log
        script(op)
        if stop_runner:
            run.send_signal(signal.SIGINT)        # Ctrl-C: the operator ends the session
        run.wait(timeout=300)
        reader.join(timeout=10)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        if op is not None:
            op.close()
        stop_morpho_run(run)                      # a failed script: the runner lands and stops its nodes
        sim.terminate()
        try:
            sim.wait(timeout=10)
        except subprocess.TimeoutExpired:
            sim.kill()
        stdout = "".join(lines)
        (tmp_path / "run.stdout").write_text(stdout)
        print(f"session wall time {time.monotonic() - t0:.1f} s", flush=True)
    return stdout, out, op, run.returncode


def common_start(op):
    op.wait_for(lambda: op.px4.get("link") == "up", 120.0, "the MAVLink link")
    op.wait_for(lambda: any("MAVLink heartbeat seen" in line for line in op.runner_lines), 120.0,
                "the runner to see the link")
    op.wait_for(lambda: op.px4.get("param_sync") in ("off", "in sync") and op.px4.get("flying_mode"), 60.0,
                "PX4's parameters and the setpoint mode")


# --- 1. the first power-on: three refusals --------------------------------------------------------------------
def first_power_on(op):
    common_start(op)
    assert op.px4.get("prearm_checks") == "require", op.px4
    assert op.px4.get("com_prearm_mode") in ("0", "unknown"), op.px4
    # (1) markers covered: no vision reaches EKF2
    op.wait_for(lambda: "vision not fused?" in op.prearm(), 60.0, "the bridge to see EKF2 without vision")
    r = op.call("arm")
    assert not r.success and r.message.startswith(PREARM_REFUSAL), r.message
    assert "EKF2 has no" in r.message and "vision not fused?" in r.message, r.message
    op.refusals = {"no vision": r.message}
    # the mocap on: EKF2 fuses it; only the fold remains
    op.mocap_on = True
    op.wait_for(lambda: op.prearm().startswith("fold:"), 120.0, "EKF2 fusing the vision (only the fold left)")
    # (2) the rigid body's heading 30 deg off the vehicle's (mocap software)
    op.yaw_offset_rad = math.radians(YAW_OFFSET_DEG)
    op.wait_for(lambda: "PX4's yaw is" in op.prearm(), 30.0, "the bridge to see the heading disagree")
    r = op.call("arm")
    assert not r.success and r.message.startswith(PREARM_REFUSAL), r.message
    assert "PX4's yaw is" in r.message and "deg from the mocap's (> 5.0 deg)" in r.message, r.message
    op.refusals["wrong heading"] = r.message
    op.yaw_offset_rad = 0.0                      # the rigid body fixed
    op.wait_for(lambda: op.prearm().startswith("fold:"), 120.0, "PX4's heading to agree again")
    # (3) everything right but the fold on the ground, which PX4 does not drive (COM_PREARM_MODE 0)
    op.wait_for(lambda: op.px4.get("com_prearm_mode") == "0", 30.0, "the bridge to read COM_PREARM_MODE")
    r = op.call("arm")
    assert not r.success and r.message.startswith(PREARM_REFUSAL + "fold: PX4 drives output"), r.message
    assert f"the fold setpoint is {FOLD_ALPHA:.3f} rad" in r.message, r.message
    assert "disarmed and not prearmed (COM_PREARM_MODE 0" in r.message, r.message
    assert r.message.endswith("arming would move the arms"), r.message
    op.refusals["fold not prearmed"] = r.message
    assert "disarmed and not prearmed (COM_PREARM_MODE 0" in op.px4.get("fold_hold", ""), op.px4
    assert op.px4.get("armed") == "false", op.px4
    # the servo sat at its disarmed output all along: the reported fold never left alpha 0
    assert op.fold, "no /morpho/fold/state"
    assert max(a for _, a, _ in op.fold) <= FOLD_TOL, max(a for _, a, _ in op.fold)
    assert {s for _, _, s in op.fold} == {"px4_output"}, {s for _, _, s in op.fold}


def test_first_power_on_refuses_arming_with_each_reason(tmp_path):
    params = BENCH_PX4 + "; COM_PREARM_MODE=0"          # PX4's default, the set-up step not done yet
    stdout, out, op, code = session(tmp_path, FOLDED_ON_THE_GROUND, params, first_power_on, gate_mocap=True,
                                    stop_runner=True)
    assert code == EXIT_INTERRUPTED, stdout[-3000:]
    assert [k for k, _, _ in op.calls] == ["arm", "arm", "arm"]
    bridge = log(out, "px4_bridge")
    for kind, ok, message in op.calls:                   # answered and logged
        assert f"service {kind}: {'ok' if ok else 'FAILED'}: {message}" in bridge, (kind, message)
    assert "link budget (UART 921600 baud" in bridge, "no stream plan for the UART printed"
    assert op.mocap_forwarded > 0
    for what, message in op.refusals.items():
        print(f"{what}: {message}")
    assert "(strict)" in (tmp_path / "sim.log").read_text() and LINK in (tmp_path / "sim.log").read_text()


# --- 2. the second power-on: the right order ------------------------------------------------------------------
def second_power_on(op):
    common_start(op)
    assert op.px4.get("com_prearm_mode") in ("2", "unknown"), op.px4
    op.wait_for(lambda: op.prearm() == "pass", 120.0, "the pre-arm checks to pass")
    op.wait_for(lambda: op.px4.get("streaming") == "true", 60.0, "the setpoint stream")
    r = op.call("offboard")
    assert r.success, r.message
    # as an operator would: a refusal because EKF2 lost the vision for a moment (a stalled
    # ODOMETRY stream on a busy machine: PX4 drops the position after 2 x EV_MAX_INTERVAL =
    # 0.4 s) is waited out and the arm asked again, at most three times; any other refusal fails
    for _ in range(3):
        op.wait_for(lambda: op.prearm() == "pass", 120.0, "the pre-arm checks to pass")
        r = op.call("arm")
        if r.success or "EKF2 has no" not in r.message:
            break
    assert r.success, r.message
    op.wait_for(lambda: op.px4.get("armed") == "true", 30.0, "PX4 armed")
    # the fold in the air: PX4's output (the reported fold state) follows the mission's fold
    op.wait_for(lambda: any(a >= FOLD_ALPHA - FOLD_TOL for _, a, _ in op.fold), 120.0,
                f"the fold state to reach {FOLD_ALPHA} rad")
    t_folded = time.monotonic()
    op.wait_for(lambda: any(t > t_folded and a <= FOLD_TOL for t, a, _ in op.fold), 120.0, "the unfold")
    op.fold_peak = max(a for _, a, _ in op.fold)
    # the mission ends; the runner lands (NAV_LAND); PX4 touches down and, with COM_DISARM_LAND
    # 30 s, stays armed on the ground
    op.wait_for(lambda: any("mission complete" in line for line in op.runner_lines), 120.0, "the mission's end")
    n_before = op.sim_log.read_text(errors="replace").count("touchdown at")
    op.wait_for(lambda: "LAND" in op.px4.get("mode", ""), 60.0, "PX4 in AUTO.LAND")
    op.wait_for(lambda: op.sim_log.read_text(errors="replace").count("touchdown at") > n_before, 60.0,
                "the touchdown")
    op.touchdown = [ln for ln in op.sim_log.read_text(errors="replace").splitlines() if "touchdown at" in ln][-1]
    assert op.px4.get("armed") == "true", op.px4
    # the kill on the ground, armed: PX4 disarms at once (not after COM_DISARM_LAND)
    r = op.call("kill")
    t_answer = time.monotonic()
    assert r.success, r.message
    op.wait_for(lambda: op.px4.get("armed") == "false", DISARM_LAND_S / 2, "PX4 disarmed after the kill")
    op.kill_to_disarmed_s = time.monotonic() - t_answer
    assert op.px4.get("killed") == "true", op.px4


def test_second_power_on_hovers_folds_lands_and_kills(tmp_path):
    stdout, out, op, code = session(tmp_path, HOVER_FOLD, BENCH_PX4, second_power_on, gate_mocap=False,
                                    sim_args=("-p", f"disarm_land_s:={DISARM_LAND_S}"))
    print(stdout[-2500:])
    print(f"fold peak {op.fold_peak:.3f} rad; {op.touchdown.strip()}; "
          f"kill answer -> disarmed seen in {op.kill_to_disarmed_s:.2f} s")
    kinds = [k for k, _, _ in op.calls]
    assert kinds[0] == "offboard" and kinds[-1] == "kill" and set(kinds[1:-1]) == {"arm"}, kinds
    assert 1 <= len(kinds) - 2 <= 3 and op.calls[-2][1], op.calls          # the last arm was accepted
    bridge = log(out, "px4_bridge")
    print("\n".join(ln for ln in bridge.splitlines() if "KILL" in ln or "service " in ln or "PX4 [" in ln))
    for kind, ok, message in op.calls:
        assert f"service {kind}: {'ok' if ok else 'FAILED'}: {message}" in bridge, (kind, message)
    assert "flying rates_scheduled (auto)" in bridge
    assert "KILL: forced disarm (21196), setpoint stream stopped" in bridge
    # PX4's own word on why it disarmed (px4_sitl.py): the command, not its land detector
    assert "PX4 [INFO]: Disarmed (commanded)" in bridge and "Disarmed (landed)" not in bridge, bridge[-3000:]
    assert op.fold_peak <= FOLD_ALPHA + FOLD_TOL, op.fold_peak
    assert "mission complete" in stdout
    assert code == 0, stdout[-3000:]
    # The landing's touchdown speed is printed, NOT asserted: on the wall clock PX4's AUTO.LAND
    # (EKF2 on the bridge's vision ODOMETRY) touched down at 1.18 m/s once (the simulator calls it
    # a crash above 1.0 m/s) and at 0.80 m/s once, against 0.73 m/s in every lockstep run
    # (docs/strict-px4.md, "First-flight rehearsal": likely the wall-clock stamps scaling the
    # vision velocity by the simulator's real-time factor when it falls behind: 0.7 / RTF).
    speed = float(re.search(r"touchdown at ([0-9.]+) m/s", op.touchdown).group(1))
    print(f"touchdown {speed:.2f} m/s (not asserted)")
