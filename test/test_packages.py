"""Every package under src/ is a valid ament_python package whose executables exist.

(`colcon build` itself needs colcon, which the test venv does not carry; this checks
what colcon and `ros2 run` rely on.)
"""
import ast
import xml.etree.ElementTree as ET
from configparser import ConfigParser
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("*/package.xml"))
EXECUTABLES = {
    "morpho_bringup": {"morpho"},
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


def test_all_seven_packages_exist():
    assert PACKAGES == ["morpho_bringup", "morpho_control", "morpho_mavlink_bridge", "morpho_model",
                        "morpho_msgs_py", "morpho_sim", "morpho_trajectory"]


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
