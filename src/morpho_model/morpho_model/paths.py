"""Where the stack finds its shipped configuration (vehicle, params, missions, worlds).

Order: the ``MORPHO_CONFIG_DIR`` environment variable; the ``config/`` folder of the
source checkout this module lives in (a virtualenv with editable installs); the share
directory of ``morpho_bringup`` in a colcon/ament install.
"""
from __future__ import annotations

import os
from pathlib import Path

DEFAULT_VEHICLE = "vehicles/morphocopter_4_2.yaml"


def config_dir() -> Path:
    """Return the configuration directory, or raise FileNotFoundError saying where it looked."""
    tried = []
    env = os.environ.get("MORPHO_CONFIG_DIR")
    if env:
        if Path(env, DEFAULT_VEHICLE).is_file():
            return Path(env)
        tried.append(f"MORPHO_CONFIG_DIR={env}")
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "config"
        if (candidate / DEFAULT_VEHICLE).is_file():
            return candidate
    tried.append(f"parents of {Path(__file__).resolve()}")
    try:
        from ament_index_python.packages import get_package_share_directory

        share = Path(get_package_share_directory("morpho_bringup")) / "config"
        if (share / DEFAULT_VEHICLE).is_file():
            return share
        tried.append(str(share))
    except Exception as exc:  # ament index missing or package not installed
        tried.append(f"ament index ({exc.__class__.__name__})")
    raise FileNotFoundError("MorphoCopter config directory not found; looked in: " + "; ".join(tried))


def config_path(relative: str) -> Path:
    """Path of a shipped config file, e.g. ``config_path('missions/hover.yaml')``."""
    return config_dir() / relative


def default_vehicle_path() -> Path:
    return config_path(DEFAULT_VEHICLE)
