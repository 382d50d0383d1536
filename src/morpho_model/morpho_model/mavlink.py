"""pymavlink, always MAVLink 2: the one import point for every package (the bridge, the
simulated PX4, the benches).

``MAVLINK20=1`` must be in the environment before ``pymavlink.mavutil`` is first imported
(mavutil picks its dialect module at import time); setting it here, before the import, makes
every connection speak MAVLink 2 (the ODOMETRY extension field ``quality`` and the 24-bit
message ids need it). No rclpy, no sockets here.
"""
from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink2  # noqa: E402

__all__ = ["mavutil", "mavlink2", "encoder"]


def encoder(system_id: int, component_id: int) -> "mavlink2.MAVLink":
    """A MAVLink 2 encoder without a file: ``enc.<msg>_encode(...)`` builds message objects,
    ``msg.pack(enc)`` gives the bytes on the wire."""
    return mavlink2.MAVLink(None, srcSystem=int(system_id), srcComponent=int(component_id))
