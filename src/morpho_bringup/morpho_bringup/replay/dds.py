"""DDS replay: the real node as a process, fed the recorded inputs one triggering sample at a time."""
from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from morpho_model.config import ConfigError

from .topics import ATT_SP, FOLD_SP, FOLD_STATE, IMU, MOCAP, MODULES, ODOM, PX4_STATUS, TRAJ_SP, WRENCH
from .compare import compare_output, DEFAULT_TOLERANCES, ReplayReport
from ..bags import read_topics
from .params import node_setup
from .models import controller_model
from .align import replay_controller
from .context import BagContext
from ..runner import NodeSpec, Process


# --------------------------------------------------------------------------------------------
# DDS: the real node as a process, fed the recorded inputs one triggering sample at a time
# --------------------------------------------------------------------------------------------

#: Consecutive triggering samples without the expected output after which a DDS replay
#: gives up (bounds its time).
MAX_SILENT_STEPS = 25
#: /clock is published (the triggering sample's stamp) at most this often, like the simulator's
#: 50 Hz: the node's outputs do not depend on it, only its watchdog timers do.
CLOCK_STEP_S = 0.02


def replay_dds(bag: str | Path, node: str, *, params_file=None, overrides: dict | None = None,
               tolerances: dict | None = None, t_range=None, timeout_s: float = 60.0,
               step_timeout_s: float = 0.5, ack_timeout_s: float = 1.0,
               log_path: str | Path | None = None) -> ReplayReport:
    """Run the real ``node`` process on the bag's inputs over DDS and compare its outputs.

    Supported for the controllers (position_controller, attitude_controller), which compute
    on arrival. The pure replay first decides, per triggering sample, which side inputs the
    node held; the harness then publishes those it has not published yet (the bag's CDR
    bytes), waits until the node has acknowledged them (reliable QoS, up to
    ``ack_timeout_s``: then they are in its reader queues, ahead of the sample), publishes
    the sample and waits for the node's answer (up to ``step_timeout_s``) before the next
    one: "as fast as the node keeps up". Integrators start at zero (a fresh process): use
    bags that start on the ground, before arming (the golden ``hover_a0`` bag does).

    Acknowledgements follow the writer's heartbeats, so this process and the node use the
    stack's Fast DDS profile (20 ms heartbeats, ``config/dds``); with Fast DDS's 3 s default
    a lost sample would hold back the inputs for seconds. Samples whose side inputs were not
    acknowledged in time are counted in the report's notes.
    """
    if node not in ("position_controller", "attitude_controller"):
        raise ConfigError("<command line>", "--node", node,
                          "DDS replay supports position_controller and attitude_controller")
    ctx = BagContext.for_bag(bag)
    overrides = dict(overrides or {})
    if node == "attitude_controller" and "controller" not in overrides and ctx.controller:
        overrides["controller"] = ctx.controller
    vehicle, params = node_setup(node, params_file, overrides)
    tol = dict(DEFAULT_TOLERANCES)
    tol.update(tolerances or {})
    model = controller_model(node, vehicle, params)
    messages = read_topics(bag, sorted(set(model.input_topics) | {model.output_topic}))
    plan = ReplayReport(node, str(bag), "core")
    steps = replay_controller(model, messages, tol, t_range=t_range, warm_start=False, report=plan).steps

    import rclpy
    from rclpy.duration import Duration
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.typesys import Stores, get_typestore
    from rosgraph_msgs.msg import Clock

    from morpho_msgs_py.convert import sec_to_stamp
    from morpho_msgs_py.qos import publisher, qos_for

    from ..dds_profile import apply_to_this_process
    from ..recorder import message_class

    report = ReplayReport(node, str(bag), "dds")
    recorded = len(messages[model.output_topic])
    compared = sum(1 for s in steps if s.record is not None)
    report.outputs[model.output_topic] = {"recorded": recorded, "compared": compared,
                                          "skipped": recorded - compared, "missing": 0}
    typestore = get_typestore(Stores.ROS2_JAZZY)
    pfile = params_file
    if pfile is None:
        from morpho_model.paths import config_dir

        cand = config_dir() / "params" / f"{node}.yaml"
        pfile = cand if cand.exists() else None
    apply_to_this_process()   # this harness (if it has no DDS participant yet) and the node below
    env = dict(os.environ)
    # a private DDS domain: no other test's (or a leftover) node on these topics
    import random

    domain = random.Random().randint(150, 230)
    env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    env["PYTHONUNBUFFERED"] = "1"
    # the runner's process: the same command line, log (first line: the command) and stop
    spec = NodeSpec(node, MODULES[node], str(pfile) if pfile is not None else None,
                    {**overrides, "use_sim_time": True})
    log_dir = tempfile.TemporaryDirectory(prefix="morpho_replay_") if log_path is None else None
    proc = Process(spec, Path("."), env, use_sim_time=True,
                   log_path=Path(log_path) if log_path is not None else Path(log_dir.name) / f"{node}.log")
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    rnode = rclpy.create_node("morpho_replay_harness", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(rnode)
    got: list[bytes] = []
    trigger_recs = messages[model.trigger_topic]
    try:
        pubs = {t: rnode.create_publisher(message_class(messages[t][0].msgtype if messages[t] else
                                                        _TOPIC_TYPES[t]), t, qos_for(t))
                for t in model.input_topics}
        clock_pub = publisher(rnode, Clock, "/clock")
        sub_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
        out_cls = message_class(_TOPIC_TYPES[model.output_topic])
        rnode.create_subscription(out_cls, model.output_topic, lambda data: got.append(data), sub_qos, raw=True)

        def spin(seconds):
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=min(0.002, max(0.0, end - time.monotonic())))

        def alive(during):
            if not proc.alive():
                raise RuntimeError(f"{node} exited with code {proc.proc.returncode} during {during}: "
                                   f"{proc.error_line()}")

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            spin(0.05)
            alive("start-up")
            if (all(p.get_subscription_count() > 0 for p in pubs.values()) and clock_pub.get_subscription_count() > 0
                    and rnode.count_publishers(model.output_topic) > 0):
                break
        else:
            raise RuntimeError(f"{node} did not match the harness's topics within {timeout_s:.0f} s")
        spin(0.2)
        side = {t: messages.get(t, []) for t in model.side_topics}
        # the node starts with the newest side input of each topic the first sample met
        ptrs = {t: max(0, i) for t, i in zip(model.side_topics, steps[0].used)} if steps else {}
        silent = 0
        clock_t = -math.inf
        unacked: list[float] = []       # stamps of samples whose side inputs were not acknowledged
        ack_waits: list[float] = []
        for step in steps:
            trig = trigger_recs[step.trigger]
            sent = []
            for t, newest in zip(model.side_topics, step.used):
                for i in range(ptrs[t], newest + 1):     # in order, up to the one the node had seen
                    pubs[t].publish(side[t][i].raw)
                    sent.append(t)
                ptrs[t] = max(ptrs[t], newest + 1)
            if trig.stamp - clock_t >= CLOCK_STEP_S:     # the watchdogs' clock: never ahead of the samples
                clock_t = trig.stamp
                clock_pub.publish(Clock(clock=sec_to_stamp(clock_t)))
            # acknowledged: the side inputs sit in the node's reader queues before the sample
            t_sent = time.monotonic()
            pending = set(sent)
            while pending and time.monotonic() < t_sent + ack_timeout_s:
                pending = {t for t in pending if not pubs[t].wait_for_all_acked(Duration(seconds=0))}
                if pending:
                    executor.spin_once(timeout_sec=0.0005)
            if sent:
                ack_waits.append(time.monotonic() - t_sent)
            if pending:
                unacked.append(trig.stamp)
            before = len(got)
            pubs[model.trigger_topic].publish(trig.raw)
            end = time.monotonic() + (step_timeout_s if step.produced else 0.0)
            while len(got) == before and time.monotonic() < end:
                executor.spin_once(timeout_sec=0.001)
                alive("the replay")
            if step.produced:
                silent = silent + 1 if len(got) == before else 0
            if silent >= MAX_SILENT_STEPS:   # bounded: a node that stopped answering ends the replay
                raise RuntimeError(f"{node} answered none of {silent} samples in a row "
                                   f"(t = {trig.stamp:.3f} s); see its log")
        spin(0.1)
    finally:
        executor.shutdown()
        rnode.destroy_node()
        rclpy.shutdown(context=context)
        proc.stop()
        if log_dir is not None:
            log_dir.cleanup()
    answers: dict[int, list] = {}     # stamp (ns) -> the node's outputs of that stamp, in order
    for raw in got:
        msg = typestore.deserialize_cdr(raw, _TOPIC_TYPES[model.output_topic])
        answers.setdefault(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec, []).append(
            model.decode_output(msg))
    taken: dict[int, int] = {}
    for step in steps:
        ns = trigger_recs[step.trigger].stamp_ns
        k = taken.get(ns, 0)
        if step.produced:
            taken[ns] = k + 1
        if step.record is None:
            continue
        mine = answers.get(ns, [])
        out = mine[k] if step.produced and k < len(mine) else None
        report.add(compare_output(model.output_topic, step.record.stamp, model.decode_output(step.record.msg),
                                  out, tol))
    report.alignment = dict(plan.alignment)
    if ack_waits:
        report.notes.append(f"side-input acknowledgement: median {1e3 * float(np.median(ack_waits)):.1f} ms, "
                            f"max {1e3 * max(ack_waits):.1f} ms over {len(ack_waits)} samples")
    if unacked:
        report.notes.append(f"side inputs of {len(unacked)} samples were not acknowledged by the node within "
                            f"{ack_timeout_s:g} s (first at t = {unacked[0]:.3f} s): the node may have "
                            "answered those samples without them; is a Fast DDS profile with a 3 s "
                            f"heartbeat in use ({os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE', 'none')})?")
    report.notes.append(f"node process: {' '.join(proc.args[2:])}")
    return report


_TOPIC_TYPES = {
    ODOM: "nav_msgs/msg/Odometry", TRAJ_SP: "trajectory_msgs/msg/MultiDOFJointTrajectory",
    ATT_SP: "trajectory_msgs/msg/MultiDOFJointTrajectory", WRENCH: "geometry_msgs/msg/WrenchStamped",
    IMU: "sensor_msgs/msg/Imu", FOLD_STATE: "sensor_msgs/msg/JointState", FOLD_SP: "sensor_msgs/msg/JointState",
    PX4_STATUS: "diagnostic_msgs/msg/DiagnosticArray", MOCAP: "geometry_msgs/msg/PoseStamped",
}
