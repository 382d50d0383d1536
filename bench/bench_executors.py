"""Which rclpy executor: a bare rclpy hop across processes, timed and costed per executor.

For each executor -- SingleThreadedExecutor, rclpy.experimental.EventsExecutor,
MultiThreadedExecutor (2 threads) -- two processes, both spun by that executor kind:

* node: subscribes a sensor_msgs/Imu and publishes a geometry_msgs/WrenchStamped from the
  subscription callback (compute on arrival, as the attitude controller would), and runs a
  100 Hz timer on its own clock that only counts its firings;
* driver: publishes the Imu at 250 Hz from a timer, stamped with the wall time
  (time.time()) of publication, and subscribes the wrench: latency = wrench arrival (wall
  time) - Imu stamp, so it covers both transports and both executors' pick-up.

Variants: the node on wall time (no /clock), and the node with use_sim_time = true and a
/clock (rosgraph_msgs/Clock, simulated time = wall time) published by the driver at 50 Hz
and at 250 Hz: what the /clock fan-out costs a node. The node's 100 Hz timer shows whether
the executor fires sim-time timers correctly: with a 250 Hz /clock it should fire ~100 times
per simulated second; with a 50 Hz /clock simulated time advances in 20 ms steps and rcl
skips the periods a step jumps over, so ~50 is the most it can fire (expected = min(100,
clock rate)).

QoS: the stack's profiles (morpho_msgs_py.qos.qos_for) of /morpho/imu, /morpho/wrench/setpoint
and /clock, on topics of their own (/bench/executors/...), with the stack's Fast DDS
profile. CPU per process: utime + stime from /proc/<pid>/stat over the measurement window
only (after discovery and a warm-up), in % of one core. Both processes spin with
spin_until_future_complete(future, timeout) in their main thread and stop on SIGINT:
EventsExecutor.spin() (rclpy 7.1.6) does not return on SIGINT or on context shutdown (see
the features table), and with spin() in a background thread rclpy.shutdown() hangs too;
spin_until_future_complete returns on both (main or background thread), and so does a
spin_once loop that checks rclpy.ok().

A second table checks the executors' features directly: guard conditions triggered from
another thread, timer.cancel() / timer.reset(), and whether spin() stops on SIGINT.

    .venv/bin/python bench/bench_executors.py [--seconds 20] [--quick]

Other benches can print the same hop next to their own figures:

    from bench_executors import bare_hop      # bench/ is on sys.path when a bench runs
    hop = bare_hop("SingleThreadedExecutor", 5.0)            # -> dict, see bare_hop
"""
from __future__ import annotations

import argparse
import json
import os
import queue
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve()

#: executor name -> short name used on the command line of the children
EXECUTORS = {
    "SingleThreadedExecutor": "single",
    "EventsExecutor": "events",
    "MultiThreadedExecutor": "multi",
}
IMU_HZ = 250.0
TIMER_HZ = 100.0
TOPIC_IMU = "/bench/executors/imu"
TOPIC_WRENCH = "/bench/executors/wrench"
#: a variant's timer rate within this share of the expected rate counts as correct
TIMER_TOLERANCE = 0.05
DRAIN_S = 0.5          # the driver keeps spinning this long after the window for late wrenches
CLK_TCK = os.sysconf("SC_CLK_TCK")


def canonical(executor: str) -> str:
    """'SingleThreadedExecutor' for 'single', 'SingleThreadedExecutor', 'rclpy.executors....'."""
    name = executor.rsplit(".", 1)[-1]
    for full, short in EXECUTORS.items():
        if name in (full, short):
            return full
    raise ValueError(f"unknown executor {executor!r}; known: {', '.join(EXECUTORS)}")


# ----------------------------------------------------------------------------- children

def _make_executor(short: str):
    if short == "single":
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    if short == "events":
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if short == "multi":
        from rclpy.executors import MultiThreadedExecutor
        return MultiThreadedExecutor(num_threads=2)
    raise ValueError(short)


def _spin(executor, future, timeout_s: float) -> str:
    """Spin in this (main) thread until ``future`` is done, SIGINT/SIGTERM or the deadline."""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    try:
        executor.spin_until_future_complete(future, timeout_sec=timeout_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        return "signal"
    except Exception:
        # the SIGINT handler shut the context down while the executor was setting up its
        # wait (rclpy raises RCLError "context is not valid" then): a stop, not a failure
        if rclpy.ok():
            raise
        return "signal"
    return "done" if future.done() else "deadline"


def _close(executor, node) -> None:
    import rclpy

    try:
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def _child_node(a) -> int:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.parameter import Parameter
    from rclpy.task import Future
    from sensor_msgs.msg import Imu

    from morpho_msgs_py.qos import qos_for

    rclpy.init()
    overrides = [Parameter("use_sim_time", value=True)] if a.sim else []
    node = rclpy.create_node("bench_executors_node", parameter_overrides=overrides)
    executor = _make_executor(a.executor)
    executor.add_node(node)
    pub = node.create_publisher(WrenchStamped, TOPIC_WRENCH, qos_for("/morpho/wrench/setpoint"))
    counts = {"imu": 0, "wrench": 0}

    def on_imu(m: Imu) -> None:
        counts["imu"] += 1
        w = WrenchStamped()
        w.header = m.header                      # stamp and sequence number go back
        w.wrench.force.z = -9.81 - 0.1 * m.linear_acceleration.z
        w.wrench.torque.x = -0.05 * m.angular_velocity.x
        w.wrench.torque.y = -0.05 * m.angular_velocity.y
        w.wrench.torque.z = -0.02 * m.angular_velocity.z
        pub.publish(w)
        counts["wrench"] += 1

    node.create_subscription(Imu, TOPIC_IMU, on_imu, qos_for("/morpho/imu"))
    fires = []                                   # (wall time, node clock ns)
    clock = node.get_clock()
    node.create_timer(1.0 / TIMER_HZ, lambda: fires.append((time.time(), clock.now().nanoseconds)))
    how = _spin(executor, Future(), a.max_life)
    # the figures first: a hang in the teardown below must not lose them
    print(json.dumps({"stopped_by": how, **counts, "fires": fires}), flush=True)
    _close(executor, node)
    return 0


def _child_driver(a) -> int:
    import rclpy
    from geometry_msgs.msg import WrenchStamped
    from rclpy.task import Future
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    from morpho_msgs_py.qos import qos_for

    rclpy.init()
    node = rclpy.create_node("bench_executors_driver")
    executor = _make_executor(a.executor)
    executor.add_node(node)
    imu_pub = node.create_publisher(Imu, TOPIC_IMU, qos_for("/morpho/imu"))
    st = {"phase": "discovery", "k": 0, "first_k": None, "last_k": None, "until": 0.0,
          "t_start": None, "t_end": None, "discovery_s": None, "error": None}
    t0 = time.monotonic()
    t0_wall = time.time()
    lat = {}
    done = Future()

    def tick_imu() -> None:
        now = time.monotonic()
        phase = st["phase"]
        if phase == "discovery" and now - t0 > a.discovery_timeout:
            st["error"] = f"no wrench back within {a.discovery_timeout:.0f} s (discovery failed)"
            done.set_result(False)
            return
        if phase == "warmup" and now >= st["until"]:
            st.update(phase="measure", first_k=st["k"], until=now + a.seconds, t_start=time.time())
            print(f"START {st['t_start']:.6f}", flush=True)
        elif phase == "measure" and now >= st["until"]:
            st.update(phase="drain", last_k=st["k"], until=now + a.drain, t_end=time.time())
            print(f"END {st['t_end']:.6f}", flush=True)
        if st["phase"] == "drain":
            if now >= st["until"]:
                done.set_result(True)
            return
        m = Imu()
        t = time.time()
        m.header.stamp.sec = int(t)
        m.header.stamp.nanosec = int((t - int(t)) * 1e9)
        m.header.frame_id = str(st["k"])
        m.orientation.w = 1.0
        m.linear_acceleration.z = -9.81
        imu_pub.publish(m)
        st["k"] += 1

    def on_wrench(m: WrenchStamped) -> None:
        t = time.time()
        if st["phase"] == "discovery":
            st.update(phase="warmup", until=time.monotonic() + a.warmup, discovery_s=time.monotonic() - t0)
        lat[int(m.header.frame_id)] = t - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)

    node.create_subscription(WrenchStamped, TOPIC_WRENCH, on_wrench, qos_for("/morpho/wrench/setpoint"))
    node.create_timer(1.0 / IMU_HZ, tick_imu)
    if a.clock_hz:
        clock_pub = node.create_publisher(Clock, "/clock", qos_for("/clock"))

        def tick_clock() -> None:
            if st["phase"] == "drain":
                return
            s = time.time() - t0_wall + 1.0          # simulated time = wall time since start + 1 s
            c = Clock()
            c.clock.sec = int(s)
            c.clock.nanosec = int((s - int(s)) * 1e9)
            clock_pub.publish(c)

        node.create_timer(1.0 / a.clock_hz, tick_clock)
    how = _spin(executor, done, a.max_life)
    if how != "done" and st["error"] is None:
        st["error"] = f"driver stopped by {how} in phase {st['phase']}"
    out = {"error": st["error"], "discovery_s": st["discovery_s"], "t_start": st["t_start"], "t_end": st["t_end"]}
    if st["last_k"] is not None:
        ks = range(st["first_k"], st["last_k"])
        out.update(sent=len(ks), lat_ms=[lat[k] * 1e3 for k in ks if k in lat])
    print(json.dumps(out), flush=True)
    _close(executor, node)
    return 0 if st["error"] is None else 1


def _child_features(a) -> int:
    """Guard condition from another thread, timer.cancel(), timer.reset(); one JSON line.
    Each check waits for counts (with generous deadlines), not for fixed times: a loaded
    machine makes it slower, not wrong."""
    import rclpy
    from rclpy.task import Future

    rclpy.init()
    res = {}

    def when(predicate) -> Future:
        """A future that the callbacks complete once ``predicate()`` holds."""
        fut = Future()
        fut.predicate = predicate
        return fut

    def check(fut: Future) -> None:
        if not fut.done() and fut.predicate():
            fut.set_result(True)

    # timer.cancel() stops a 100 Hz timer; timer.reset() restarts it
    node = rclpy.create_node("bench_executors_timers")
    executor = _make_executor(a.executor)
    executor.add_node(node)
    fires = []
    pending = [Future()]

    def on_timer() -> None:
        fires.append(time.monotonic())
        check(pending[0])
    timer = node.create_timer(0.01, on_timer)
    try:
        pending[0] = when(lambda: len(fires) >= 5)
        _spin(executor, pending[0], 10.0)
        started = pending[0].done()
        timer.cancel()
        n_cancel = len(fires)
        is_canceled = timer.is_canceled()
        _spin(executor, Future(), 0.3)                   # 30 periods: nothing may fire
        leaked = len(fires) - n_cancel
        timer.reset()
        reset_is_canceled = timer.is_canceled()
        pending[0] = when(lambda: len(fires) >= n_cancel + leaked + 5)
        _spin(executor, pending[0], 10.0)
        res["timer_cancel"] = ("ok" if started and is_canceled and leaked == 0 else
                               f"WRONG (started {started}, is_canceled {is_canceled}, {leaked} fired after cancel)")
        res["timer_reset"] = ("ok" if pending[0].done() and not reset_is_canceled else
                              f"WRONG (is_canceled after reset {reset_is_canceled}, "
                              f"{len(fires) - n_cancel - leaked} fired in 10 s after reset)")
    except Exception as exc:  # noqa: BLE001 - reported as the figure
        res["timer_cancel"] = res["timer_reset"] = f"error: {type(exc).__name__}: {exc}"
    executor.shutdown()
    node.destroy_node()

    # timer.reset() on a running timer postpones its next call: reset every 50 ms, period 500 ms
    node = rclpy.create_node("bench_executors_postpone")
    executor = _make_executor(a.executor)
    executor.add_node(node)
    late, resets = [], []
    slow = node.create_timer(0.5, lambda: late.append(1))

    def postpone() -> None:
        slow.reset()
        resets.append(1)
    node.create_timer(0.05, postpone)
    try:
        _spin(executor, Future(), 1.2)
        res["timer_reset_postpones"] = ("ok" if not late and len(resets) >= 5 else
                                        f"WRONG (fired {len(late)}x, {len(resets)} resets)")
    except Exception as exc:  # noqa: BLE001
        res["timer_reset_postpones"] = f"error: {type(exc).__name__}: {exc}"
    executor.shutdown()
    node.destroy_node()

    # node.create_guard_condition + trigger() from another thread, 5 times
    node = rclpy.create_node("bench_executors_guard")
    executor = _make_executor(a.executor)
    executor.add_node(node)
    hits = []
    all_hits = when(lambda: len(hits) >= 5)

    def on_guard() -> None:
        hits.append(time.monotonic())
        check(all_hits)
    gc = node.create_guard_condition(on_guard)

    def trigger() -> None:
        for _ in range(5):
            time.sleep(0.03)
            gc.trigger()
    th = threading.Thread(target=trigger, daemon=True)
    th.start()
    try:
        _spin(executor, all_hits, 5.0)
        res["guard_condition"] = "ok" if len(hits) == 5 else f"WRONG: {len(hits)} of 5 callbacks in 5 s"
    except Exception as exc:  # noqa: BLE001
        res["guard_condition"] = f"unsupported ({type(exc).__name__}: {exc})"
    th.join(1.0)
    print(json.dumps(res), flush=True)
    try:
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return 0


def _child_spin_sigint(a) -> int:
    """executor.spin() in the main thread, SIGINT to itself after 0.3 s: does spin() return?"""
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init()
    node = rclpy.create_node("bench_executors_sigint")
    executor = _make_executor(a.executor)
    executor.add_node(node)
    node.create_timer(0.004, lambda: None)
    threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT)).start()
    print("SPINNING", flush=True)
    try:
        executor.spin()
        how = "returned"
    except (KeyboardInterrupt, ExternalShutdownException) as exc:
        how = type(exc).__name__
    print(json.dumps({"spin_sigint": how}), flush=True)
    _close(executor, node)
    return 0


# ----------------------------------------------------------------------------- parent side

def child_env(domain: int | None = None) -> dict:
    """This process's environment for the children: loopback discovery, the stack's Fast DDS
    profile, ``domain`` (default: this process's ROS_DOMAIN_ID)."""
    env = dict(os.environ)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    if "ROS_LOG_DIR" not in env:
        env["ROS_LOG_DIR"] = tempfile.mkdtemp(prefix="bench_executors_")
    if domain is not None:
        env["ROS_DOMAIN_ID"] = str(domain)
    env.setdefault("ROS_DOMAIN_ID", str(120 + os.getpid() % 30))
    env["PYTHONUNBUFFERED"] = "1"
    try:
        from morpho_bringup.dds_profile import with_profile
        env = with_profile(env)
    except Exception:  # noqa: BLE001 - the hop still runs, without the heartbeat profile
        pass
    return env


def proc_cpu_s(pid: int) -> float:
    """utime + stime of process ``pid`` (all its threads), seconds."""
    with open(f"/proc/{pid}/stat") as f:
        s = f.read()
    fields = s[s.rindex(")") + 2:].split()        # fields[0] is field 3 (state)
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def reap(proc: subprocess.Popen, first=signal.SIGINT, timeout: float = 5.0,
         collect: bool = True) -> tuple[str, str]:
    """Stop ``proc``: ``first`` signal, then SIGTERM, then SIGKILL, each with a timeout.
    Returns (how it ended: 'exited' | 'SIGINT' | 'SIGTERM' | 'SIGKILL', its stdout if
    ``collect``; pass collect=False when another thread reads its stdout)."""

    def wait() -> str:
        if collect:
            return proc.communicate(timeout=timeout)[0] or ""
        proc.wait(timeout=timeout)
        return ""

    if proc.poll() is not None:
        try:
            return "exited", wait()
        except subprocess.TimeoutExpired:
            return "exited", ""
    for sig, how in ((first, first.name), (signal.SIGTERM, "SIGTERM"), (signal.SIGKILL, "SIGKILL")):
        try:
            proc.send_signal(sig)
        except ProcessLookupError:
            pass
        try:
            return how, wait()
        except subprocess.TimeoutExpired:
            continue
    proc.wait()
    return "SIGKILL", ""


def _clean_shm() -> None:
    """SIGKILLed Fast DDS participants leave shared-memory files; remove the unused ones."""
    fastdds = Path(sys.prefix, "bin", "fastdds")
    if fastdds.exists():
        subprocess.run([str(fastdds), "shm", "clean"], capture_output=True, timeout=30)


def _spawn(role: str, short: str, extra: list[str], env: dict, err_path: Path) -> subprocess.Popen:
    err = open(err_path, "wb")
    try:
        return subprocess.Popen([sys.executable, str(HERE), "--child", role, "--executor", short, *extra],
                                stdout=subprocess.PIPE, stderr=err, env=env, text=True)
    finally:
        err.close()


def _lines(stream, q: queue.Queue) -> None:
    for line in stream:
        q.put(line.rstrip("\n"))
    q.put(None)


def _tail(path: Path, n: int = 1500) -> str:
    try:
        return path.read_text(errors="replace")[-n:].strip()
    except OSError:
        return ""


def _pct(values, q) -> float:
    import numpy as np

    return float(np.percentile(values, q)) if len(values) else float("nan")


def bare_hop(executor: str, seconds: float, clock_hz: float | None = None, *, warmup_s: float = 1.0,
             domain: int | None = None, discovery_timeout_s: float = 30.0, drain_s: float = DRAIN_S) -> dict:
    """Time one bare rclpy hop (Imu 250 Hz -> node -> WrenchStamped back) spun by ``executor``.

    ``executor``: 'SingleThreadedExecutor', 'EventsExecutor' or 'MultiThreadedExecutor'
    (or 'single', 'events', 'multi'). ``clock_hz``: None for a node on wall time, else the
    node runs on sim time with /clock at that rate. ``seconds``: the measurement window,
    after discovery and ``warmup_s``. ``domain``: ROS domain of the two children (default
    this process's ROS_DOMAIN_ID; the children publish /clock in the sim variants, so do not
    share a domain with a running simulation).

    Returns a dict: executor, variant, clock_hz, seconds (window, wall), node_cpu_pct,
    driver_cpu_pct (% of one core over the window), latency_ms {p50, p99, max}, sent,
    received, drops, timer_hz (the node's 100 Hz timer, firings per second of its clock),
    timer_expected_hz, timer_ok, discovery_s, node_exit / driver_exit ('exited', 'SIGINT',
    'SIGTERM', 'SIGKILL': anything past SIGINT for the node is a shutdown hang).
    Raises RuntimeError (with the children's stderr) when the hop could not be measured.
    """
    name = canonical(executor)
    short = EXECUTORS[name]
    env = child_env(domain)
    life = discovery_timeout_s + warmup_s + seconds + 60.0
    variant = "wall time, no /clock" if not clock_hz else f"sim time, /clock {clock_hz:g} Hz"
    with tempfile.TemporaryDirectory(prefix="bench_executors_") as tmp:
        tmp = Path(tmp)
        node = _spawn("node", short, (["--sim"] if clock_hz else []) + ["--max-life", str(life)],
                      env, tmp / "node.err")
        driver = None
        exits = {}
        try:
            driver = _spawn("driver", short, ["--seconds", str(seconds), "--warmup", str(warmup_s),
                                              "--clock-hz", str(clock_hz or 0), "--max-life", str(life),
                                              "--discovery-timeout", str(discovery_timeout_s),
                                              "--drain", str(drain_s)],
                            env, tmp / "driver.err")
            q: queue.Queue = queue.Queue()
            reader = threading.Thread(target=_lines, args=(driver.stdout, q), daemon=True)
            reader.start()

            def next_line(timeout: float):
                try:
                    return q.get(timeout=max(0.0, timeout))
                except queue.Empty:
                    return None

            def fail(what: str):
                raise RuntimeError(f"{name} {variant}: {what}\n--- driver stderr:\n{_tail(tmp / 'driver.err')}"
                                   f"\n--- node stderr:\n{_tail(tmp / 'node.err')}")

            deadline = time.monotonic() + discovery_timeout_s + warmup_s + 30.0
            cpu0 = cpu1 = m0 = m1 = None
            result = None
            while result is None:
                line = next_line(deadline - time.monotonic())
                if line is None:
                    fail("driver stopped or timed out before its result"
                         + (f" (exit {driver.poll()})" if driver.poll() is not None else ""))
                if line.startswith("START "):
                    cpu0 = (proc_cpu_s(node.pid), proc_cpu_s(driver.pid))
                    m0 = time.monotonic()
                    deadline = m0 + seconds + drain_s + 30.0
                elif line.startswith("END "):
                    cpu1 = (proc_cpu_s(node.pid), proc_cpu_s(driver.pid))
                    m1 = time.monotonic()
                elif line.startswith("{"):
                    result = json.loads(line)
            if result.get("error"):
                fail(result["error"])
            if cpu0 is None or cpu1 is None:
                fail("no measurement window")
            reader.join(timeout=15.0)
            try:                                   # the driver ends by itself after its drain
                driver.wait(timeout=15.0)
            except subprocess.TimeoutExpired:
                pass
            exits["driver"], _ = reap(driver, timeout=5.0, collect=False)
            exits["node"], node_out = reap(node, timeout=5.0)
            node_res = next((json.loads(s) for s in node_out.splitlines() if s.startswith("{")), None)
            if node_res is None:
                fail(f"node printed no figures (ended by {exits['node']})")
        finally:
            for p, key in ((driver, "driver"), (node, "node")):
                if p is not None and p.poll() is None:
                    exits.setdefault(key, reap(p, timeout=5.0, collect=False)[0])
            if "SIGKILL" in exits.values():
                _clean_shm()
    window = m1 - m0
    lat = result.get("lat_ms", [])
    t_start, t_end = result["t_start"], result["t_end"]
    fires = [(w, ns) for w, ns in node_res["fires"] if t_start <= w <= t_end and ns > 0]
    if len(fires) >= 3 and fires[-1][1] > fires[0][1]:
        timer_hz = (len(fires) - 1) / ((fires[-1][1] - fires[0][1]) * 1e-9)
    else:
        timer_hz = 0.0
    expected = min(TIMER_HZ, clock_hz) if clock_hz else TIMER_HZ
    return {
        "executor": name, "variant": variant, "clock_hz": clock_hz, "seconds": window,
        "node_cpu_pct": (cpu1[0] - cpu0[0]) / window * 100.0,
        "driver_cpu_pct": (cpu1[1] - cpu0[1]) / window * 100.0,
        "latency_ms": {"p50": _pct(lat, 50), "p99": _pct(lat, 99), "max": max(lat) if lat else float("nan")},
        "sent": result["sent"], "received": len(lat), "drops": result["sent"] - len(lat),
        "timer_hz": timer_hz, "timer_expected_hz": expected,
        "timer_ok": abs(timer_hz - expected) <= TIMER_TOLERANCE * expected,
        "discovery_s": result["discovery_s"],
        "node_exit": exits.get("node"), "driver_exit": exits.get("driver"),
        "load": os.getloadavg()[0],
    }


def features(executor: str, timeout_s: float = 20.0, hang_s: float = 3.0) -> dict:
    """Guard condition, timer.cancel()/reset(), spin() on SIGINT, each executor checked directly
    (two child processes, run at the same time). spin() counts as hanging when it has not
    returned ``hang_s`` after the SIGINT; the hung child is killed."""
    name = canonical(executor)
    short = EXECUTORS[name]
    env = child_env()
    res = {"executor": name}
    with tempfile.TemporaryDirectory(prefix="bench_executors_feat_") as tmp:
        tmp = Path(tmp)
        feat = _spawn("features", short, [], env, tmp / "features.err")
        sig = _spawn("spin_sigint", short, [], env, tmp / "sigint.err")
        killed = False
        try:
            q: queue.Queue = queue.Queue()
            reader = threading.Thread(target=_lines, args=(sig.stdout, q), daemon=True)
            reader.start()
            try:
                out = feat.communicate(timeout=timeout_s)[0]
                parsed = next((json.loads(s) for s in out.splitlines() if s.startswith("{")), None)
                res.update(parsed or {"features": f"no result (exit {feat.returncode}): "
                                                  f"{_tail(tmp / 'features.err', 300)}"})
            except subprocess.TimeoutExpired:
                res["features"] = f"hung (no result in {timeout_s:.0f} s; killed)"
            deadline = time.monotonic() + timeout_s
            res["spin_sigint"] = f"no result (exit {sig.poll()}): {_tail(tmp / 'sigint.err', 300)}"
            while True:
                try:
                    line = q.get(timeout=max(0.0, deadline - time.monotonic()))
                except queue.Empty:
                    if deadline - time.monotonic() <= 0:
                        res["spin_sigint"] = f"HANGS (spin() not back {hang_s:g} s after SIGINT; killed)"
                        sig.kill()                # SIGTERM goes to the same rclpy handler: no use
                        sig.wait(timeout=10.0)
                        killed = True
                    break
                if line is None:
                    res["spin_sigint"] = f"no result (exit {sig.wait()}): {_tail(tmp / 'sigint.err', 300)}"
                    break
                if line == "SPINNING":            # the SIGINT comes 0.3 s later
                    deadline = time.monotonic() + 0.3 + hang_s
                elif line.startswith("{"):
                    res["spin_sigint"] = "stops (" + json.loads(line)["spin_sigint"] + ")"
                    break
        finally:
            for p in (feat, sig):
                if p.poll() is None:
                    killed |= reap(p, first=signal.SIGTERM, timeout=3.0, collect=False)[0] == "SIGKILL"
            if killed:
                _clean_shm()
    return res


# ----------------------------------------------------------------------------- table

def format_row(r: dict) -> str:
    lat = r["latency_ms"]
    timer = f"{r['timer_hz']:5.1f}/{r['timer_expected_hz']:.0f} {'ok' if r['timer_ok'] else 'MISSES'}"
    hang = "" if r["node_exit"] in ("SIGINT", "exited") else f"  node ended by {r['node_exit']}"
    drops = f"({r['drops']:d})"
    return (f"{r['executor']:<23} {r['variant']:<22} {r['node_cpu_pct']:8.1f} {r['driver_cpu_pct']:9.1f} "
            f"{lat['p50']:7.3f} {lat['p99']:7.3f} {lat['max']:7.2f}  {r['received']:5d}/{r['sent']:<5d} "
            f"{drops:<7} {timer:<17} {r['load']:5.2f}{hang}")


HEADER = (f"{'executor':<23} {'variant':<22} {'node CPU':>8} {'driver CPU':>9} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'max ms':>7}  {'recv/sent (drops)':<19} {'timer Hz / exp.':<17} {'load':>5}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="measurement window per row (default 20)")
    ap.add_argument("--quick", action="store_true",
                    help="a short run (0.8 s windows, short warm-up): every line, rough figures")
    ap.add_argument("--executors", nargs="+", default=list(EXECUTORS),
                    help="subset of " + ", ".join(EXECUTORS))
    ap.add_argument("--clock-hz", type=float, nargs="+", default=[50.0, 250.0],
                    help="/clock rates of the sim-time variants (default 50 250)")
    ap.add_argument("--json", metavar="FILE", help="also write every row to FILE (JSON)")
    # internal: the child processes
    ap.add_argument("--child", choices=["node", "driver", "features", "spin_sigint"], help=argparse.SUPPRESS)
    ap.add_argument("--executor", help=argparse.SUPPRESS)
    ap.add_argument("--sim", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--warmup", type=float, default=1.0, help=argparse.SUPPRESS)
    ap.add_argument("--max-life", type=float, default=120.0, help=argparse.SUPPRESS)
    ap.add_argument("--discovery-timeout", type=float, default=30.0, help=argparse.SUPPRESS)
    ap.add_argument("--drain", type=float, default=DRAIN_S, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        a.clock_hz = float(a.clock_hz[0]) if isinstance(a.clock_hz, list) else a.clock_hz
        return {"node": _child_node, "driver": _child_driver, "features": _child_features,
                "spin_sigint": _child_spin_sigint}[a.child](a)

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(120 + os.getpid() % 30))
    os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="bench_executors_"))
    os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
    executors = [canonical(e) for e in a.executors]
    seconds, warmup, drain = (0.8, 0.2, 0.25) if a.quick else (a.seconds, 1.0, DRAIN_S)
    variants = [None, *a.clock_hz]
    t_run = time.monotonic()
    print(f"bare rclpy hop: Imu {IMU_HZ:.0f} Hz -> node (WrenchStamped on arrival) -> driver, two processes, "
          f"both spun by the executor; {seconds:g} s window per row after {warmup:g} s warm-up; "
          f"load average {os.getloadavg()[0]:.2f}; {os.cpu_count()} cores", flush=True)
    print("CPU in % of one core over the window (utime + stime); latency = Imu publish -> wrench arrival; "
          f"timer = the node's {TIMER_HZ:.0f} Hz timer, firings per second of its clock / expected; "
          "load = 1-minute load average after the row", flush=True)
    print(flush=True)
    print(HEADER, flush=True)
    rows, failed = [], []
    feats_by_ex: dict = {}

    def check_features() -> list[threading.Thread]:
        threads = []
        for ex in executors:
            def run(ex=ex):
                feats_by_ex[ex] = features(ex)
            th = threading.Thread(target=run, daemon=True)
            th.start()
            threads.append(th)
        return threads

    # --quick: the features checks run beside the hops (rough figures anyway); else after them
    feature_threads = check_features() if a.quick else []
    for ex in executors:
        for hz in variants:
            try:
                r = bare_hop(ex, seconds, hz, warmup_s=warmup, drain_s=drain)
            except Exception as exc:  # noqa: BLE001 - one failed row must not hide the others
                failed.append(f"{ex} /clock {hz}: {exc}")
                print(f"{ex:<23} {'/clock ' + format(hz or 0, 'g') + ' Hz' if hz else 'wall time, no /clock':<22} "
                      f"FAILED: {str(exc).splitlines()[0]}", flush=True)
                continue
            rows.append(r)
            print(format_row(r), flush=True)
    print(flush=True)
    print("what /clock costs the node (node CPU, sim variant - wall variant, % of one core):", flush=True)
    for ex in executors:
        base = next((r for r in rows if r["executor"] == ex and not r["clock_hz"]), None)
        parts = []
        for hz in a.clock_hz:
            r = next((r for r in rows if r["executor"] == ex and r["clock_hz"] == hz), None)
            parts.append(f"/clock {hz:g} Hz {r['node_cpu_pct'] - base['node_cpu_pct']:+.1f}"
                         if base and r else f"/clock {hz:g} Hz n/a")
        print(f"  {ex:<23} " + ", ".join(parts), flush=True)
    print(flush=True)
    print("executor features (checked directly, one process each):", flush=True)
    print(f"  {'executor':<23} {'guard condition (trigger from a thread)':<58} {'cancel()':<9} {'reset()':<8} {'reset postpones':<16} "
          f"spin() on SIGINT", flush=True)
    feats = []
    for th in feature_threads or check_features():
        th.join(timeout=120.0)
    for ex in executors:
        f = feats_by_ex.get(ex, {"features": "no result (check did not finish)"})
        feats.append(f)
        if "features" in f:
            print(f"  {ex:<23} {f['features']:<58} {'-':<9} {'-':<8} {'-':<16} {f.get('spin_sigint', '-')}", flush=True)
            failed.append(f"{ex} features: {f['features']}")
            continue
        print(f"  {ex:<23} {f.get('guard_condition', '-'):<58} {f.get('timer_cancel', '-'):<9} "
              f"{f.get('timer_reset', '-'):<8} {f.get('timer_reset_postpones', '-'):<16} {f.get('spin_sigint', '-')}",
              flush=True)
    print(flush=True)
    print(f"wall time of this run: {time.monotonic() - t_run:.1f} s", flush=True)
    if a.json:
        Path(a.json).write_text(json.dumps({"rows": rows, "features": feats}, indent=1))
    if failed:
        print("FAILED rows:\n  " + "\n  ".join(s.splitlines()[0] for s in failed), flush=True)
        for s in failed:
            print(s, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
