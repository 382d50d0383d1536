"""Smoke test of the benchmarks: every bench/bench_*.py runs with --quick, exits 0 and prints
its figure lines (their labels and that they carry numbers; never their values).

Benchmarks are found by glob, so a new bench without an entry in EXPECTED fails here until
it gets one (and a --quick mode that prints every figure line). Anchors that `make test`
does not install (RotorPy, requirements-bench.lock) may be replaced by the line
"anchor not installed (make bench installs it)".
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import fresh_domain_env

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
BENCH = REPO / "bench"
NUM = r"[-+]?(?:\d[\d,]*(?:\.\d+)?|\.\d+)(?:e[-+]?\d+)?"
#: a number standing on its own (not the 50 of "p50"), for figures found after a gap
FIG = rf"(?<![\w.]){NUM}"
ANCHOR_MISSING = r"anchor not installed \(make bench installs it\)"


def line(*parts: str) -> str:
    """A regex for one line holding ``parts`` in order (anything between them); the output
    is searched with re.MULTILINE."""
    return r"^.*?" + r".*?".join(parts)


def anchor(figure_line: str) -> str:
    """The anchor's figure line, or the not-installed line in its place."""
    return rf"(?:{figure_line})|(?:^.*{ANCHOR_MISSING})"


def three_numbers(label: str) -> str:
    """``label`` and at least three numbers after it on its line (p50 / p99 / max)."""
    return line(re.escape(label), FIG, FIG, FIG)


_EXECUTORS = ("SingleThreadedExecutor", "EventsExecutor", "MultiThreadedExecutor")
_VARIANTS = ("wall time, no /clock", "sim time, /clock 50 Hz", "sim time, /clock 250 Hz")

#: bench -> regexes its --quick output must match (each somewhere in stdout, re.MULTILINE)
EXPECTED: dict[str, list[str]] = {
    "bench_convert.py": [r"^imu_to_msg\s+[0-9.]+ us$", r"^odometry_from_msg\s+[0-9.]+ us$",
                         r"^attitude_setpoint_to_msg\s+[0-9.]+ us$"],
    "bench_executors.py": [
        line("bare rclpy hop"),
        *[rf"^{ex}\s+{re.escape(v)}\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}\s+\d+/\d+\s+\(\d+\)\s+{NUM}/\d+ (?:ok|MISSES)"
          for ex in _EXECUTORS for v in _VARIANTS],
        *[rf"^\s+{ex}\s+/clock 50 Hz {NUM}, /clock 250 Hz {NUM}" for ex in _EXECUTORS],
        *[line(rf"^\s+{ex}\s+(?:ok|WRONG|unsupported)", r"(?:stops|HANGS)") for ex in _EXECUTORS],
    ],
    "bench_graph.py": [
        line("real-time factor", FIG),
        three_numbers("IMU -> actuator setpoint"),
        three_numbers("pose -> MAVLink setpoint"),
        r"^(?=.*\btotal\b)(?=.*%).*\d",
        line("bare rclpy hop"),
    ],
    "bench_sim.py": [
        *[line(rf"{hz}Hz\s+morpho_sim closed loop", FIG, FIG, FIG) for hz in (500, 1000)],
        *[anchor(line(rf"{hz}Hz\s+RotorPy Multirotor[^\d]*", rf"{NUM}\s+{NUM}\s+{NUM}")) for hz in (500, 1000)],
        line("per-physics-step ratio RotorPy / ours: ", "target >= 20x real time (?:met|NOT met)",
             rf"hover rmse_xy ours {NUM} mm"),
        anchor(line(rf"per-physics-step ratio RotorPy / ours: {NUM}x", rf"RotorPy end error {NUM} mm")),
    ],
    "bench_split.py": [
        rf"^anchor: same namespace \(loopback\)\s+{NUM}\s+\d+\s+\d+\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}",
        rf"^split: ground <-> onboard \(veth\)\s+{NUM}\s+\d+\s+\d+\s+{NUM}\s+{NUM}\s+{NUM}\s+{NUM}",
        line("ratio split / anchor at p50: ", NUM),
    ],
    "bench_trajectory.py": [
        *[rf"^\| {n} \| {NUM} ms \| {NUM} us \| {NUM} ms \| " for n in (5, 20, 100, 1000)],
        anchor(rf"^\| 20 \| .*\| {NUM} ms \| {NUM}x \| {NUM} m \|$"),
        line(r"targets: >= 10x faster than RotorPy at 20 waypoints -> ", rf"1000 waypoints under 100 ms -> {NUM} ms"),
        anchor(line(rf"targets: >= 10x faster than RotorPy at 20 waypoints -> {NUM}x")),
        line(r"growth 100 -> 1000 waypoints: x", NUM),
    ],
}

#: hard timeout per bench, seconds (a loaded 2-core machine; --quick runs take a fraction)
TIMEOUT = {"bench_graph.py": 420.0, "bench_split.py": 120.0, "bench_executors.py": 150.0}
DEFAULT_TIMEOUT = 90.0


def accepts_quick(name: str) -> bool:
    """Does ``bench/<name> --help`` mention --quick?"""
    try:
        r = subprocess.run([sys.executable, str(BENCH / name), "--help"], capture_output=True, text=True,
                           timeout=60, cwd=REPO, env=fresh_domain_env())
    except subprocess.TimeoutExpired:
        return False
    return r.returncode == 0 and "--quick" in r.stdout


def _group_left(pgid: int, grace: float = 3.0) -> bool:
    """Are processes of group ``pgid`` still alive ``grace`` s after its leader exited?
    Any left over are killed."""
    import time

    deadline = time.monotonic() + grace
    while True:
        try:
            os.killpg(pgid, 0)
        except ProcessLookupError:
            return False
        if time.monotonic() > deadline:
            try:
                os.killpg(pgid, signal.SIGKILL)
            except ProcessLookupError:
                return False
            return True
        time.sleep(0.1)


def _params():
    for path in sorted(BENCH.glob("bench_*.py")):
        marks = []
        if path.name == "bench_graph.py":   # being rewritten: turns on once it accepts --quick
            marks.append(pytest.mark.skipif("not accepts_quick('bench_graph.py')",
                                            reason="bench_graph.py does not accept --quick yet"))
        elif path.name == "bench_split.py":
            marks.append(pytest.mark.skipif(os.geteuid() != 0, reason="bench_split needs root (network namespaces)"))
            marks.append(pytest.mark.skipif(shutil.which("ip") is None,
                                            reason="bench_split needs iproute2's 'ip' (network namespaces)"))
        yield pytest.param(path.name, marks=marks, id=path.stem)


def test_every_expected_bench_exists():
    missing = sorted(set(EXPECTED) - {p.name for p in BENCH.glob("bench_*.py")})
    assert not missing, f"EXPECTED names benches that bench/ no longer has: {missing}"


@pytest.mark.parametrize("name", list(_params()))
def test_bench_quick_prints_its_figures(name):
    assert name in EXPECTED, (f"bench/{name} has no smoke check: add it to EXPECTED in {Path(__file__).name} "
                              "with the figure lines its --quick run must print")
    timeout = TIMEOUT.get(name, DEFAULT_TIMEOUT)
    proc = subprocess.Popen([sys.executable, str(BENCH / name), "--quick"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, cwd=REPO,
                            env=fresh_domain_env(), start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        # SIGINT to the bench's whole process group first: benches clean up on it (namespaces,
        # child processes); then SIGKILL whatever is left
        for sig, grace in ((signal.SIGINT, 15.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                stdout, stderr = proc.communicate(timeout=grace)
                break
            except subprocess.TimeoutExpired:
                stdout = stderr = ""
        pytest.fail(f"bench/{name} --quick did not finish in {timeout:.0f} s; stdout:\n{(stdout or '')[-3000:]}"
                    f"\n--- stderr:\n{(stderr or '')[-2000:]}")
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    r = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    assert not _group_left(proc.pid), f"bench/{name} left processes running after it exited (killed now)"
    report = f"\n--- stdout:\n{r.stdout[-4000:]}\n--- stderr:\n{r.stderr[-3000:]}"
    assert r.returncode == 0, f"bench/{name} --quick exited {r.returncode}{report}"
    missing = [p for p in EXPECTED[name] if not re.search(p, r.stdout, re.MULTILINE)]
    assert not missing, f"bench/{name} --quick did not print these figure lines:\n  " + "\n  ".join(missing) + report
