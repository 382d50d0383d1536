"""Test-wide environment and fixtures.

DDS stays on loopback, each test session gets a private ROS domain and log directory,
and plots render off-screen. Set before any test imports rclpy and inherited by every
child process a test starts.
"""
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(60 + os.getpid() % 40))
os.environ.setdefault("ROS_LOG_DIR", tempfile.mkdtemp(prefix="morpho_ros_log_"))
os.environ.setdefault("AMENT_PREFIX_PATH", sys.prefix)
os.environ.setdefault("MPLBACKEND", "Agg")
# the stack's Fast DDS profile (20 ms reliable heartbeats), as `morpho run` gives its nodes;
# Fast DDS reads it once per process, at the first participant, so it is set before any test
from morpho_bringup.dds_profile import apply_to_this_process  # noqa: E402

apply_to_this_process()

REPO = Path(__file__).resolve().parent

#: simulated seconds per wall second for the tests that fly the whole graph (`morpho run
#: --speed`). At speed 1 the graph keeps about 1.9 of a 2-core machine's cores busy, so a
#: busy neighbour (another process, or the host of a virtual machine) starves it. On a
#: starved run of this machine the gap course crashed on take-off: IMU gaps up to 96 ms,
#: wrench setpoints at 119-128 Hz instead of 250. At 0.7 the same machine, minutes later,
#: flew it with wrench setpoints at 220 Hz. Every node runs on the simulated clock, so the
#: graph's CPU demand scales with the speed. MORPHO_TEST_SPEED overrides it (e.g. 1 on a
#: machine with cores to spare).
GRAPH_SPEED = os.environ.get("MORPHO_TEST_SPEED", "1")
_DOMAINS = iter(d for n in range(100) if (d := 1 + (os.getpid() + 7 * n) % 100) != int(os.environ["ROS_DOMAIN_ID"]))


def node_log(run_dir: Path, node: str) -> str:
    """The log of node ``node`` in a ``morpho run`` directory."""
    return (Path(run_dir) / "logs" / f"{node}.log").read_text(errors="replace")


def sim_events(run_dir: Path, pattern: str) -> list[tuple[float, str]]:
    """(simulated time, text) of the sim node's event lines ("[t=12.345] text") matching ``pattern``."""
    import re

    return [(float(m.group(1)), m.group(2)) for m in re.finditer(r"\[t=([0-9.]+)\] (.*)", node_log(run_dir, "sim"))
            if re.search(pattern, m.group(2))]


def fresh_domain_env() -> dict:
    """The test environment with a ROS domain no earlier run of this session used.

    A whole graph (``morpho run``) gets a domain of its own, so that no participant left
    over from an earlier test, or still in discovery caches, can publish into its bag.
    Domains 1-100: the ones whose ports never reach Linux's ephemeral range."""
    return dict(os.environ, ROS_DOMAIN_ID=str(next(_DOMAINS)))


class ProcessGroup:
    """Child processes of one test: started with the test environment, always reaped."""

    def __init__(self, tmp_path: Path):
        self.tmp_path = tmp_path
        self.procs: list[tuple[subprocess.Popen, Path]] = []
        self.killed = False

    def start(self, args: list[str], name: str, env: dict | None = None) -> subprocess.Popen:
        log = self.tmp_path / f"{name}.log"
        full_env = dict(os.environ)
        full_env.update(env or {})
        fh = open(log, "wb")
        proc = subprocess.Popen(args, stdout=fh, stderr=subprocess.STDOUT, env=full_env,
                                cwd=REPO, start_new_session=True)
        fh.close()
        self.procs.append((proc, log))
        return proc

    def python(self, code_or_args, name: str, env: dict | None = None) -> subprocess.Popen:
        args = ["-c", code_or_args] if isinstance(code_or_args, str) else list(code_or_args)
        return self.start([sys.executable, *args], name, env)

    def log_text(self, proc: subprocess.Popen) -> str:
        for p, log in self.procs:
            if p is proc:
                return log.read_text(errors="replace")
        raise KeyError(proc)

    def stop_all(self, timeout: float = 5.0) -> None:
        for proc, _ in self.procs:
            if proc.poll() is None:
                proc.terminate()
        for proc, _ in self.procs:
            try:
                proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=timeout)
                self.killed = True
        if self.killed:  # SIGKILLed Fast DDS participants leave shared-memory files behind
            fastdds = Path(sys.prefix, "bin", "fastdds")
            if fastdds.exists():
                subprocess.run([str(fastdds), "shm", "clean"], capture_output=True, timeout=30)


@pytest.fixture
def processes(tmp_path):
    group = ProcessGroup(tmp_path)
    yield group
    group.stop_all()


class RosProbe:
    """An rclpy node inside the test process, with its own context and executor."""

    def __init__(self, name: str):
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def spin_until(self, predicate, timeout: float, step: float = 0.01) -> bool:
        import time

        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            self.executor.spin_once(timeout_sec=step)
        return bool(predicate())

    def spin_for(self, seconds: float) -> None:
        import time

        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


@pytest.fixture
def ros_probe(request):
    probe = RosProbe("test_probe_" + str(abs(hash(request.node.nodeid)) % 10**8))
    yield probe
    probe.close()


def stop_runner(run: subprocess.Popen, grace_s: float = 90.0) -> None:
    """Stop a `morpho run` still running: Ctrl-C first, so that it lands and stops its nodes
    (each in a session of its own: a SIGKILLed runner leaves them running into later tests),
    then SIGTERM, then SIGKILL."""
    import signal

    if run.poll() is not None:
        return
    for sig, wait in ((signal.SIGINT, grace_s), (signal.SIGTERM, 15.0)):
        run.send_signal(sig)
        try:
            run.wait(timeout=wait)
            return
        except subprocess.TimeoutExpired:
            pass
    run.kill()
    run.wait(timeout=15.0)


class ServiceOperator:
    """An rclpy node at the bridge's Trigger services (/morpho/px4/<kind>) reading
    /morpho/px4/status: the rehearsals' operator. ``procs`` ((name, Popen)) end a wait early
    when one of them exits; each answer is kept in ``calls``."""

    KINDS = ("arm", "disarm", "offboard", "land", "kill")

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from std_srvs.srv import Trigger

        self.rclpy, self.Trigger = rclpy, Trigger
        rclpy.init()
        self.node = rclpy.create_node("operator")
        self.clients = {k: self.node.create_client(Trigger, f"/morpho/px4/{k}") for k in self.KINDS}
        self.px4: dict = {}
        self.px4_text = ""
        self.node.create_subscription(DiagnosticArray, "/morpho/px4/status", self._status, 10)
        self.calls: list[tuple[str, bool, str]] = []
        self.procs: list = []

    def _status(self, msg):
        for st in msg.status:
            self.px4 = {kv.key: kv.value for kv in st.values}
            self.px4_text = st.message

    def wait_for(self, cond, timeout, what):
        import time

        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=0.05)
            if cond():
                return
            for name, proc in self.procs:
                if proc.poll() is not None:
                    raise AssertionError(f"{name} exited ({proc.returncode}) while waiting for {what}")
        raise AssertionError(f"timed out after {timeout:.0f} s waiting for {what} (px4 status {self.px4})")

    def call(self, kind, timeout=30.0):
        import time

        client = self.clients[kind]
        assert client.wait_for_service(timeout_sec=60.0), f"/morpho/px4/{kind} never appeared"
        fut = client.call_async(self.Trigger.Request())
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            self.rclpy.spin_once(self.node, timeout_sec=0.05)
        assert fut.done(), f"{kind}: no answer within {timeout} s"
        r = fut.result()
        self.calls.append((kind, r.success, r.message))
        print(f"operator: {kind} -> {'ok' if r.success else 'FAILED'}: {r.message}", flush=True)
        return r

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown()
