"""colcon builds the workspace into a temporary directory, and every installed executable
starts from the install space alone, as `ros2 run <pkg> <exe>` would, and stops cleanly.

The environment a process gets is what a ROS user's shell has: the underlay (this
virtualenv stands in for /opt/ros/jazzy: its site-packages on PYTHONPATH, its prefix on
AMENT_PREFIX_PATH, the ROS wheels' library directories on LD_LIBRARY_PATH), then the
install space's own `local_setup.sh`. No MORPHO_CONFIG_DIR, nothing from the checkout.

The virtualenv also has editable installs of the morpho packages (`make venv`), whose
`.pth` hooks would quietly supply a module the install space lacks. So the executables run
as `<their shebang's python> -S lib/<pkg>/<exe> --ros-args ...`: `-S` skips the `.pth`
files, leaving PYTHONPATH the only way to the packages (a control without the install
space must fail to import them), and each build also checks that the modules and the
configuration come from the install space.

colcon is pinned in requirements.lock: without it these tests fail, never skip.
"""
import ast
import json
import os
import select
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / "src"
COLCON = Path(sys.executable).with_name("colcon")
PYVER = f"python{sys.version_info.major}.{sys.version_info.minor}"
VENV_SITE = Path(sys.prefix) / "lib" / PYVER / "site-packages"
#: bounds for event waits (only ever reached on a failure)
BUILD_TIMEOUT_S = 300
UP_TIMEOUT_S = 90
EXIT_TIMEOUT_S = 30

pytestmark = pytest.mark.ros


def console_scripts() -> dict:
    """{package: {executable, ...}} from every src/*/setup.py."""
    found = {}
    for setup_py in sorted(SRC.glob("*/setup.py")):
        for node in ast.walk(ast.parse(setup_py.read_text())):
            if isinstance(node, ast.keyword) and node.arg == "entry_points":
                eps = ast.literal_eval(node.value).get("console_scripts", [])
                found[setup_py.parent.name] = {s.split("=")[0].strip() for s in eps}
    return found


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def colcon_build(base: Path, *options: str) -> Path:
    """`colcon build` of src/ with build, install and log under `base`; the install base."""
    assert COLCON.is_file(), f"{COLCON} missing: colcon is pinned in requirements.lock (make venv)"
    base.mkdir(parents=True, exist_ok=True)
    watched = [REPO] + sorted(p.parent for p in SRC.glob("*/setup.py"))
    before = {d: set(os.listdir(d)) for d in watched}
    env = {k: v for k, v in os.environ.items() if not k.startswith(("MORPHO_", "COLCON_"))}
    cmd = [str(COLCON), "--log-base", str(base / "log"), "build", "--base-paths", str(SRC),
           "--build-base", str(base / "build"), "--install-base", str(base / "install"),
           "--event-handlers", "console_direct-", *options]
    proc = subprocess.run(cmd, cwd=base, env=env, capture_output=True, text=True,
                          timeout=BUILD_TIMEOUT_S)
    assert proc.returncode == 0, f"{' '.join(cmd)}\n{proc.stdout[-6000:]}\n{proc.stderr[-6000:]}"
    # nothing of the build lands in the checkout
    for d in watched:
        new = {n for n in set(os.listdir(d)) - before[d]
               if n in ("build", "install", "log") or n.endswith(".egg-info")}
        assert not new, f"colcon build wrote {sorted(new)} into {d}"
    return base / "install"


def underlay_env(home: Path) -> dict:
    """A clean shell environment with the underlay (the virtualenv) 'sourced'."""
    from ros_wheels_bootstrapper import get_ros_paths   # the ROS wheels' own library path

    home.mkdir(parents=True, exist_ok=True)
    return {
        "PATH": "/usr/local/bin:/usr/bin:/bin",
        "HOME": str(home),
        "ROS_HOME": str(home / "ros"),
        "ROS_LOG_DIR": str(home / "ros_log"),
        "ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"],
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
        "PYTHONPATH": str(VENV_SITE),
        "AMENT_PREFIX_PATH": sys.prefix,
        "LD_LIBRARY_PATH": get_ros_paths(),
        "MPLBACKEND": "Agg",
        "PYTHONUNBUFFERED": "1",
    }


def install_env(install: Path, home: Path) -> dict:
    """The underlay plus `. <install>/local_setup.sh`, as a user's shell has it."""
    out = subprocess.run(["sh", "-c", f'. "{install}/local_setup.sh" && env -0'],
                         env=underlay_env(home), capture_output=True, timeout=60, check=True).stdout
    env = dict(item.split("=", 1) for item in out.decode().split("\0") if "=" in item)
    assert env["PYTHONPATH"].split(":")[-1] == str(VENV_SITE)
    assert env["AMENT_PREFIX_PATH"].split(":")[0].startswith(str(install))
    return env


def interpreter(exe: Path) -> str:
    first = exe.read_text().splitlines()[0]
    assert first.startswith("#!"), f"{exe} has no shebang"
    python = first[2:].strip()
    assert os.access(python, os.X_OK), f"{exe}: interpreter {python} missing"
    return python


PROBE = ("import json, sys; import morpho_config, morpho_model.paths as p;"
         " mods = sys.argv[1:]; [__import__(m) for m in mods];"
         " print(json.dumps({'files': {m: sys.modules[m].__file__ for m in mods},"
         " 'config_dir': str(p.config_dir())}))")


def probe(env: dict, packages) -> dict:
    proc = subprocess.run([sys.executable, "-S", "-c", PROBE, *packages], env=env,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout)


def installed_executables(install: Path) -> dict:
    """{executable: path} of every lib/<pkg>/<exe> in an isolated or merged install."""
    exes = {}
    for lib in sorted(install.glob("**/lib/morpho_*")):
        if lib.parent.name == "lib" and lib.is_dir():
            for exe in lib.iterdir():
                if exe.is_file() and os.access(exe, os.X_OK):
                    exes[exe.name] = exe
    return exes


def share_config(install: Path) -> Path:
    hits = sorted(install.glob("**/share/morpho_config/config"))
    assert len(hits) == 1, f"share/morpho_config/config in {install}: {hits}"
    return hits[0]


def ros_args(exe: str, config: Path) -> list:
    """What a user passes: the node's parameter file from the install space, and what that
    file leaves to the site (links on free ports, the mission)."""
    args = ["--ros-args", "-p", "use_sim_time:=false"]
    params = config / "params" / f"{exe}.yaml"
    if params.is_file():
        args += ["--params-file", str(params)]
    if exe == "px4_bridge":
        args += ["-p", f"fcu_url:=udpin:127.0.0.1:{free_udp_port()}"]
    elif exe == "sim":
        args += ["-p", f"listen_port:={free_udp_port()}", "-p", f"remote_port:={free_udp_port()}"]
    elif exe == "trajectory_generator":
        args += ["-p", f"mission_file:={config / 'missions' / 'hover.yaml'}"]
    return args


class Graph:
    """A probe node in a context of its own: which node names are on the ROS graph."""

    def __init__(self):
        import rclpy

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("colcon_build_probe", context=self.context)

    def names(self) -> set:
        return {name for name, _ in self.node.get_node_names_and_namespaces()}

    def spinning(self, name: str, timeout_s: float = 0.5) -> bool:
        """The node answers its parameter service, so it is in its executor's loop (a node
        is on the graph while still starting; a SIGINT then was seen to hang it)."""
        from rcl_interfaces.srv import ListParameters
        from rclpy.executors import SingleThreadedExecutor

        cli = self.node.create_client(ListParameters, f"/{name}/list_parameters")
        executor = SingleThreadedExecutor(context=self.context)
        try:
            if not cli.wait_for_service(timeout_sec=timeout_s):
                return False
            fut = cli.call_async(ListParameters.Request())
            executor.add_node(self.node)
            executor.spin_until_future_complete(fut, timeout_sec=timeout_s)
            return fut.done() and fut.result() is not None
        finally:
            executor.remove_node(self.node)
            executor.shutdown()
            self.node.destroy_client(cli)

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def drain(procs: dict, logs: dict):
    """Read what the processes printed so far (stdout and stderr merged) without blocking."""
    pipes = {p.stdout: name for name, p in procs.items() if p.stdout and not p.stdout.closed}
    while pipes:
        ready, _, _ = select.select(list(pipes), [], [], 0)
        if not ready:
            return
        for pipe in ready:
            chunk = os.read(pipe.fileno(), 65536)
            if not chunk:
                del pipes[pipe]
            else:
                logs[pipes[pipe]] += chunk.decode(errors="replace")


def start_and_stop(install: Path, home: Path, exes: dict, ready: dict | None = None):
    """Start every executable as `ros2 run` would, wait until each node is on the graph,
    has logged ``ready[name]`` and answers its parameter service (a node is on the graph
    before it has started up; a loaded machine stopped one before it logged, and a SIGINT
    during start-up once hung one), then SIGINT each: it must exit 0 without a traceback."""
    ready = ready or {}
    env = install_env(install, home)
    config = share_config(install)
    expected = {name: name for name in exes}            # node name == executable name
    procs, logs = {}, {name: "" for name in exes}
    spinning: set = set()
    graph = Graph()
    try:
        for name, exe in exes.items():
            cmd = [interpreter(exe), "-S", str(exe)] + ros_args(name, config)
            procs[name] = subprocess.Popen(cmd, env=env, cwd=home, stdout=subprocess.PIPE,
                                           stderr=subprocess.STDOUT, start_new_session=True)
        deadline = time.monotonic() + UP_TIMEOUT_S
        while True:
            drain(procs, logs)
            died = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            assert not died, f"exited before coming up: {died}\n" + "\n".join(
                f"--- {n}\n{logs[n][-4000:]}" for n in died)
            missing = set(expected.values()) - graph.names()
            missing |= {n for n, text in ready.items() if text not in logs[n]}
            if not missing:
                spinning |= {n for n in expected.values() if n not in spinning and graph.spinning(n)}
                missing = set(expected.values()) - spinning
            if not missing:
                break
            assert time.monotonic() < deadline, f"not up (on the graph, start-up logged, spinning) after {UP_TIMEOUT_S} s: {missing}"
            time.sleep(0.1)
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        codes = {}
        for name, p in procs.items():
            try:
                codes[name] = p.wait(timeout=EXIT_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                codes[name] = "still running after SIGINT"
        drain(procs, logs)
        bad = {n: c for n, c in codes.items() if c != 0 or "Traceback" in logs[n]}
        assert not bad, f"unclean exit: {bad}\n" + "\n".join(f"--- {n}\n{logs[n][-4000:]}" for n in bad)
    finally:
        graph.close()
        for p in procs.values():
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
            if p.stdout:
                p.stdout.close()
    return logs


def test_without_the_install_space_the_packages_do_not_import(tmp_path):
    """The control: under -S the editable installs of this virtualenv are out of reach."""
    proc = subprocess.run([sys.executable, "-S", "-c", "import morpho_model"],
                          env=underlay_env(tmp_path), capture_output=True, text=True, timeout=60)
    assert proc.returncode != 0 and "No module named 'morpho_model'" in proc.stderr


@pytest.fixture(scope="module")
def full_install(tmp_path_factory):
    base = tmp_path_factory.mktemp("colcon_full")
    return colcon_build(base)


def test_full_build_installs_every_executable_and_the_config(full_install, tmp_path):
    packages = sorted(console_scripts())
    assert sorted(p.name for p in full_install.iterdir() if p.is_dir()) == packages
    wanted = {exe for exes in console_scripts().values() for exe in exes}
    assert set(installed_executables(full_install)) == wanted
    config = share_config(full_install)
    shipped = sorted(p.relative_to(REPO / "config") for p in (REPO / "config").rglob("*") if p.is_file())
    assert sorted(p.relative_to(config) for p in config.rglob("*") if p.is_file()) == shipped
    found = probe(install_env(full_install, tmp_path), packages)
    for module, file in found["files"].items():
        assert Path(file).is_relative_to(full_install / module), (module, file)
    assert Path(found["config_dir"]) == config


def test_every_installed_node_starts_from_the_install_space(full_install, tmp_path):
    exes = installed_executables(full_install)
    nodes = {name: exe for name, exe in exes.items() if name != "morpho"}
    logs = start_and_stop(full_install, tmp_path, nodes,
                          ready={"state_estimator": "mocap /mocap/pose",
                                 "trajectory_generator": "hover.yaml"})
    assert "mocap /mocap/pose" in logs["state_estimator"]
    assert "hover.yaml" in logs["trajectory_generator"]


def test_the_installed_morpho_command_reads_the_installed_vehicle(full_install, tmp_path):
    exe = installed_executables(full_install)["morpho"]
    proc = subprocess.run([interpreter(exe), "-S", str(exe), "design", "--json"], cwd=tmp_path,
                          env=install_env(full_install, tmp_path), capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-4000:]
    report = json.loads(proc.stdout)
    assert report["vehicle"] == "MorphoCopter(4-2)"
    assert Path(report["source"]) == share_config(full_install) / "vehicles" / "morphocopter_4_2.yaml"


def test_packages_up_to_morpho_control_run_with_their_config(tmp_path):
    """The issue's case: a partial build (here merged) has the config its nodes read."""
    install = colcon_build(tmp_path / "ws", "--packages-up-to", "morpho_control", "--merge-install")
    site = install / "lib" / PYVER / "site-packages"
    assert sorted(p.name for p in site.glob("morpho_*") if p.is_dir() and p.name.isidentifier()) == \
        ["morpho_config", "morpho_control", "morpho_model", "morpho_msgs_py"]
    found = probe(install_env(install, tmp_path / "home"), ["morpho_control"])
    assert Path(found["files"]["morpho_control"]).is_relative_to(site)
    assert Path(found["config_dir"]) == install / "share" / "morpho_config" / "config"
    exes = installed_executables(install)
    assert set(exes) == console_scripts()["morpho_control"]
    start_and_stop(install, tmp_path / "home", exes)


def test_symlink_install_links_the_checkout_config(tmp_path):
    install = colcon_build(tmp_path / "ws", "--packages-up-to", "morpho_model", "--symlink-install")
    config = share_config(install)
    vehicle = config / "vehicles" / "morphocopter_4_2.yaml"
    assert vehicle.is_symlink() and vehicle.resolve() == (REPO / "config" / "vehicles" / "morphocopter_4_2.yaml")
    found = probe(install_env(install, tmp_path / "home"), ["morpho_model"])
    # a symlink install runs the checkout's sources, which use the checkout's config/
    assert Path(found["files"]["morpho_model"]).resolve().is_relative_to(SRC / "morpho_model")
    assert Path(found["config_dir"]) == REPO / "config"
