"""Every package under src/ is a valid, complete ament_python package.

Layout, console scripts and READMEs; and every import of every package declared in its
package.xml (`test_every_import_is_declared`, rules below). `colcon build` and running
the installed executables: test_colcon_build.py.
"""
import ast
import subprocess
import sys
import xml.etree.ElementTree as ET
from configparser import ConfigParser
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml"))
EXECUTABLES = {
    "morpho_bringup": {"morpho", "visualizer"},
    "morpho_control": {"state_estimator", "position_controller", "attitude_controller"},
    "morpho_mavlink_bridge": {"px4_bridge"},
    "morpho_sim": {"sim"},
    "morpho_trajectory": {"trajectory_generator"},
}


def console_scripts(setup_py: Path) -> dict:
    tree = ast.parse(setup_py.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == "entry_points":
            eps = ast.literal_eval(node.value)
            return dict(s.replace(" ", "").split("=", 1) for s in eps.get("console_scripts", []))
    return {}


def test_all_eight_packages_exist():
    assert PACKAGES == ["morpho_bringup", "morpho_config", "morpho_control", "morpho_mavlink_bridge",
                        "morpho_model", "morpho_msgs_py", "morpho_sim", "morpho_trajectory"]


@pytest.mark.parametrize("pkg", PACKAGES)
def test_ament_python_layout(pkg):
    d = SRC / pkg
    root = ET.parse(d / "package.xml").getroot()
    assert root.get("format") == "3" and root.findtext("name") == pkg
    assert root.find("export/build_type").text == "ament_python"
    assert (d / "resource" / pkg).is_file() and (d / pkg / "__init__.py").is_file()
    cfg = ConfigParser()
    cfg.read(d / "setup.cfg")
    assert cfg["develop"]["script_dir"] == f"$base/lib/{pkg}"
    assert cfg["install"]["install_scripts"] == f"$base/lib/{pkg}"


@pytest.mark.parametrize("pkg", PACKAGES)
def test_console_scripts_point_at_real_functions(pkg):
    import importlib

    scripts = console_scripts(SRC / pkg / "setup.py")
    assert set(scripts) == EXECUTABLES.get(pkg, set())
    for target in scripts.values():
        module, func = target.split(":")
        assert callable(getattr(importlib.import_module(module), func))


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_package_has_a_readme_naming_each_module(pkg):
    readme = SRC / pkg / "README.md"
    assert readme.exists(), f"{pkg} has no README.md"
    text = readme.read_text()
    modules = sorted(p.name for p in (SRC / pkg / pkg).glob("*.py") if p.name != "__init__.py")
    missing = [m for m in modules if f"`{m}`" not in text]
    assert not missing, f"{readme} does not describe {missing}"


# --- every import declared in package.xml -------------------------------------------------
#
# Rules:
# * Every `import x` / `from x import ...` (absolute; at module level, inside functions, under
#   `if`, in try/except ImportError alike) and every `importlib.import_module("literal")` of a
#   package's modules (src/<pkg>/<pkg>/**/*.py) needs <depend> or <exec_depend>; of its tests
#   (src/<pkg>/test/**/*.py) one of those or <test_depend>.
# * Optional imports (try/except ImportError, e.g. mocap4r2_msgs, tf2_msgs) are declared like
#   any other: package.xml has no "optional", and a lab that runs `rosdep install` should get
#   the whole feature. The code still copes with them missing (this virtualenv has neither).
# * Not scanned: setup.py (setuptools is the ament_python build type's own tool) and imports
#   resolved from data at run time (importlib with a computed name; the recorder's message
#   classes are checked separately below).
# * Standard library (sys.stdlib_module_names) and the package itself are exempt.

#: Python (non-ROS) import name -> rosdep key. Keys as in ros/rosdistro rosdep/python.yaml
#: (checked at its commit 8468e88, 2026-08-22): pymavlink and rosbags have only the pip keys
#: `python3-pymavlink-pip` / `python3-rosbags-pip`; mcap has no key of its own and comes with
#: `mcap-ros2-support` (a pip key, which requires mcap).
PYTHON_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "PIL": "python3-pil",
    "pytest": "python3-pytest",
    "hypothesis": "python3-hypothesis",
    "pymavlink": "python3-pymavlink-pip",
    "rosbags": "python3-rosbags-pip",
    "mcap_ros2": "mcap-ros2-support",
    "mcap": "mcap-ros2-support",
    "tqdm": "python3-tqdm",
}
#: imported only by an optional path (``morpho sim campaign --scheduler``: Dask) and with no
#: rosdep key (ros/rosdistro rosdep/python.yaml at 8468e88 has none): pinned in
#: requirements.lock, installed with pip on a ROS install (docs/campaign.md)
PIP_ONLY = {"dask", "distributed"}
#: ROS packages released for Jazzy (jazzy/distribution.yaml) that have no wheel in this
#: virtualenv's ament index; their key is the package name, like every ROS package's.
ROS_PACKAGES_NOT_IN_VENV = {"tf2_msgs", "mocap4r2_msgs"}
RUN_TAGS = ("depend", "exec_depend")
TEST_TAGS = RUN_TAGS + ("test_depend",)


def ros_packages_in_venv() -> set:
    index = Path(sys.prefix) / "share" / "ament_index" / "resource_index" / "packages"
    return {p.name for p in index.iterdir()}


def rosdep_key(module: str, known_ros: set):
    """The rosdep key an absolute import's top-level module needs; None for the standard
    library; KeyError for a module nobody has mapped yet."""
    if module in sys.stdlib_module_names:
        return None
    if module in known_ros:
        return module
    if module in PIP_ONLY:
        return None
    return PYTHON_KEYS[module]


def imported_modules(path: Path):
    """(line, top-level module) of every absolute import in a file, nested ones included."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            names = [node.module] if node.level == 0 and node.module else []
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr == "import_module" and isinstance(node.func.value, ast.Name)
              and node.func.value.id == "importlib" and node.args
              and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            names = [node.args[0].value]
        else:
            continue
        for name in names:
            yield node.lineno, name.split(".")[0]


def declared(pkg: str, tags) -> set:
    root = ET.parse(SRC / pkg / "package.xml").getroot()
    return {e.text.strip() for tag in tags for e in root.findall(tag)}


def undeclared_imports(pkg: str) -> list:
    known_ros = ros_packages_in_venv() | set(PACKAGES) | ROS_PACKAGES_NOT_IN_VENV
    problems = []
    for sub, tags in ((pkg, RUN_TAGS), ("test", TEST_TAGS)):
        have = declared(pkg, tags)
        for path in sorted((SRC / pkg / sub).rglob("*.py")):
            first_line = {}
            for line, module in imported_modules(path):
                first_line[module] = min(line, first_line.get(module, line))
            for module, line in sorted(first_line.items()):
                if module == pkg:
                    continue
                where = f"{pkg}: {path.relative_to(SRC / pkg)}:{line} imports {module}"
                try:
                    key = rosdep_key(module, known_ros)
                except KeyError:
                    problems.append(f"{where}: no rosdep key known (add it to PYTHON_KEYS)")
                    continue
                if key is not None and key not in have:
                    problems.append(f"{where}: package.xml lacks <{'|'.join(tags)}>{key}<")
    return problems


def test_import_scan_sees_nested_optional_and_dynamic_imports(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("import os.path\nfrom . import sibling\n"
                 "def f():\n    try:\n        from tf2_msgs.msg import TFMessage\n"
                 "    except ImportError:\n        pass\n"
                 "    import importlib\n    importlib.import_module('rosbags.rosbag2')\n")
    assert sorted(m for _, m in imported_modules(f)) == ["importlib", "os", "rosbags", "tf2_msgs"]
    known = ros_packages_in_venv() | ROS_PACKAGES_NOT_IN_VENV
    assert [rosdep_key(m, known) for m in ("os", "tf2_msgs", "rosbags", "rclpy", "yaml")] == \
        [None, "tf2_msgs", "python3-rosbags-pip", "rclpy", "python3-yaml"]
    with pytest.raises(KeyError):
        rosdep_key("some_unmapped_module", known)


@pytest.mark.parametrize("pkg", PACKAGES)
def test_every_import_is_declared(pkg):
    problems = undeclared_imports(pkg)
    assert not problems, "\n".join(problems)


def test_recorded_message_packages_are_declared_by_bringup():
    """The recorder imports recorded topics' message classes by name at run time and writes
    /tf and /tf_static itself: every message package of the topic contract is bringup's."""
    from morpho_msgs_py.topics import TOPICS

    needed = {t.type.split("/")[0] for t in TOPICS.values()}
    missing = needed - declared("morpho_bringup", RUN_TAGS)
    assert not missing, f"morpho_bringup/package.xml lacks <exec_depend> on {sorted(missing)}"


def run_closure(pkg: str) -> set:
    """The workspace packages `pkg` needs at run time, recursively."""
    seen, todo = set(), [pkg]
    while todo:
        for dep in declared(todo.pop(), RUN_TAGS) & set(PACKAGES):
            if dep not in seen:
                seen.add(dep)
                todo.append(dep)
    return seen


@pytest.mark.parametrize("pkg", sorted(EXECUTABLES))
def test_every_executable_reaches_the_config_package(pkg):
    """`colcon build --packages-up-to <pkg>` installs the config tree its nodes read."""
    assert "morpho_config" in run_closure(pkg)


# --- layers: the bridge and the simulated vehicle stand on morpho_model ----------------------

#: modules -> the packages they must not load, even indirectly: the bridge and the simulated
#: vehicle (plant, sensors, the simulated PX4 and its node) use the vehicle-hardware layer of
#: morpho_model (frames, fold servo and wiring, PX4's mixer), never the controllers; the
#: simulated PX4 stays independent of the bridge it is tested against, and the bridge of it.
LAYERS = {
    ("morpho_mavlink_bridge.px4_bridge_node",): ("morpho_control", "morpho_sim", "morpho_trajectory"),
    ("morpho_sim.sim_node", "morpho_sim.px4_sitl", "morpho_sim.plant", "morpho_sim.sensors",
     "morpho_sim.faults", "morpho_sim.mismatch"): ("morpho_control", "morpho_mavlink_bridge", "morpho_trajectory"),
}


@pytest.mark.parametrize("modules", list(LAYERS), ids=lambda m: m[0])
def test_layers(modules):
    forbidden = LAYERS[modules]
    code = ("import importlib, sys\n"
            f"for m in {list(modules)!r}: importlib.import_module(m)\n"
            f"print(sorted(n for n in sys.modules if n.split('.')[0] in {list(forbidden)!r}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]", f"{modules} load {out.stdout.strip()}"
