"""Where the stack finds its shipped configuration (vehicle, params, missions, worlds).

The lookup belongs to the package that owns the configuration, ``morpho_config``
(:func:`morpho_config.config_dir`): ``MORPHO_CONFIG_DIR``, else the source checkout's
``config/`` (editable installs, ``colcon build --symlink-install``), else
``share/morpho_config/config`` through the ament index (a colcon install).
"""
from __future__ import annotations

from pathlib import Path

from morpho_config import DEFAULT_VEHICLE, config_dir

__all__ = ["DEFAULT_VEHICLE", "config_dir", "config_path", "default_vehicle_path"]


def config_path(relative: str) -> Path:
    """Path of a shipped config file, e.g. ``config_path('missions/hover.yaml')``."""
    return config_dir() / relative


def default_vehicle_path() -> Path:
    return config_path(DEFAULT_VEHICLE)
