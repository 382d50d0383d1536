"""Where the MorphoCopter stack finds its shipped configuration.

The tree (``vehicles/``, ``params/``, ``missions/``, ``worlds/``, ``faults/``,
``scenarios/``, ``px4/``, ``dds/``) lives at the top of the source checkout as
``config/``. This package owns it: its ``config`` entry is a symlink to that tree and its
``setup.py`` installs every file under it into ``share/morpho_config/config``. Every
package that reads configuration depends on this one (through ``morpho_model``), so
``colcon build --packages-up-to <any node's package>`` installs the tree too.

:func:`config_dir` looks, in this order, at

1. the ``MORPHO_CONFIG_DIR`` environment variable (``morpho run`` sets it for its nodes);
2. the source checkout, when this module runs from it (an editable install such as the
   Makefile's virtualenv, or ``colcon build --symlink-install``);
3. ``share/morpho_config/config`` of the install space the ament index finds first on
   ``AMENT_PREFIX_PATH`` (``colcon build``, then ``ros2 run``).

A candidate counts only if it holds :data:`DEFAULT_VEHICLE`.
"""
from __future__ import annotations

import os
from pathlib import Path

PACKAGE = "morpho_config"
#: the environment variable that overrides the lookup
ENV_VAR = "MORPHO_CONFIG_DIR"
#: the default vehicle file, relative to the config directory; every complete tree has it
DEFAULT_VEHICLE = "vehicles/morphocopter_4_2.yaml"


def source_config_dir() -> Path | None:
    """The checkout's ``config/`` if this module is the source tree's (resolved), else None."""
    package_dir = Path(__file__).resolve().parent.parent     # src/morpho_config in a checkout
    candidate = package_dir / "config"
    if (package_dir / "package.xml").is_file() and (candidate / DEFAULT_VEHICLE).is_file():
        return candidate.resolve()
    return None


def installed_config_dir() -> Path:
    """``share/morpho_config/config`` through the ament index.

    Raises ``ImportError`` without ament_index_python, ``LookupError`` if no prefix on
    ``AMENT_PREFIX_PATH`` has this package, ``OSError`` if that variable is unset.
    """
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(PACKAGE)) / "config"


def config_dir() -> Path:
    """The configuration directory, or FileNotFoundError saying everywhere it looked."""
    tried = []
    env = os.environ.get(ENV_VAR)
    if env:
        if Path(env, DEFAULT_VEHICLE).is_file():
            return Path(env)
        tried.append(f"{ENV_VAR}={env}")
    source = source_config_dir()
    if source is not None:
        return source
    tried.append(f"no source checkout around {Path(__file__).resolve()}")
    try:
        share = installed_config_dir()
    except (ImportError, LookupError, OSError) as exc:
        tried.append(f"ament index: {PACKAGE} not found ({exc.__class__.__name__}: {exc})")
    else:
        if (share / DEFAULT_VEHICLE).is_file():
            return share
        tried.append(f"{share} (no {DEFAULT_VEHICLE})")
    raise FileNotFoundError("MorphoCopter config directory not found; looked in: " + "; ".join(tried))
