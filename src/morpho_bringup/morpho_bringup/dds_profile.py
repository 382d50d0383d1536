"""The stack's Fast DDS profile (``config/dds/fastdds_profiles.xml``) and how processes get it.

Fast DDS's reliable writers send a heartbeat every 3 s by default, and a reliable reader
delivers in order: one lost sample holds back all later samples of its writer until the next
heartbeat starts the repair. The profile shortens the heartbeat period to 20 ms (the file
says why in full). Fast DDS 2.14 reads the profile file named by
``FASTRTPS_DEFAULT_PROFILES_FILE`` once per process, when the process creates its first
DDS participant: set it before ``rclpy.init``, or pass it in a child's environment.
"""
from __future__ import annotations

import os
from pathlib import Path

#: the profile, relative to the configuration directory (morpho_model.paths.config_dir)
PROFILE = "dds/fastdds_profiles.xml"
#: the variable Fast DDS 2.14 (Jazzy) reads
ENV_VAR = "FASTRTPS_DEFAULT_PROFILES_FILE"
#: a profile the user chose under either name (Fast DDS 3 reads the second) wins over ours
USER_VARS = (ENV_VAR, "FASTDDS_DEFAULT_PROFILES_FILE")


def profile_path(cfg_dir: str | Path | None = None) -> Path:
    """The profile file: ``cfg_dir``'s when it has one, else the installed configuration's
    (FileNotFoundError naming both when neither has it)."""
    from morpho_model.paths import config_dir

    candidates = ([Path(cfg_dir) / PROFILE] if cfg_dir else []) + [config_dir() / PROFILE]
    for path in candidates:
        if path.is_file():
            return path.resolve()
    raise FileNotFoundError("Fast DDS profile missing; looked for " + ", ".join(map(str, candidates)))


def with_profile(env: dict, cfg_dir: str | Path | None = None) -> dict:
    """A copy of ``env`` that points Fast DDS at the stack's profile, unless ``env`` already
    names a profile file of its own (the user's choice is kept)."""
    env = dict(env)
    if not any(env.get(v) for v in USER_VARS):
        env[ENV_VAR] = str(profile_path(cfg_dir))
    return env


def apply_to_this_process() -> None:
    """Set the profile for DDS participants this process (and its children) will create."""
    os.environ.update(with_profile(os.environ))
