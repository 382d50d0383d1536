"""The whole node graph in flight: CPU per process, real-time factor, latency on the wire.

Two flights of `morpho run` (the simulator in lockstep with the stack, every node in its
own process, exactly as a user flies it), then the bare rclpy hop as the anchor, all in
the same run of this script:

* Flight A: the gap course (the default world of `morpho run`) at speed 1 in
  actuator_control mode. Every process of the run (the runner and its children, found
  through the /proc parent tree) is sampled for utime + stime (/proc/<pid>/stat) over the
  armed flight (from the runner's "armed" line to its "mission complete" line): CPU per
  process in % of one core, the total (goal <= 100 %) and the five onboard nodes' sum
  (px4_bridge, state_estimator, attitude_controller, position_controller,
  trajectory_generator; goal <= 60 %). From <run>/sim_stats.json: the real-time factor
  since arming, lockstep timeouts and IMU -> actuator setpoint latency (HIGHRES_IMU sent
  on UDP -> SET_ACTUATOR_CONTROL_TARGET carrying its time_usec received on UDP) with the
  number of cycles.
* Flight B: take off to 1 m and hold (default 90 s: >= 10,000 mocap cycles at 120 Hz) in
  attitude mode: pose -> MAVLink setpoint latency (/mocap/pose published ->
  SET_ATTITUDE_TARGET carrying its stamp received on UDP) from sim_stats.json, and the
  missed control periods of the hold: poses whose stamp no attitude setpoint in the bag
  answers plus lockstep timeouts (from /morpho/sim/status in the bag) during the hold; the
  simulator's whole-run counters are printed too (they include the take-off, the landing
  and the shutdown, where the stopped controllers leave samples unanswered).
* The bare rclpy hop (bench_executors.bare_hop: 250 Hz Imu -> a node publishing a
  WrenchStamped on arrival -> back, two processes) with the EventsExecutor and the
  SingleThreadedExecutor: what one hop costs on this machine, right now.

Nothing is asserted; every figure line is printed, with the load average (the machine may
be shared). Exit 1 if a flight or the hop failed (its summary is printed).

    .venv/bin/python bench/bench_graph.py            # full: about 6 minutes
    .venv/bin/python bench/bench_graph.py --quick    # short flights, 3 s hop: about 2 minutes
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(131 + os.getpid() % 30))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_graph_ros_"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

CLK_TCK = os.sysconf("SC_CLK_TCK")
ONBOARD = ("px4_bridge", "state_estimator", "attitude_controller", "position_controller", "trajectory_generator")
GOAL_TOTAL_PCT, GOAL_ONBOARD_PCT = 100.0, 60.0
MOCAP_HZ = 120.0
MIN_MOCAP_CYCLES = 10_000

HOVER_MISSION = """# bench_graph: take off to 1 m (the trajectory node prepends the take-off) and hold {hold:g} s
order: snap
description: "bench_graph hover: hold at 1.0 m for {hold:g} s"
alpha: 0.0
waypoints:
  - {{t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0}}
  - {{t: {hold:.1f}, pos: [0.0, 0.0, -1.0]}}
"""


class Interrupted(Exception):
    """SIGTERM (or SIGINT) to this bench: stop the flight, reap, report what there is."""


def load() -> str:
    one, five, fifteen = os.getloadavg()
    return f"load average {one:.2f} {five:.2f} {fifteen:.2f} (1/5/15 min, {os.cpu_count()} cores)"


def fmt(x, spec=".2f") -> str:
    return "nan" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


# ----------------------------------------------------------------------------- /proc

def _stat(pid: int):
    """(ppid, starttime, utime + stime [s]) of ``pid``, or None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            s = f.read()
    except OSError:
        return None
    fields = s[s.rindex(")") + 2:].split()         # fields[0] is field 3 (state)
    return int(fields[1]), int(fields[19]), (int(fields[11]) + int(fields[12])) / CLK_TCK


def _name(pid: int) -> str:
    """A node's name from its command line (``python -m pkg.x_node`` -> x); the runner is 'runner'."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return f"pid {pid}"
    argv = [a.decode(errors="replace") for a in argv if a]
    if "-m" in argv[:-1]:
        module = argv[argv.index("-m") + 1]
        if module == "morpho_bringup.cli":
            return "runner"
        leaf = module.rsplit(".", 1)[-1]
        return leaf[:-5] if leaf.endswith("_node") else leaf
    return Path(argv[0]).name if argv else f"pid {pid}"


def process_tree(root: int) -> dict:
    """{pid: (starttime, cpu_s)} of ``root`` and all its descendants."""
    stats = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            st = _stat(int(entry))
            if st is not None:
                stats[int(entry)] = st
    children: dict = {}
    for pid, (ppid, _, _) in stats.items():
        children.setdefault(ppid, []).append(pid)
    out, todo = {}, [root]
    while todo:
        pid = todo.pop()
        if pid in stats and pid not in out:
            out[pid] = stats[pid][1:]
            todo += children.get(pid, [])
    return out


# ----------------------------------------------------------------------------- one flight

class Flight:
    """One `morpho run` as a subprocess, its processes' CPU sampled over the armed flight."""

    ARMED = re.compile(r"\[morpho run\] armed\b")
    COMPLETE = re.compile(r"\[morpho run\] mission complete")

    def __init__(self, label: str, run_dir: Path, extra: list[str]):
        self.label, self.run_dir, self.extra = label, run_dir, extra
        self.lines: list[str] = []
        self.lock = threading.Lock()
        self.procs: dict = {}           # (pid, starttime) -> {"name", "base", "last"}
        self.t_armed = self.t_complete = self.t_last = None
        self.proc: subprocess.Popen | None = None
        self.rc: int | None = None
        self.wall_s = 0.0
        self.t0 = None
        self.marks: dict = {}           # "armed" / "mission complete" -> s since the start

    # -- sampling
    def _sample(self, phase: str) -> None:
        """Read every process of the run; ``phase``: 'armed' (the window starts), 'during',
        'complete' (the window ends) or 'track' (only remember the processes, for reaping)."""
        now = time.monotonic()
        tree = process_tree(self.proc.pid)
        with self.lock:
            for pid, (start, cpu) in tree.items():
                key = (pid, start)
                p = self.procs.get(key)
                if p is None:
                    p = self.procs[key] = {"name": _name(pid), "base": None, "last": cpu}
                    if phase == "during":          # started inside the window: all of its CPU counts
                        p["base"] = 0.0
                if phase == "track" or (self.t_complete is not None and phase != "complete"):
                    continue
                if phase == "armed":
                    p["base"] = cpu
                if p["base"] is not None:
                    p["last"] = cpu
            if phase == "armed":
                self.t_armed = now
            elif phase == "complete":
                self.t_complete = now
            elif phase == "during":
                self.t_last = now

    def _read(self) -> None:
        for line in self.proc.stdout:
            line = line.rstrip("\n")
            self.lines.append(line)
            for mark in ("all nodes up", "armed (", "mission complete", "disarmed", "result:"):
                if mark in line and mark not in self.marks:
                    self.marks[mark] = time.monotonic() - self.t0
            if self.t_armed is None and self.ARMED.search(line):
                self._sample("armed")
            elif self.t_armed is not None and self.t_complete is None and self.COMPLETE.search(line):
                self._sample("complete")

    def run(self) -> "Flight":
        cmd = [sys.executable, "-m", "morpho_bringup.cli", "run", "--out", str(self.run_dir),
               "--no-plots", "--quiet", *self.extra]
        print(f"  $ {' '.join(cmd[1:])}", flush=True)
        t0 = self.t0 = time.monotonic()
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     text=True, cwd=REPO, env=env, start_new_session=True)
        reader = threading.Thread(target=self._read, daemon=True)
        reader.start()
        try:
            while self.proc.poll() is None:
                time.sleep(0.25)
                in_window = self.t_armed is not None and self.t_complete is None
                self._sample("during" if in_window else "track")
            reader.join(timeout=10.0)
            self.rc = self.proc.returncode
        finally:
            self.wall_s = time.monotonic() - t0
            self.reap()
        return self

    # -- stopping
    def reap(self) -> None:
        """The runner lands and stops its nodes on SIGINT; then SIGTERM / SIGKILL its group; then
        SIGKILL whichever of its children (each in a session of its own) is still there."""
        if self.proc is None:
            return
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)   # a second Ctrl-C must not cut the reaping
        killed = False
        try:
            if self.proc.poll() is None:
                for sig, wait in ((signal.SIGINT, 90.0), (signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
                    try:
                        if sig == signal.SIGINT:
                            self.proc.send_signal(sig)
                        else:
                            os.killpg(self.proc.pid, sig)
                            killed |= sig == signal.SIGKILL
                    except ProcessLookupError:
                        pass
                    try:
                        self.proc.wait(timeout=wait)
                        break
                    except subprocess.TimeoutExpired:
                        continue
                print(f"  {self.label}: stopped the runner (exit {self.proc.poll()})", flush=True)
            with self.lock:
                left = list(self.procs.items())
            deadline = time.monotonic() + 10.0
            for (pid, start), p in left:
                if pid == self.proc.pid:
                    continue
                while time.monotonic() < deadline and (_stat(pid) or (0, None))[1] == start:
                    time.sleep(0.1)
                st = _stat(pid)
                if st is not None and st[1] == start:       # same process, still there
                    print(f"  {self.label}: {p['name']} (pid {pid}) outlived the runner: SIGKILL", flush=True)
                    try:
                        os.kill(pid, signal.SIGKILL)
                        killed = True
                    except ProcessLookupError:
                        pass
            if killed:
                fastdds = Path(sys.prefix, "bin", "fastdds")        # SIGKILLed participants leave shm files
                if fastdds.exists():
                    subprocess.run([str(fastdds), "shm", "clean"], capture_output=True, timeout=30)
        finally:
            signal.signal(signal.SIGINT, previous)

    # -- results
    @property
    def ok(self) -> bool:
        return self.rc == 0

    def stats(self) -> dict:
        try:
            return json.loads((self.run_dir / "sim_stats.json").read_text())
        except (OSError, ValueError):
            return {}

    def window_s(self) -> float | None:
        end = self.t_complete or self.t_last
        return None if self.t_armed is None or end is None or end <= self.t_armed else end - self.t_armed

    def cpu(self) -> list[tuple[str, float]]:
        """(name, % of one core) over the window, the runner first, then in start order."""
        w = self.window_s()
        if w is None:
            return []
        with self.lock:
            rows = [(p["name"], (p["last"] - p["base"]) / w * 100.0) for p in self.procs.values()
                    if p["base"] is not None]
        return rows

    def timeline(self) -> str:
        names = {"all nodes up": "nodes up", "armed (": "armed", "mission complete": "mission complete",
                 "disarmed": "disarmed", "result:": "summary"}
        return ", ".join(f"{names[k]} {v:.1f} s" for k, v in self.marks.items())

    def summary(self) -> str:
        """The runner's closing summary (from 'run directory:'), else the tail of its output."""
        idx = [i for i, l in enumerate(self.lines) if l.startswith("run directory:")]
        chosen = self.lines[idx[-1]:] if idx else self.lines[-25:]
        events = [l for l in self.lines if "FAILED" in l or "Traceback" in l][:3]
        return "\n".join("    | " + l for l in (events + chosen if not idx else chosen))


# ----------------------------------------------------------------------------- figures

def latency_text(lat: dict | None) -> str:
    lat = lat or {}
    ms = lambda k: fmt(1e3 * lat[k] if isinstance(lat.get(k), (int, float)) else None)  # noqa: E731
    return f"p50 {ms('p50_s')} ms  p99 {ms('p99_s')} ms  max {ms('max_s')} ms  over {lat.get('n', 0)} cycles"


def lock_of(stats: dict) -> dict:
    lock = stats.get("lockstep")
    return lock if isinstance(lock, dict) else {}


def print_rtf(stats: dict) -> None:
    lock = lock_of(stats)
    lock_text = ("lockstep off" if not lock else
                 f"lockstep timeouts {lock.get('timeouts')} (of {fmt(lock.get('timeout_s'), 'g')} s), "
                 f"unanswered {lock.get('unanswered')}, answered {lock.get('answered')}")
    print(f"  real-time factor {fmt(stats.get('rtf_since_arming'))} since arming "
          f"({fmt(stats.get('rtf'))} overall, speed bound {stats.get('speed', '?')}); {lock_text}", flush=True)


def print_cpu(f: Flight) -> dict:
    """CPU per process over the armed window: % of one core (wall time), and the same CPU per
    simulated second (what the graph would need at a real-time factor of 1: every node runs
    on the simulated clock, so a starved run spends less CPU per wall second)."""
    rows = f.cpu()
    w = f.window_s()
    if not rows:
        print("  CPU: no armed window (the runner never printed 'armed')", flush=True)
        print("  total CPU nan % of one core (no window)", flush=True)
        return {}
    sim_s = sim_window_s(f.run_dir / "bag")
    per_sim = (lambda pct: pct * w / sim_s) if sim_s else (lambda pct: float("nan"))  # noqa: E731
    end = "mission complete" if f.t_complete else "the runner's end (no 'mission complete')"
    sim_text = (f"{sim_s:.1f} s simulated, real-time factor {sim_s / w:.2f} over the window" if sim_s
                else "simulated time not found in the bag")
    print(f"  CPU over the armed flight ('armed' -> {end}: {w:.1f} s wall, {sim_text}), utime + stime:", flush=True)
    print(f"    {'process':<22} {'% of one core':>13} {'per sim. s':>11}", flush=True)
    order = ["runner", "sim", *ONBOARD, "container"]
    rows.sort(key=lambda r: (order.index(r[0]) if r[0] in order else len(order), r[0]))
    onboard_names = set(ONBOARD) | {"container"}      # --container: the five in one process
    for name, pct in rows:
        tag = "  (onboard)" if name in onboard_names else ""
        print(f"    {name:<22} {pct:11.1f} % {fmt(per_sim(pct), '9.1f')} %{tag}", flush=True)
    total = sum(p for _, p in rows)
    onboard = sum(p for n, p in rows if n in onboard_names)
    names = {r[0] for r in rows}
    missing = [] if "container" in names else [n for n in ONBOARD if n not in names]
    print(f"    {'total':<22} {total:11.1f} % {fmt(per_sim(total), '9.1f')} %   goal <= {GOAL_TOTAL_PCT:.0f} %: "
          f"{'met' if total <= GOAL_TOTAL_PCT else 'NOT met'} (wall), "
          f"{'met' if per_sim(total) <= GOAL_TOTAL_PCT else 'NOT met'} (per sim. s); {len(rows)} processes",
          flush=True)
    print(f"    {'onboard nodes (5)':<22} {onboard:11.1f} % {fmt(per_sim(onboard), '9.1f')} %   goal <= "
          f"{GOAL_ONBOARD_PCT:.0f} %: {'met' if onboard <= GOAL_ONBOARD_PCT else 'NOT met'} (wall), "
          f"{'met' if per_sim(onboard) <= GOAL_ONBOARD_PCT else 'NOT met'} (per sim. s)"
          + (f"  (missing: {', '.join(missing)})" if missing else ""), flush=True)
    return {"total": total, "onboard": onboard, "window_s": w, "total_sim": per_sim(total),
            "onboard_sim": per_sim(onboard), "rtf": sim_s / w if sim_s else float("nan")}


def read_bag(bag: Path, poses: bool) -> dict:
    """From a run's bag (simulated time): the trajectory's end and the first armed status of
    the simulator; with ``poses``, the pose stamps and the attitude setpoint stamps (ms, the
    lockstep's key) and the simulator's status (its lockstep timeout counter)."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    t = lambda m: m.header.stamp.sec + m.header.stamp.nanosec * 1e-9  # noqa: E731
    out = {"poses": [], "answers": set(), "traj": [], "sim": []}
    topics = {"/morpho/trajectory/status", "/morpho/sim/status"}
    if poses:
        topics |= {"/mocap/pose", "/morpho/attitude/setpoint"}
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for c, _, raw in reader.messages(connections=conns):
            m = reader.deserialize(raw, c.msgtype)
            if c.topic == "/mocap/pose":
                out["poses"].append(int(round(t(m) * 1e3)))
            elif c.topic == "/morpho/attitude/setpoint":
                out["answers"].add(int(round(t(m) * 1e3)))
            else:
                values = {kv.key: kv.value for st in m.status[:1] for kv in st.values}
                out["traj" if c.topic == "/morpho/trajectory/status" else "sim"].append((t(m), values))
    running = [(ts, v) for ts, v in out["traj"] if v.get("state") == "running"]
    if running:
        ts, v = running[-1]
        out["t_end"] = ts - float(v["t_s"]) + float(v["duration_s"])
    armed = [ts for ts, v in out["sim"] if v.get("armed") == "true"]
    if armed:
        out["t_armed"] = armed[0]
    return out


def sim_window_s(bag: Path) -> float | None:
    """Simulated seconds from arming to the trajectory's end (the CPU window), from the bag."""
    try:
        b = read_bag(bag, poses=False)
    except Exception:  # noqa: BLE001 - no usable bag: the figure is left out
        return None
    if "t_end" not in b or "t_armed" not in b or b["t_end"] <= b["t_armed"]:
        return None
    return b["t_end"] - b["t_armed"]


def hold_misses(bag: Path, hold_s: float) -> dict:
    """The hold of flight B (the last ``hold_s`` of the trajectory, simulated time): poses with
    no attitude setpoint of the same stamp in the bag, and the lockstep timeouts the
    simulator's status counted in that time."""
    b = read_bag(bag, poses=True)
    if "t_end" not in b:
        raise ValueError("no running trajectory in the bag")
    t_end = b["t_end"]
    t_start = t_end - hold_s
    in_hold = [p for p in b["poses"] if t_start * 1e3 <= p <= t_end * 1e3]
    unanswered = sum(1 for p in in_hold if p not in b["answers"])

    def timeouts_at(when: float) -> int:
        before = [int(vals.get("lockstep_timeouts", 0)) for s, vals in b["sim"] if s <= when]
        return before[-1] if before else 0

    timeouts = timeouts_at(t_end) - timeouts_at(t_start)
    return {"t_start": t_start, "t_end": t_end, "poses": len(in_hold), "unanswered": unanswered,
            "timeouts": timeouts}


def hop(executor: str, seconds: float, warmup_s: float) -> dict | str:
    from bench_executors import bare_hop

    try:
        return bare_hop(executor, seconds, warmup_s=warmup_s)
    except Exception as exc:  # noqa: BLE001 - reported, the bench goes on
        return f"{type(exc).__name__}: {str(exc).strip()[:1500]}"


def hop_line(r: dict | str, executor: str) -> str:
    if isinstance(r, str):
        return f"  bare rclpy hop {executor:<23} FAILED: {r}"
    lat = r["latency_ms"]
    return (f"  bare rclpy hop {r['executor']:<23} p50 {lat['p50']:.3f} ms  p99 {lat['p99']:.3f} ms  "
            f"max {lat['max']:.2f} ms  node CPU {r['node_cpu_pct']:.1f} %  driver CPU {r['driver_cpu_pct']:.1f} %  "
            f"{r['received']}/{r['sent']} received  ({r['seconds']:.1f} s, load {r['load']:.2f})")


# ----------------------------------------------------------------------------- main

def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true",
                    help="smoke run: flight A a 3 s hold at 1 m instead of the gap course, flight B a 10 s hold, "
                         "a 3 s hop per executor; every figure line is still printed")
    ap.add_argument("--hold", type=float, default=None, metavar="S",
                    help=f"flight B: seconds of hold at 1 m (default 90: >= {MIN_MOCAP_CYCLES} mocap cycles at "
                         f"{MOCAP_HZ:g} Hz; --quick 10)")
    ap.add_argument("--hop-seconds", type=float, default=None, metavar="S",
                    help="bare rclpy hop: measurement window per executor (default 20; --quick 3)")
    ap.add_argument("--speed", type=float, default=1.0, help="morpho run --speed (upper bound on the real-time factor)")
    ap.add_argument("--container", action="store_true",
                    help="fly with `morpho run --container`: the five onboard nodes in one process")
    ap.add_argument("--no-viz", action="store_true",
                    help="fly with `morpho run --no-viz`: without the visualizer (markers for RViz2/Foxglove)")
    ap.add_argument("--keep", type=Path, default=None, metavar="DIR",
                    help="put the two run directories (bags, logs, sim_stats.json) under DIR and keep them "
                         "(default: a temporary directory, deleted at the end)")
    a = ap.parse_args(argv)
    hold_s = a.hold if a.hold is not None else (10.0 if a.quick else 90.0)
    hop_s = a.hop_seconds if a.hop_seconds is not None else (3.0 if a.quick else 20.0)
    hop_warmup = 0.5 if a.quick else 1.0

    def on_term(signum, frame):
        raise Interrupted(signal.Signals(signum).name)

    signal.signal(signal.SIGTERM, on_term)

    if a.keep is not None:
        a.keep.mkdir(parents=True, exist_ok=True)
        work = Path(tempfile.mkdtemp(prefix="bench_graph_", dir=a.keep))
    else:
        work = Path(tempfile.mkdtemp(prefix="bench_graph_"))
    t_bench = time.monotonic()
    print(f"bench_graph{' --quick' if a.quick else ''}: `morpho run` flights (the simulator in lockstep with the "
          f"stack, {'the onboard nodes in one container process' if a.container else 'every node its own process'}"
          f") and the bare rclpy hop, same run; ROS_DOMAIN_ID "
          f"{os.environ['ROS_DOMAIN_ID']}", flush=True)
    print(f"{load()} at the start", flush=True)
    failed: list[str] = []
    figs: dict = {}
    flights: list[Flight] = []
    try:
        # --- flight A
        if a.quick:
            mission_a = work / "hover_3s.yaml"
            mission_a.write_text(HOVER_MISSION.format(hold=3.0))
            what_a, extra_a = "take-off to 1 m and a 3 s hold (--quick)", ["--mission", str(mission_a)]
        else:
            what_a, extra_a = "the gap course (config/worlds/gap_course.yaml, planned)", []
        print(f"\nflight A: {what_a}, actuator_control, speed {a.speed:g}", flush=True)
        box = (["--container"] if a.container else []) + (["--no-viz"] if a.no_viz else [])
        fa = Flight("flight A", work / "flight_a", [*extra_a, "--setpoint-mode", "actuator_control",
                                                    "--speed", str(a.speed), *box])
        flights.append(fa)
        fa.run()
        sa = fa.stats()
        print(f"  morpho run exit {fa.rc}, {fa.wall_s:.1f} s wall ({fa.timeline()})", flush=True)
        if not fa.ok:
            failed.append("flight A")
            print("  flight A FAILED; its summary:\n" + fa.summary(), flush=True)
        figs["cpu"] = print_cpu(fa)
        print_rtf(sa)
        lat_a = lock_of(sa).get("latency", {}).get("imu")
        print(f"  IMU -> actuator setpoint (HIGHRES_IMU sent -> SET_ACTUATOR_CONTROL_TARGET received, UDP): "
              f"{latency_text(lat_a)}", flush=True)
        figs["a"] = (sa, lat_a)
        print(f"  {load()}", flush=True)

        # --- flight B
        mission_b = work / f"hover_{hold_s:g}s.yaml"
        mission_b.write_text(HOVER_MISSION.format(hold=hold_s))
        print(f"\nflight B: take-off to 1 m, hold {hold_s:g} s, attitude mode, speed {a.speed:g}", flush=True)
        fb = Flight("flight B", work / "flight_b", ["--mission", str(mission_b), "--setpoint-mode", "attitude",
                                                    "--speed", str(a.speed), *box])
        flights.append(fb)
        fb.run()
        sb = fb.stats()
        print(f"  morpho run exit {fb.rc}, {fb.wall_s:.1f} s wall ({fb.timeline()})", flush=True)
        if not fb.ok:
            failed.append("flight B")
            print("  flight B FAILED; its summary:\n" + fb.summary(), flush=True)
        print_rtf(sb)
        lat_b = lock_of(sb).get("latency", {}).get("mocap")
        n_b = (lat_b or {}).get("n", 0)
        short = "" if n_b >= MIN_MOCAP_CYCLES or a.quick else f"  (fewer than {MIN_MOCAP_CYCLES})"
        print(f"  pose -> MAVLink setpoint (/mocap/pose published -> SET_ATTITUDE_TARGET received, UDP): "
              f"{latency_text(lat_b)}{short}", flush=True)
        lock = lock_of(sb)
        try:
            miss = hold_misses(fb.run_dir / "bag", hold_s)
            print(f"  missed control periods in the {hold_s:g} s hold (sim t {miss['t_start']:.2f}-{miss['t_end']:.2f} s): "
                  f"{miss['unanswered'] + miss['timeouts']} = {miss['unanswered']} of {miss['poses']} poses without "
                  f"an attitude setpoint of their stamp (bag) + {miss['timeouts']} lockstep timeouts", flush=True)
        except Exception as exc:  # noqa: BLE001 - a failed flight may leave no usable bag
            miss = None
            print(f"  missed control periods in the hold: not measured ({type(exc).__name__}: {exc})", flush=True)
        print(f"  whole run (simulator's counters, incl. take-off, landing, shutdown): "
              f"{sum((lock.get('unanswered') or {}).values())} samples unanswered, {lock.get('timeouts', 'nan')} "
              f"lockstep timeouts", flush=True)
        figs["b"] = (sb, lat_b, miss)
        print(f"  {load()}", flush=True)

        # --- anchor
        print(f"\nbare rclpy hop (bench_executors.bare_hop: Imu 250 Hz -> node, WrenchStamped on arrival -> back; "
              f"two processes, wall time; {hop_s:g} s window each):", flush=True)
        hops = []
        for ex in ("events", "single"):
            r = hop(ex, hop_s, hop_warmup)
            hops.append(r)
            print(hop_line(r, ex), flush=True)
            if isinstance(r, str):
                failed.append(f"bare hop ({ex})")
    except (Interrupted, KeyboardInterrupt) as exc:
        why = str(exc) or "SIGINT"
        failed.append(f"interrupted ({why})")
        print(f"\ninterrupted ({why}): the flights are stopped and reaped", flush=True)
        hops = []
    finally:
        for f in flights:
            f.reap()
        if a.keep is None:
            shutil.rmtree(work, ignore_errors=True)

    # --- the figures together
    print(f"\nfigures ({load()} at the end; {time.monotonic() - t_bench:.0f} s wall):", flush=True)
    if "a" in figs:
        sa, lat_a = figs["a"]
        cpu = figs.get("cpu") or {}
        print(f"  flight A  real-time factor {fmt(sa.get('rtf_since_arming'))} since arming, "
              f"{lock_of(sa).get('timeouts', 'nan')} lockstep timeouts", flush=True)
        print(f"  flight A  CPU total {fmt(cpu.get('total'), '.0f')} % of one core (goal <= 100 %), onboard "
              f"{fmt(cpu.get('onboard'), '.0f')} % (goal <= 60 %); per simulated second: total "
              f"{fmt(cpu.get('total_sim'), '.0f')} %, onboard {fmt(cpu.get('onboard_sim'), '.0f')} % "
              f"(real-time factor {fmt(cpu.get('rtf'))} in the window)", flush=True)
        print(f"  flight A  IMU -> actuator setpoint {latency_text(lat_a)}", flush=True)
    if "b" in figs:
        sb, lat_b, miss = figs["b"]
        missed = "nan" if miss is None else f"{miss['unanswered'] + miss['timeouts']}"
        print(f"  flight B  real-time factor {fmt(sb.get('rtf_since_arming'))} since arming; "
              f"missed control periods in the hold {missed}", flush=True)
        print(f"  flight B  pose -> MAVLink setpoint {latency_text(lat_b)}", flush=True)
    for r, ex in zip(hops, ("events", "single")):
        print(hop_line(r, ex).replace("  bare", "  anchor    bare", 1), flush=True)
    if a.keep is not None:
        print(f"  run directories: {work}/flight_a, {work}/flight_b", flush=True)
    if failed:
        print("FAILED: " + ", ".join(failed), flush=True)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
