"""`morpho run`: the node graph as separate processes, supervised, recorded and measured.

Launch is not available with the PyPI wheels, so this runner starts every node with its
parameter file, waits for each to be ready, shows progress, supervises (a node that exits
or stops publishing ends the run with a message naming it and the tail of its log), and
shuts down in order (land first when flying). It records every /morpho/* and /mocap/*
topic into ``<run>/bag`` and writes ``metrics.json`` and plots when the run ends.

``--onboard-netns NAME`` rehearses the split deployment: the simulator, px4_bridge and
attitude_controller start in network namespace NAME (the onboard computer), the runner and
the other nodes stay here (the ground station), DDS crosses between them over UDP with
static peers (:mod:`morpho_bringup.netns`, docs/split-deployment.md).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import random
import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path

from morpho_model.config import ConfigError
from morpho_model.paths import config_dir

from .dds_profile import USER_VARS, with_profile

EXIT_OK, EXIT_FAIL, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


#: topics that an injected mocap dropout silences (in sim time), whatever the nodes' health
MOCAP_DEPENDENT = ("/mocap/pose", "/morpho/odometry", "/morpho/attitude/setpoint")
#: --fault-clock: what fault and --kill times count from (the sim node's fault_clock)
FAULT_CLOCK_ORIGINS = {"armed": "arming", "mission": "the mission start"}


@dataclass
class NodeSpec:
    name: str
    module: str
    params_file: str | None
    overrides: dict = field(default_factory=dict)
    ready_topic: str | None = None      # a publisher on this topic means the node is up
    watch_topic: str | None = None      # once flowing, silence on it means the node hung
    sim_only: bool = False
    host: str = "ground"                # split deployment: "onboard" computer or "ground" station
    essential: bool = True              # False: its exit is logged, the flight goes on (the visualizer)


class RunFailure(RuntimeError):
    """The run could not continue; the message names the cause, ``code`` the exit code."""

    def __init__(self, message: str, code: int = 1):
        super().__init__(message)
        self.code = code


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def param_arg(value) -> str:
    """A value for ``-p name:=value`` (parsed as YAML by rcl): strings are quoted."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def _ros_args(spec: NodeSpec, use_sim_time: bool) -> list[str]:
    args = []
    if spec.params_file:
        args += ["--params-file", spec.params_file]
    overrides = dict(spec.overrides)
    overrides.setdefault("use_sim_time", use_sim_time)
    for k, v in overrides.items():
        args += ["-p", f"{k}:={param_arg(v)}"]
    return args


#: the node class of each node module (for the container)
NODE_CLASSES = {
    "morpho_mavlink_bridge.px4_bridge_node": "Px4BridgeNode",
    "morpho_control.state_estimator_node": "StateEstimatorNode",
    "morpho_control.attitude_controller_node": "AttitudeControllerNode",
    "morpho_control.position_controller_node": "PositionControllerNode",
    "morpho_trajectory.trajectory_generator_node": "TrajectoryGeneratorNode",
}


class Process:
    """One node as a process, or (``members``) several nodes in one container process."""

    def __init__(self, spec: NodeSpec, run_dir: Path, env: dict, use_sim_time: bool,
                 prefix: list[str] | None = None, members: list[NodeSpec] | None = None,
                 log_path: Path | None = None):
        self.spec = spec
        self.members = members or [spec]
        self.log_path = Path(log_path) if log_path is not None else run_dir / "logs" / f"{spec.name}.log"
        # No __node remap: it would rename every node of the process (the bridge has two).
        # ``prefix``: e.g. ``ip netns exec NAME``, which execs the node (same pid).
        if members:
            args = list(prefix or []) + [sys.executable, "-m", "morpho_bringup.container"]
            for m in members:
                args += ["--node", f"{m.module}:{NODE_CLASSES[m.module]}", *_ros_args(m, use_sim_time)]
        else:
            args = list(prefix or []) + [sys.executable, "-m", spec.module, "--ros-args",
                                         *_ros_args(spec, use_sim_time)]
        self.args = args
        with open(self.log_path, "wb") as fh:
            fh.write((" ".join(args) + "\n").encode())
            fh.flush()
            self.proc = subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, env=env,
                                         start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def error_line(self) -> str:
        """The node's first ERROR or FATAL line (the refusal; what follows is the shutdown)."""
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        bad = [l for l in lines if "[ERROR]" in l or "[FATAL]" in l]
        return bad[0].split("]: ", 1)[-1].strip() if bad else (lines[-1] if lines else "(empty log)")

    def tail(self, n: int = 15) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return "(no log)"
        return "\n".join("    " + l for l in lines[-n:])

    def stop(self, timeout: float = 5.0) -> None:
        if not self.alive():
            return
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(timeout=wait)
                return
            except subprocess.TimeoutExpired:
                continue


def strict_bench_params(sim_params_file: str | None) -> str:
    """The strict simulated PX4 set up as docs/first-flight.md sets up the real one (the sim's
    ``px4_params``): vision height and no magnetometer (EKF2_HGT_REF 3, EKF2_MAG_TYPE 5),
    EKF2_EV_DELAY = the mocap latency, prearm Always (COM_PREARM_MODE 2: the fold follows on
    the ground) and the fold output's disarmed PWM at alpha = 0 (PWM_MAIN/AUX_DISn)."""
    import yaml

    sim = {}
    if sim_params_file:
        sim = (yaml.safe_load(Path(sim_params_file).read_text()) or {}).get("/**", {}).get("ros__parameters", {})
    out = int(sim.get("fold_servo_output", 9))
    dis = f"PWM_MAIN_DIS{out}" if out <= 8 else f"PWM_AUX_DIS{out - 8}"
    pwm0 = float(sim.get("fold_pwm_at_alpha_min_us", 1000.0))
    delay_ms = 1000.0 * float(sim.get("mocap_latency_s", 0.01))
    return (f"EKF2_HGT_REF=3; EKF2_MAG_TYPE=5; EKF2_EV_DELAY={delay_ms:g}; COM_PREARM_MODE=2; "
            f"{dis}={pwm0:g}")


def build_specs(args, run_dir: Path, cfg: Path, mission_path: Path, ports: dict) -> list[NodeSpec]:
    p = lambda name: str(cfg / "params" / f"{name}.yaml") if (cfg / "params" / f"{name}.yaml").exists() else None
    vehicle = {"vehicle_file": str(args.vehicle)} if args.vehicle else {}
    from morpho_msgs_py.qos import reliable_subscription

    specs = []
    if not args.bench:
        specs.append(NodeSpec("sim", "morpho_sim.sim_node", p("sim"), dict(
            vehicle, listen_port=ports["px4"], remote_port=ports["onboard"], speed=args.speed,
            seed=args.seed, initial_pos_ned=list(args.start_ned), use_sim_time=False,
            px4_version=args.px4_version, mocap_convention=args.mocap_convention, link=args.link,
            strict_px4=bool(getattr(args, "strict_px4", False)), stats_file=str((run_dir / "sim_stats.json").resolve())),
            ready_topic="/clock", watch_topic="/mocap/pose", sim_only=True, host="onboard"))
        if getattr(args, "strict_px4", False):
            specs[-1].overrides.update(px4_params=strict_bench_params(p("sim")))
        if getattr(args, "faults_file", None):          # fault injection: <run>/faults.yaml
            specs[-1].overrides.update(fault_file=str(args.faults_file), fault_clock=args.fault_clock)
    bridge = dict(vehicle, setpoint_mode=args.setpoint_mode)
    if args.bench:
        bridge.update(fcu_url=args.fcu_url, auto_arm=False)
    else:
        # the kind simulated PX4 has no EKF2 (its hold and land use the true state): no ODOMETRY;
        # the strict one estimates from the bridge's vision ODOMETRY as PX4 does (docs/strict-px4.md).
        # Its parameters start from the airframe file every run: a backup of them belongs to
        # this run, not to the bench's persistent one
        bridge.update(fcu_url=f"udpin:127.0.0.1:{ports['onboard']}", auto_arm=True,
                      param_backup_file=str((run_dir / "px4_param_backup.yaml").resolve()))
        if not getattr(args, "strict_px4", False):
            bridge.update(odometry_rate_hz=0.0)
    # The bridge starts last: in simulation it arms by itself once the link is up and the
    # setpoints flow, and the mission (fault times count from arming) must be ready by then;
    # on a loaded machine a node can take 10 s to come up.
    specs += [
        NodeSpec("state_estimator", "morpho_control.state_estimator_node", p("state_estimator"),
                 # the simulator's mocap is reliable: take every pose (bench: sensor-data QoS)
                 {"mocap_topic": args.mocap_topic, "mocap_convention": args.mocap_convention,
                  **({} if args.bench else reliable_subscription(args.mocap_topic))},
                 ready_topic="/morpho/odometry",
                 watch_topic="/morpho/odometry"),
        NodeSpec("attitude_controller", "morpho_control.attitude_controller_node", p("attitude_controller"),
                 dict(vehicle, controller=args.controller), ready_topic="/morpho/wrench/setpoint",
                 watch_topic=None, host="onboard"),
        NodeSpec("position_controller", "morpho_control.position_controller_node", p("position_controller"),
                 dict(vehicle), ready_topic="/morpho/attitude/setpoint", watch_topic="/morpho/attitude/setpoint"),
        NodeSpec("trajectory_generator", "morpho_trajectory.trajectory_generator_node", p("trajectory_generator"),
                 dict(vehicle, mission_file=str(mission_path), auto_start=True,
                      world_file=str(args.world) if args.world else "", margin_m=0.0),
                 ready_topic="/morpho/trajectory/status", watch_topic="/morpho/fold/setpoint"),
        NodeSpec("px4_bridge", "morpho_mavlink_bridge.px4_bridge_node", p("px4_bridge"), bridge,
                 ready_topic="/morpho/px4/status", watch_topic="/morpho/imu", host="onboard"),
    ]
    if not args.no_viz:     # for RViz2 / Foxglove and the bag; never in the control path
        specs.append(NodeSpec("visualizer", "morpho_bringup.visualizer_node", p("visualizer"),
                              dict(vehicle, mission_file=str(mission_path),
                                   world_file=str(args.world) if args.world else ""),
                              ready_topic="/morpho/viz/vehicle", watch_topic=None, essential=False))
    if getattr(args, "mocap_upper_arm", None):     # the fold measured: a second body on the upper arm
        for spec in specs:
            if spec.name in ("sim", "state_estimator"):
                spec.overrides["mocap_upper_arm_topic"] = args.mocap_upper_arm
    for node, name, value in parse_params(args.param):
        spec = next((s for s in specs if s.name == node), None)
        if spec is None:
            raise ConfigError("<command line>", "--param", f"{node}:{name}",
                              f"no node {node!r} in this run (nodes: {[s.name for s in specs]})")
        spec.overrides[name] = value
    return specs


def parse_params(items: list[str]) -> list[tuple[str, str, object]]:
    """``--param NODE:NAME=VALUE`` items as (node, name, value); VALUE is parsed as YAML, as
    ``-p name:=value`` would be. ConfigError names the malformed item."""
    import yaml

    out = []
    for item in items:
        node, sep, rest = item.partition(":")
        name, eq, text = rest.partition("=")
        if not (sep and eq and node and name):
            raise ConfigError("<command line>", "--param", item, "must be NODE:NAME=VALUE")
        try:
            value = yaml.safe_load(text) if text else ""
        except yaml.YAMLError as exc:
            raise ConfigError("<command line>", "--param", item, f"VALUE is not YAML: {exc}") from None
        if not isinstance(value, (bool, int, float, str)):
            raise ConfigError("<command line>", "--param", item, "VALUE must be a number, boolean or string")
        out.append((node, name, value))
    return out


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="morpho run",
        description="Start the MorphoCopter node graph. Without options: the simulated narrow-gap "
                    "course (a planned mission through config/worlds/gap_course.yaml), recorded to "
                    "runs/<stamp>/ with metrics.json and plots; exit 0 when the mission completed "
                    "without collision. With --bench: a real PX4 and live mocap (no simulator, no "
                    "automatic arming: arm and enter OFFBOARD through the bridge's services).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--mission", type=Path, help="mission YAML to fly")
    ap.add_argument("--world", type=Path, help="world YAML: plan through it (without --mission) and "
                    "measure clearance (default for the gap course: config/worlds/gap_course.yaml)")
    ap.add_argument("--out", type=Path, help="run directory (default runs/<stamp>)")
    ap.add_argument("--vehicle", type=Path, help="vehicle YAML (default: the shipped 4-2)")
    ap.add_argument("--controller", default="adaptive", choices=("adaptive", "fixed", "allocation"))
    ap.add_argument("--setpoint-mode", default="auto",
                    choices=("auto", "actuator_control", "attitude_rates", "attitude", "rates_scheduled"),
                    help="how the bridge commands PX4 (docs/px4_bridge.md); auto: by the connected PX4's "
                         "AUTOPILOT_VERSION, actuator_control up to v1.13, rates_scheduled from v1.14. A mode "
                         "the PX4 does not have exits 2 naming the version and the modes that work")
    ap.add_argument("--px4-version", default=None, choices=("1.13", "1.14", "1.15", "1.16"),
                    help="the simulated PX4's version (simulation only; with --bench the real one answers); "
                         "default 1.13, with --strict-px4 1.15")
    ap.add_argument("--strict-px4", action="store_true",
                    help="simulation only: the strict simulated PX4 (docs/strict-px4.md): EKF2 fed by the "
                         "bridge's vision ODOMETRY, PX4's arming checks, outputs disarmed unless armed or "
                         "prearmed, PX4 v1.15's failsafe modes, the Onboard-mode streams (PX4 1.14-1.16)")
    ap.add_argument("--link", default="udp", metavar="udp|serial:BAUD[:RATE]",
                    help="the simulated PX4's MAVLink link (simulation only): udp (loopback, no link model) or "
                         "serial:BAUD, a UART on simulated time with its byte budget, serialization latency, "
                         "transmit-buffer drops and PX4's stream-rate scaling (RATE: PX4's MAV_x_RATE in B/s, "
                         "default baud/20), e.g. serial:921600 (docs/serial-link.md)")
    ap.add_argument("--speed", type=float, default=1.0,
                    help="upper bound on simulated seconds per wall second (sim only); the simulator runs in "
                         "lockstep with the stack, so a machine that cannot keep up flies slower, never worse")
    ap.add_argument("--seed", type=int, default=0, help="simulator noise seed")
    ap.add_argument("--margin", type=float, default=0.06, help="planner clearance margin [m] (default 0.06: the wind and model mismatch of the robustness campaign eat 30 mm; docs/campaign.md)")
    ap.add_argument("--timeout", type=float, default=None, help="wall-clock limit [s] (default from the mission)")
    ap.add_argument("--max-error", type=float, default=0.25,
                    help="largest position tracking error [m] a successful run may have")
    ap.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    ap.add_argument("--no-viz", action="store_true",
                    help="do not start the visualizer (markers for RViz2/Foxglove, about 5 %% of a core); "
                         "the bag still gets /tf and /tf_static")
    ap.add_argument("--bench", action="store_true", help="real vehicle: no simulator, no auto-arm")
    ap.add_argument("--fcu-url", default="udpin:127.0.0.1:14540", help="pymavlink URL of the flight controller (bench; default loopback: a lab sets its own, e.g. serial:/dev/ttyAMA0:921600 or udpin:<companion IP>:14540, see docs/px4_bridge.md)")
    ap.add_argument("--mocap-topic", default="/mocap/pose",
                    help="topic of the mocap rigid body, e.g. /vrpn_mocap/morpho/pose (docs/bring-your-own.md)")
    ap.add_argument("--mocap-upper-arm", nargs="?", const="/mocap/upper_arm", default=None, metavar="TOPIC",
                    help="measure the fold with a second rigid body on the upper arm (defined aligned with the "
                         "body at alpha = 0, like the main one), on TOPIC (default /mocap/upper_arm): the "
                         "state estimator publishes /morpho/fold/measured; in simulation the simulated mocap "
                         "publishes that body too")
    ap.add_argument("--mocap-convention", default="enu", choices=("enu", "ned", "yup"),
                    help="axes of the mocap world and body: enu (z up, FLU body: Vicon, Qualisys, Motive "
                         "streaming Z up), yup (OptiTrack Motive's default Y up: x north, y up, z east), "
                         "ned. In simulation the simulated mocap publishes in it too")
    ap.add_argument("--param", action="append", default=[], metavar="NODE:NAME=VALUE",
                    help="set one parameter of one node (repeatable; VALUE is YAML), e.g. "
                         "state_estimator:qos_overrides./mocap/pose.subscription.reliability=reliable or "
                         "state_estimator:mocap_message=mocap4r2_rigid_bodies; applied after the params "
                         "files and the runner's own settings. An unknown node exits 2 here, an unknown "
                         "parameter makes the node exit 2 naming it")
    ap.add_argument("--quiet", action="store_true", help="no progress lines")
    ap.add_argument("--container", action="store_true",
                    help="run px4_bridge, state_estimator, attitude_controller, position_controller and "
                         "trajectory_generator in one process with one executor (each still its own node "
                         "with its own parameters); logs in logs/container.log")
    ap.add_argument("--onboard-netns", metavar="NAME",
                    help="split deployment rehearsal (simulation, root): start the simulator, px4_bridge "
                         "and attitude_controller in network namespace NAME (the onboard computer); the "
                         "runner and the other nodes stay in this one (the ground station). DDS crosses "
                         "over UDP with static peers; see 'morpho netns --help' and docs/split-deployment.md")
    # fault injection (morpho_sim.faults, docs/failure-modes.md); times on --fault-clock
    ap.add_argument("--fault", action="append", default=[], metavar="SPEC",
                    help="inject a fault into the simulator (repeatable): KIND@START[:DURATION][,KEY=VALUE]..., "
                         "e.g. mocap_dropout@5:1.5, motor_loss@6,motor=0,loss=0.3, mavlink_cut@6:4 "
                         "(seconds on --fault-clock; kinds: morpho sim --help)")
    ap.add_argument("--fault-clock", choices=tuple(FAULT_CLOCK_ORIGINS), default="armed",
                    help="what fault and --kill times count from: the first arming (default), or the "
                         "trajectory generator's start (mission: a fault hits the same point of the path "
                         "however long the start took after arming, as in 'morpho sim')")
    ap.add_argument("--fault-file", action="append", default=[], type=Path, metavar="FILE",
                    help="inject the faults of a fault file (config/faults/*.yaml; repeatable)")
    ap.add_argument("--kill", action="append", default=[], metavar="NODE@T",
                    help="SIGKILL node NODE at T s of simulated time on --fault-clock, to test the "
                         "supervision (repeatable)")
    return ap


def _validate(args) -> tuple:
    """Load vehicle, world and mission up front: bad input exits 2 before anything starts."""
    from morpho_model.vehicle import load_vehicle
    from morpho_trajectory.mission import load_mission, save_mission
    from morpho_trajectory.trajectory import solve_mission

    cfg = config_dir()
    if not math.isfinite(args.speed) or not 0.1 <= args.speed <= 20.0:
        raise ConfigError("<command line>", "--speed", args.speed, "must be in [0.1, 20]")
    if not math.isfinite(args.margin) or not 0.0 <= args.margin <= 1.0:
        raise ConfigError("<command line>", "--margin", args.margin, "must be in [0, 1] m")
    if args.timeout is not None and not (math.isfinite(args.timeout) and args.timeout > 0.0):
        raise ConfigError("<command line>", "--timeout", args.timeout, "must be a positive number of seconds")
    if args.out is not None and args.out.exists() and not args.out.is_dir():
        raise ConfigError("<command line>", "--out", str(args.out), "exists and is not a directory")
    if not math.isfinite(args.max_error) or args.max_error <= 0.0:
        raise ConfigError("<command line>", "--max-error", args.max_error, "must be a positive number of metres")
    from morpho_sim.uart_link import parse_link_spec
    try:
        args.link = parse_link_spec(args.link).text
    except ValueError as exc:
        raise ConfigError("<command line>", "--link", args.link, str(exc)) from None
    if args.px4_version is None:
        args.px4_version = "1.15" if args.strict_px4 else "1.13"
    if args.strict_px4 and args.bench:
        raise ConfigError("<command line>", "--strict-px4", True, "simulation only: with --bench the real PX4 "
                          "answers (rehearse the bench against `sim` with strict_px4:=true)")
    if args.strict_px4 and args.px4_version == "1.13":
        raise ConfigError("<command line>", "--px4-version", args.px4_version, "--strict-px4 follows PX4 "
                          "v1.14+'s commander: use 1.14, 1.15 or 1.16")
    if args.bench and args.link != "udp":
        raise ConfigError("<command line>", "--link", args.link, "simulation only: on the bench the link is "
                          "the real one (--fcu-url, e.g. serial:/dev/ttyAMA0:921600)")
    if args.onboard_netns is not None:
        args.split_peers = _split_peers(args)
    vehicle = load_vehicle(args.vehicle)
    world = None
    if args.mission is None and args.world is None:
        args.world = cfg / "worlds" / "gap_course.yaml"
    if args.world is not None:
        from morpho_trajectory.world import load_world

        world = load_world(args.world)
    if args.mission is not None:
        mission = load_mission(args.mission)
    else:
        from morpho_trajectory.planner import plan

        mission = plan(world, vehicle, margin_m=args.margin)
    traj = solve_mission(mission, vehicle)
    # user-given waypoint times can ask for more thrust, tilt, speed or fold rate than the
    # vehicle has: refused here (InfeasibleTrajectory names the segment and the limit)
    from morpho_trajectory.feasibility import check_feasibility

    check_feasibility(traj, vehicle)
    return cfg, vehicle, world, mission, traj, save_mission


def _split_peers(args) -> dict:
    """--onboard-netns: check it can work and return each side's IPv4 addresses."""
    from . import netns

    name = args.onboard_netns
    bad = lambda why: ConfigError("<command line>", "--onboard-netns", name, why)  # noqa: E731
    if args.bench:
        raise bad("a namespace split rehearses the deployment in simulation (not with --bench: "
                  "on real hosts set ROS_STATIC_PEERS on each side yourself)")
    if not netns.valid_name(name) or not netns.exists(name):
        raise bad("no such network namespace (ip netns list; 'morpho netns up' creates one)")
    try:
        netns.check_usable()
        onboard, ground = netns.ipv4_addresses(name), netns.ipv4_addresses(None)
    except netns.NetnsError as exc:
        raise bad(str(exc)) from None
    if netns.same_netns(os.getpid(), name):
        raise bad("the runner itself runs in that namespace: start it in the ground-station namespace "
                  "(e.g. ip netns exec morpho_ground morpho run --onboard-netns morpho_onboard)")
    if not onboard:
        raise bad("the namespace has no IPv4 address to reach it by")
    if not ground:
        raise bad("this (ground) namespace has no IPv4 address the onboard side could reach")
    return {"onboard": onboard, "ground": ground}


class Runner:
    def __init__(self, args, cfg, vehicle, world, mission, traj, save_mission):
        self.args, self.cfg, self.vehicle, self.world = args, cfg, vehicle, world
        self.mission, self.traj = mission, traj
        stamp = datetime.now().strftime("%Y%m%d-%H%M%S")
        self.run_dir = Path(args.out) if args.out else Path("runs") / stamp
        if self.run_dir.exists() and any(self.run_dir.iterdir()):
            raise ConfigError("<command line>", "--out", str(self.run_dir), "exists and is not empty")
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        self.mission_path = save_mission(mission, self.run_dir / "mission.yaml",
                                         header=f"flown by morpho run ({mission.source})")
        self.procs: list[Process] = []
        self.events: list[str] = []
        self.state = {"px4": {}, "traj": {}, "sim": {}, "odom": None, "alpha": 0.0}
        self.crashed: str | None = None
        self.flying = False
        self.failure: str | None = None
        self.interrupted = False
        self.interrupt_requested = False
        self.split = getattr(args, "split_peers", None)     # --onboard-netns: peer addresses

    def log(self, msg: str) -> None:
        line = f"[morpho run] {msg}"
        self.events.append(line)
        print(line, flush=True)

    # --- environment and ROS side of the runner ------------------------------------------

    def make_env(self) -> dict:
        env = dict(os.environ)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST" if not self.args.bench else env.get(
            "ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env.setdefault("ROS_DOMAIN_ID", str(random.randint(1, 100)))
        env["ROS_LOG_DIR"] = str((self.run_dir / "logs" / "ros").resolve())
        env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
        env["PYTHONUNBUFFERED"] = "1"
        env["MORPHO_CONFIG_DIR"] = str(self.cfg)
        env = with_profile(env, self.cfg)   # 20 ms reliable heartbeats (config/dds), unless the user has a profile
        keys = ["ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_DOMAIN_ID", "ROS_LOG_DIR", "AMENT_PREFIX_PATH"]
        keys += [k for k in USER_VARS if k in env]
        if self.split:
            from .netns import dds_env

            # the ground side (this runner and its nodes) reaches the onboard side, and back
            self.onboard_env = dict(env, **dds_env(self.split["ground"]))
            env.update(dds_env(self.split["onboard"]))
            keys += ["ROS_STATIC_PEERS", "FASTDDS_BUILTIN_TRANSPORTS"]
        os.environ.update({k: env[k] for k in keys})
        return env

    def start_ros(self) -> None:
        import rclpy
        from rclpy.parameter import Parameter

        from morpho_msgs_py.node_params import make_executor

        from .recorder import DEFAULT_PATTERNS, BagRecorder
        from .watch import GraphWatch

        from rclpy.signals import SignalHandlerOptions

        # The runner handles Ctrl-C itself (land, then stop the nodes in order): rclpy's own
        # handler would invalidate the context first.
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        self.rclpy = rclpy
        self.node = rclpy.create_node("morpho_runner", parameter_overrides=[
            Parameter("use_sim_time", value=not self.args.bench)])
        self.executor = make_executor()          # the nodes' executor (EventsExecutor by default)
        self.executor.add_node(self.node)
        # the bench's mocap topic (e.g. /vrpn_mocap/morpho/pose) is recorded too
        self.recorder = BagRecorder(self.node, self.run_dir / "bag",
                                    patterns=tuple(dict.fromkeys(DEFAULT_PATTERNS + (self.args.mocap_topic,))),
                                    vehicle=self.vehicle)
        self.watch = GraphWatch(self.node, self.state, self.recorder, on_level_change=self.on_level_change)
        from .flight_checks import AttitudeWatch

        self.attitude_watch = AttitudeWatch()

    def on_level_change(self, node: str, old: str | None, new: str, message: str) -> None:
        """A node's /diagnostics level changed: worth a line while flying, into or out of
        WARN or ERROR (before take-off every node passes through STALE and WARN on its way up)."""
        if self.flying and ({old, new} & {"warn", "error"}):
            self.log(f"diagnostics: {node} {old or '-'} -> {new.upper()}: {message}")

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.02, max(0.0, deadline - time.monotonic())))
            if self.interrupt_requested and not self.interrupted:
                self.interrupted = True
                raise KeyboardInterrupt

    # --- processes -----------------------------------------------------------------------

    def check_processes(self) -> None:
        for p in self.procs:
            if not p.alive() and not p.spec.essential:
                if not getattr(p, "exit_logged", False):
                    p.exit_logged = True
                    self.log(f"{p.spec.name} exited (code {p.proc.returncode}); the flight goes on without it; "
                             f"last lines of {p.log_path}:\n{p.tail()}")
                continue
            if not p.alive() and p.proc.returncode == EXIT_BAD_INPUT:
                raise RunFailure(f"node '{p.spec.name}' refused its configuration: {p.error_line()}",
                                 code=EXIT_BAD_INPUT)
            if not p.alive():
                raise RunFailure(f"node '{p.spec.name}' exited with code {p.proc.returncode}; "
                                 f"last lines of {p.log_path}:\n{p.tail()}")
        now = time.monotonic()
        # in simulation a topic is silent only when it is silent in simulated time too: the
        # lockstep simulator slows simulated time on a busy machine, and a 1 s mocap dropout
        # may then last 3 s of wall time (on the split rehearsal the clock itself comes
        # from the onboard side, so wall time alone decides there)
        sim_now = self.clock_s() if not (self.args.bench or self.split) else None
        sim_seen = self.state.get("sim_rx_wall")
        if sim_now is not None and sim_seen is not None and now - sim_seen > 5.0 * self.silence_s:
            raise RunFailure(f"the simulator does not respond: no /morpho/sim/status for {now - sim_seen:.1f} s "
                             f"of wall time; last lines of its log:\n{self.procs[0].tail()}")
        for p, member in ((p, m) for p in self.procs for m in p.members):
            topic = member.watch_topic
            last = self.recorder.last_rx_wall.get(topic) if topic else None
            if last is not None and sim_now is not None:
                sim_age = sim_now - self.recorder.last_rx_ns.get(topic, 0) * 1e-9
                # an injected mocap dropout silences the mocap, the odometry and the attitude setpoints
                excused = self._dropout_s if topic in MOCAP_DEPENDENT + (self.args.mocap_topic,) else 0.0
                if sim_age <= self.silence_s + excused:
                    continue
            if last is not None and now - last > self.silence_s:
                cause = ""
                # a ground node falls silent too when the onboard side goes (it carries /clock):
                # the onboard side is the cause whichever silence is seen first
                silent = self.onboard_unreachable()
                if silent is not None:
                    onboard = ", ".join(q.spec.name for q in self.procs if q.spec.host == "onboard")
                    raise RunFailure(
                        f"onboard side unreachable: nothing from any onboard node ({onboard}) for {silent:.1f} s "
                        f"while their processes run: the link between the ground station and network namespace "
                        f"'{self.args.onboard_netns}' is down (node '{p.spec.name}' stopped publishing {topic})")
                px4 = self.state["px4"]
                link_down = p.spec.name == "px4_bridge" and (px4.get("link") in ("lost", "never") or float(
                    px4.get("heartbeat_age_s", 0.0) or 0.0) > 1.0)
                status_age = now - (self.recorder.last_rx_wall.get("/morpho/px4/status") or 0.0)
                if link_down and not self.flying and status_age < self.silence_s:
                    # the bridge is alive and says why: on the ground a lost link is the
                    # operator's to fix (a cable, a reboot); nothing flies without it
                    if not getattr(self, "_link_wait_logged", False):
                        self._link_wait_logged = True
                        self.log("MAVLink link to the flight controller lost while disarmed: waiting for it")
                    continue
                if link_down:
                    cause = (f"; the bridge hears no HEARTBEAT from the flight controller "
                             f"(link {px4.get('link', '?')}, {px4.get('heartbeat_age_s', '?')} s): MAVLink link lost")
                where = "" if member is p.spec else f" (in process '{p.spec.name}')"
                raise RunFailure(f"node '{member.name}'{where} stopped publishing {topic} "
                                 f"({now - last:.1f} s of silence){cause}; last lines of {p.log_path}:\n{p.tail()}")

    def wait_ready(self, p: Process, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.spin(0.05)
            if not p.alive() and not p.spec.essential:
                self.check_processes()      # logs it once; the run goes on without it
                return
            if not p.alive() and p.proc.returncode == EXIT_BAD_INPUT:
                raise RunFailure(f"node '{p.spec.name}' refused its configuration: {p.error_line()}",
                                 code=EXIT_BAD_INPUT)
            if not p.alive():
                raise RunFailure(f"node '{p.spec.name}' exited during start-up (code {p.proc.returncode}); "
                                 f"last lines of {p.log_path}:\n{p.tail()}")
            waiting = [m for m in p.members if m.ready_topic and self.node.count_publishers(m.ready_topic) == 0]
            if not waiting:
                return
        raise RunFailure(f"node '{waiting[0].name}' not ready after {timeout:.0f} s (no publisher on "
                         f"{waiting[0].ready_topic}); last lines of {p.log_path}:\n{p.tail()}")

    def start_graph(self, env: dict) -> None:
        ports = {"px4": _free_udp_port(), "onboard": _free_udp_port()}
        if self.split:
            self.log(f"split deployment: onboard nodes in network namespace '{self.args.onboard_netns}' "
                     f"({', '.join(self.split['onboard'])}), ground nodes here ({', '.join(self.split['ground'])}); "
                     f"DDS over UDP with static peers")
        specs = build_specs(self.args, self.run_dir, self.cfg, self.mission_path, ports)
        if getattr(self.args, "container", False):
            members = [s for s in specs if s.module in NODE_CLASSES]
            self.log("onboard nodes in one container process: " + ", ".join(m.name for m in members))
            for spec in [s for s in specs if s.module not in NODE_CLASSES]:
                self.log(f"starting {spec.name}")
                p = Process(spec, self.run_dir, env, use_sim_time=not self.args.bench)
                self.procs.append(p)
                self.wait_ready(p, timeout=45.0)
            box = NodeSpec("container", "morpho_bringup.container", None)
            p = Process(box, self.run_dir, env, use_sim_time=not self.args.bench, members=members)
            self.procs.append(p)
            self.wait_ready(p, timeout=60.0)
            specs = []
        for spec in specs:
            onboard = bool(self.split) and spec.host == "onboard"
            self.log(f"starting {spec.name}" + (" (onboard)" if onboard else ""))
            if onboard:
                from .netns import exec_prefix, same_netns

                p = Process(spec, self.run_dir, self.onboard_env, use_sim_time=not self.args.bench,
                            prefix=exec_prefix(self.args.onboard_netns))
                self.procs.append(p)
                self._check_in_netns(p, same_netns)
            else:
                p = Process(spec, self.run_dir, env, use_sim_time=not self.args.bench)
                self.procs.append(p)
            t_start = time.monotonic()
            self.wait_ready(p, timeout=45.0)
            if self.split:
                self.log(f"{spec.name} discovered after {time.monotonic() - t_start:.2f} s")
        self.log("all nodes up; waiting for the MAVLink link")
        deadline = time.monotonic() + 30.0
        while self.state["px4"].get("link") != "up":
            self.spin(0.1)
            self.check_processes()
            if time.monotonic() > deadline:
                raise RunFailure("no MAVLink heartbeat from the flight controller within 30 s "
                                 f"(px4 status: {self.state['px4'] or 'none'})")
        self.log("MAVLink heartbeat seen" + ("" if self.args.bench else "; the bridge arms and enters OFFBOARD"))

    def _check_in_netns(self, p: Process, same_netns) -> None:
        """The process really is in the onboard namespace (``ip netns exec`` execs in place)."""
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            if same_netns(p.proc.pid, self.args.onboard_netns):
                self.log(f"{p.spec.name} (pid {p.proc.pid}) runs in network namespace '{self.args.onboard_netns}'")
                return
            if not p.alive():
                break
            time.sleep(0.02)
        raise RunFailure(f"node '{p.spec.name}' did not start in network namespace "
                         f"'{self.args.onboard_netns}'; last lines of {p.log_path}:\n{p.tail()}")

    def onboard_unreachable(self) -> float | None:
        """Split deployment: seconds since the ground last heard any onboard node, if that is
        long enough to call the onboard side unreachable as a whole; else (or not split) None.
        All onboard topics stop together when the link goes; the first one to pass
        ``silence_s`` is checked while the others are a few ms behind it, hence the 0.5 s of
        slack (one node that still publishes means it is not the link)."""
        if not self.split:
            return None
        topics = [p.spec.watch_topic for p in self.procs if p.spec.host == "onboard" and p.spec.watch_topic]
        last = [t for t in map(self.recorder.last_rx_wall.get, topics + ["/morpho/px4/status"]) if t is not None]
        silent = time.monotonic() - max(last) if last else None
        return silent if silent is not None and silent > self.silence_s - 0.5 else None

    # --- the flight ----------------------------------------------------------------------

    def clock_s(self) -> float:
        """The runner's ROS time: simulated time in simulation, wall time on the bench."""
        return self.node.get_clock().now().nanoseconds * 1e-9

    def check_vehicle(self) -> None:
        """A crash (reported by the simulator) or an upside-down vehicle ends the run at once."""
        from .flight_checks import sim_crash

        why = sim_crash(self.state["sim"])
        o = self.state["odom"]
        if why is None and o is not None:
            why = self.attitude_watch.update(o.t, o.quat_xyzw, self.state["px4"].get("armed") == "true")
        if why is not None:
            self.crashed = why
            raise RunFailure(why)

    def fly(self) -> None:
        duration = self.traj.duration_s + 10.0
        # lockstep: a slow machine slows simulated time, so the wall limit is generous; the
        # runner's own checks (crash, node silence) end a failed run long before it
        wall_limit = self.args.timeout or (duration / self.args.speed * 6.0 + 120.0)
        t0 = time.monotonic()
        last_print = 0.0
        complete_at = None
        while True:
            self.spin(0.05)
            self.check_processes()
            self.check_vehicle()
            self.kill_due()
            px4, traj = self.state["px4"], self.state["traj"]
            if px4.get("armed") == "true" and not self.flying:
                self.flying = True
                self.log(f"armed (mode {px4.get('mode', '?')})")
            if self.flying and px4.get("armed") == "false" and complete_at is None:
                # a failsafe landed it (PX4's LAND, the safe descent, the mission's landing)
                raise RunFailure(f"the vehicle landed and disarmed before the mission completed (PX4 mode "
                                 f"{px4.get('mode', '?')}, trajectory {traj.get('state', 'no status')})")
            if traj.get("state") == "complete" and complete_at is None:
                complete_at = self.clock_s()
                self.log("mission complete")
            if complete_at is not None and self.clock_s() - complete_at > 1.0:   # 1 s of hold, recorded
                return
            if not self.args.quiet and time.monotonic() - last_print > 2.0:
                last_print = time.monotonic()
                self.progress()
            if time.monotonic() - t0 > wall_limit:
                raise RunFailure(f"mission not complete after {wall_limit:.0f} s wall time "
                                 f"(trajectory: {traj.get('state', 'no status')})")

    def kill_due(self) -> None:
        """--kill NODE@T: SIGKILL the node once T s of (simulated) time have passed on the fault
        clock (since arming, or since the mission's start with --fault-clock mission)."""
        kills = getattr(self, "_kills", None)
        if kills is None:
            schedule = getattr(self.args, "fault_schedule", None)
            kills = self._kills = list(schedule.node_kills()) if schedule else []
        if not kills or not self.flying:
            return
        now = self.node.get_clock().now().nanoseconds * 1e-9
        clock = self.args.fault_clock
        if getattr(self, "_fault_clock_s", None) is None:
            self._fault_clock_s = now if clock == "armed" else self.state.get("mission_epoch_s")
            if self._fault_clock_s is None:
                return
        for name, t_kill in list(kills):
            if now - self._fault_clock_s < t_kill:
                continue
            kills.remove((name, t_kill))
            for p in self.procs:
                if p.spec.name == name and p.alive():
                    self.log(f"fault injection: killing node '{name}' (SIGKILL) at "
                             f"{now - self._fault_clock_s:.2f} s after {FAULT_CLOCK_ORIGINS[clock]}")
                    try:
                        os.killpg(p.proc.pid, signal.SIGKILL)
                    except ProcessLookupError:
                        pass

    def progress(self) -> None:
        o, traj, px4 = self.state["odom"], self.state["traj"], self.state["px4"]
        pos = "(no odometry)" if o is None else "pos_ned (%.2f, %.2f, %.2f)" % tuple(o.pos_ned)
        prog = traj.get("progress")
        prog = f"{100 * float(prog):5.1f} %" if prog else "  -   "
        rtf = self.state["sim"].get("rtf_recent")
        rtf = f"  x{float(rtf):.2f} real time" if rtf not in (None, "", "nan") else ""
        print(f"  t {self.node.get_clock().now().nanoseconds * 1e-9:7.2f} s  {traj.get('state', 'waiting'):9s} "
              f"{prog}  {pos}  alpha {self.state['alpha']:.2f}  {px4.get('mode', '?')}"
              f"{' armed' if px4.get('armed') == 'true' else ''}{rtf}", flush=True)

    def land(self) -> None:
        if not self.flying:
            return
        from std_srvs.srv import Trigger

        silent = self.onboard_unreachable()
        if silent is not None:
            # the ground cannot command anything: the onboard failsafe (the attitude
            # controller's damped descent) has to bring the vehicle down on its own
            grace = 15.0 / self.args.speed + 3.0
            self.log(f"landing: the onboard side is out of reach ({silent:.1f} s of silence); leaving the "
                     f"vehicle {grace:.0f} s to its onboard failsafe before stopping the nodes")
            self.spin(grace)
            return
        self.log("landing")
        client = self.node.create_client(Trigger, "/morpho/px4/land")
        if client.wait_for_service(timeout_sec=2.0):
            future = client.call_async(Trigger.Request())
            deadline = time.monotonic() + 5.0
            while not future.done() and time.monotonic() < deadline:
                self.spin(0.05)
            if future.done() and future.result() is not None:
                self.log(f"land: {future.result().message}")
        # 20 s of (simulated) time to land, and at most 120 s of wall time however slow
        deadline, wall_deadline = self.clock_s() + 20.0, time.monotonic() + 120.0
        while (self.state["px4"].get("armed") == "true" and self.clock_s() < deadline
               and time.monotonic() < wall_deadline):
            self.spin(0.1)
            if any(not p.alive() for p in self.procs if p.spec.name in ("sim", "px4_bridge")):
                break
        self.log("disarmed" if self.state["px4"].get("armed") != "true" else "still armed after the land timeout")

    def shutdown(self) -> None:
        for p in reversed(self.procs):
            if p.spec.name in ("px4_bridge", "sim"):
                continue
            p.stop()
        for name in ("px4_bridge", "sim"):
            for p in self.procs:
                if p.spec.name == name:
                    p.stop()

    def finish(self) -> dict:
        from .flight_data import load_flight
        from .metrics import compute_metrics, truth_tracking

        counts = self.recorder.close()
        self.executor.shutdown()
        self.node.destroy_node()
        if self.rclpy.ok():
            self.rclpy.shutdown()
        flight = load_flight(self.run_dir / "bag")
        metrics = compute_metrics(flight, self.vehicle, self.world)
        metrics["recorder"] = {t: {"received": c.received, "written": c.written} for t, c in sorted(counts.items())}
        metrics["mission"] = {"source": str(self.mission.source), "duration_s": self.traj.duration_s,
                              "completed": self.state["traj"].get("state") == "complete" and not self.crashed}
        metrics["crash"] = self.crashed
        stats = self.run_dir / "sim_stats.json"
        if stats.exists():
            try:
                metrics["sim"] = json.loads(stats.read_text())
            except ValueError as exc:
                metrics["sim"] = {"error": f"unreadable {stats}: {exc}"}
        truth = (metrics.get("sim") or {}).pop("truth_t_pos_ned", None)      # stays in sim_stats.json only
        if truth is not None:      # the fuzz flight: what was injected, and what the vehicle truly did
            metrics["absurd"] = {"injected": metrics["sim"].pop("absurd_injected", {}),
                                 "kept_out_of_analysis": {t: i["injected"] for t, i in flight.topics.items()
                                                          if i.get("injected")},
                                 "true_tracking": truth_tracking(truth, flight.trajectory,
                                                                 *metrics["mission_window_s"])}
        metrics["link"] = link_load(metrics.get("sim"), self.args.link) if not self.args.bench else None
        metrics["controller"] = self.args.controller
        metrics["setpoint_mode"] = self.state["px4"].get("flying_mode") or self.args.setpoint_mode
        metrics["failure"] = self.failure
        (self.run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2))
        if not self.args.no_plots:
            from .plots import plot_flight

            metrics["plots"] = [str(p) for p in plot_flight(flight, self.run_dir / "plots", self.world)]
        return metrics

    def run(self) -> int:
        env = self.make_env()
        self.silence_s = max(2.0, 2.0 / self.args.speed)
        schedule = getattr(self.args, "fault_schedule", None)
        self._dropout_s = max([f.duration_s for f in schedule if f.kind == "mocap_dropout"] or [0.0]) \
            if schedule else 0.0
        self.log(f"run directory {self.run_dir} (ROS_DOMAIN_ID {env['ROS_DOMAIN_ID']})")
        if not self.args.bench:
            self.log(f"MAVLink link: {self.args.link}"
                     + (" (UART model on simulated time, docs/serial-link.md)" if self.args.link != "udp" else ""))
        previous = signal.signal(signal.SIGINT, self._on_sigint)
        code = EXIT_OK
        try:
            self.start_ros()
            self.start_graph(env)
            self.fly()
            self.land()
        except RunFailure as exc:
            self.failure = str(exc)
            self.log(f"FAILED: {exc}")
            code = exc.code
            self.land_quietly()
        except KeyboardInterrupt:
            self.interrupted = True
            self.failure = "interrupted by the operator"
            self.log("interrupted: landing and shutting down in order")
            self.land_quietly()
            code = EXIT_INTERRUPTED
        finally:
            signal.signal(signal.SIGINT, previous)
            self.shutdown()
        metrics = self.finish() if hasattr(self, "recorder") else {}
        return self.summarize(metrics, code)

    def land_quietly(self) -> None:
        if self.crashed:          # nothing left to land: stop at once
            return
        try:
            if all(p.alive() for p in self.procs if p.spec.name in ("sim", "px4_bridge")):
                self.land()
        except Exception as exc:  # the run already failed; report and go on shutting down
            self.log(f"land during failure handling did not complete: {exc}")

    def _on_sigint(self, signum, frame):
        # Only a flag: raising here could land inside an rclpy executor task.
        self.interrupt_requested = True

    def summarize(self, m: dict, code: int) -> int:
        tr = m.get("tracking", {})
        clear = (m.get("clearance") or {}).get("min_clearance_m")
        completed = m.get("mission", {}).get("completed", False)
        lines = [f"run directory: {self.run_dir}",
                 f"mission: {m.get('mission', {}).get('source', '?')} "
                 f"({'completed' if completed else 'NOT completed'})"]
        if tr.get("samples"):
            lines.append(f"tracking: RMSE xy {tr['rmse_xy_m']:.3f} m, z {tr['rmse_z_m']:.3f} m, "
                         f"max {tr['max_err_m']:.3f} m, {100 * tr['frac_within_0_1m']:.1f} % within 0.1 m")
        if clear is not None:
            lines.append(f"min clearance to the walls (real footprint): {1000 * clear:.1f} mm")
        lines.append(f"fold events: {len(m.get('fold_events', []))}")
        rates = m.get("loop_rates", {})
        if rates:
            lines.append("loop rates: " + ", ".join(f"{t.split('/')[-1] if t.count('/') < 3 else t.split('/')[-2]} "
                                                   f"{r['rate_hz']:.0f} Hz" for t, r in rates.items()))
        if code == EXIT_OK and not completed:
            code = EXIT_FAIL
        if code == EXIT_OK and clear is not None and clear <= 0.0:
            code = EXIT_FAIL
            lines.append("COLLISION: the footprint touched a wall")
        if code == EXIT_OK and (not tr.get("samples") or tr["max_err_m"] > self.args.max_error):
            code = EXIT_FAIL
            worst = "no tracking data" if not tr.get("samples") else f"{tr['max_err_m']:.3f} m"
            lines.append(f"TRACKING: max error {worst} exceeds --max-error {self.args.max_error} m")
            self.failure = self.failure or f"tracking error {worst} above {self.args.max_error} m"
        sim = m.get("sim") or {}
        if sim.get("rtf") is not None:
            lock = sim.get("lockstep")
            if not isinstance(lock, dict):
                lock_text = "lockstep off"
            else:
                kinds = [k for k, n in lock["answered"].items() if n]
                lat = "; ".join(f"{'IMU -> actuator setpoint' if k == 'imu' else 'pose -> attitude setpoint'} "
                                f"p50 {1e3 * lock['latency'][k]['p50_s']:.1f} ms, p99 "
                                f"{1e3 * lock['latency'][k]['p99_s']:.1f} ms" for k in kinds)
                lock_text = (f"lockstep on {' and '.join(kinds) or 'no'} samples ({lat or 'never answered'}), "
                             f"{lock['timeouts']} timeout(s) of {lock['timeout_s']:g} s")
            lines.append(f"real-time factor: {sim.get('rtf_since_arming', float('nan')):.2f} since arming, "
                         f"{sim['rtf']:.2f} overall (speed bound {sim.get('speed', '?')}); {lock_text}")
        absurd = m.get("absurd")
        if absurd:
            kept = sum(absurd["kept_out_of_analysis"].values())
            lines.append("absurd inputs injected: " + ", ".join(f"{k} {n}" for k, n in sorted(absurd["injected"].items()))
                         + f" ({kept} marked messages kept out of the tracking figures)")
            tt = absurd["true_tracking"]
            if tt.get("samples"):
                lines.append(f"true tracking (simulator): RMSE xy {tt['rmse_xy_m']:.3f} m, z {tt['rmse_z_m']:.3f} m, "
                             f"max {tt['max_err_m']:.3f} m")
        load = m.get("link")
        if load and load.get("model") == "serial":
            lines.append(link_load_text(load))
        lines.append("result: " + ("OK" if code == EXIT_OK else f"FAILED (exit {code})"
                                   + (f": {self.failure.splitlines()[0]}" if self.failure else "")))
        text = "\n".join(lines)
        (self.run_dir / "summary.txt").write_text(text + "\n")
        print(text, flush=True)
        return code


def link_load(sim: dict | None, spec: str) -> dict:
    """metrics.json ``link``: the link and, for a serial one, its load from the simulator's figures."""
    link = (sim or {}).get("link")
    if not isinstance(link, dict):
        return {"spec": spec, "model": "udp" if spec == "udp" else "missing"}
    ps = link["px4_streams"]
    out = {"spec": spec, "model": "serial", "wire_bytes_per_s": link["wire_bytes_per_s"],
           "px4_datarate_bytes_per_s": ps["px4_datarate_bytes_per_s"], "rate_mult": ps["rate_mult"],
           "rate_mult_min": ps["rate_mult_min"], "scaled_streams": ps["scaled_streams"]}
    for d in ("down", "up"):
        x = link[d]
        out[d] = {k: x[k] for k in ("bytes_per_s", "pct_of_wire", "dropped", "max_fill_bytes",
                                    "latency_mean_s", "latency_max_s")}
    return out


def link_load_text(load: dict) -> str:
    d, u = load["down"], load["up"]
    scaled = ", ".join(load["scaled_streams"]) or "none"
    return (f"link {load['spec']}: PX4 -> companion {d['bytes_per_s']:.0f} B/s ({d['pct_of_wire']:.1f} % of "
            f"{load['wire_bytes_per_s']:.0f} B/s), {d['dropped']} dropped; companion -> PX4 "
            f"{u['bytes_per_s']:.0f} B/s ({u['pct_of_wire']:.1f} %), {u['dropped']} dropped; PX4 rate_mult "
            f"{load['rate_mult']:.2f} (lowest {load['rate_mult_min']:.2f}), scaled streams: {scaled}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.bench and args.mission is None and args.world is None:
        print("morpho run: --bench needs --mission or --world", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.bench:
        args.speed = 1.0
        if "--px4-version" in (argv if argv is not None else sys.argv[1:]):
            print("morpho run: --px4-version is the simulated PX4's; with --bench the real one says "
                  "its version (AUTOPILOT_VERSION)", file=sys.stderr)
            return EXIT_BAD_INPUT
    args.start_ned = None
    try:
        cfg, vehicle, world, mission, traj, save = _validate(args)
    except (ConfigError, ValueError, FileNotFoundError) as exc:
        print(f"morpho run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    first = mission.waypoints[0].pos_ned
    args.start_ned = (float(first[0]), float(first[1]), 0.0)
    try:
        args.fault_schedule = _fault_schedule(args, cfg)
    except ConfigError as exc:
        print(f"morpho run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        runner = Runner(args, cfg, vehicle, world, mission, traj, save)
    except ConfigError as exc:
        print(f"morpho run: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.fault_schedule:                            # the injected faults, kept with the run
        from morpho_sim.faults import save_fault_file

        origin = FAULT_CLOCK_ORIGINS[args.fault_clock]
        args.faults_file = save_fault_file(args.fault_schedule, runner.run_dir / "faults.yaml",
                                           header=f"faults injected by morpho run (times after {origin}: "
                                                  f"--fault-clock {args.fault_clock})")
        runner.log(f"faults (times after {origin}): " + "; ".join(args.fault_schedule.specs))
    return runner.run()


def _fault_schedule(args, cfg):
    """--fault, --fault-file and --kill as one validated schedule (ConfigError on bad input)."""
    from morpho_sim.faults import schedule_from_cli

    schedule = schedule_from_cli(args.fault, args.fault_file, args.kill)
    if args.bench and schedule.without("node_kill"):
        raise ConfigError("<command line>", "--fault", schedule.without("node_kill").specs[0],
                          "fault injection needs the simulator (not with --bench)")
    names = [s.name for s in build_specs(args, Path("."), cfg, Path("mission.yaml"), {"px4": 0, "onboard": 0})]
    for node, _ in schedule.node_kills():
        if node not in names:
            raise ConfigError("<command line>", "--kill", node, f"no such node in this run (nodes: {names})")
    return schedule


if __name__ == "__main__":
    sys.exit(main())
