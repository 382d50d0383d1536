"""Which PX4 is on the other end, and which setpoint modes it can fly.

Pure (no rclpy, no sockets). The bridge asks for AUTOPILOT_VERSION at link-up
(MAV_CMD_REQUEST_MESSAGE) and checks its setpoint mode against the answer before it streams
anything; the table is docs/px4_bridge.md "Modes and PX4 versions".
"""
from __future__ import annotations

from dataclasses import dataclass

from .mav import mavlink2

SETPOINT_MODES = ("actuator_control", "attitude_rates", "attitude", "rates_scheduled")
MODE_CHOICES = ("auto",) + SETPOINT_MODES

#: PX4 dropped SET_ACTUATOR_CONTROL_TARGET (and the mixer files) in v1.14; the control
#: allocator whose CA_ROTOR* geometry and normalisation ``rates_scheduled`` models is the
#: only allocation path from v1.14 on.
V1_14 = (1, 14, 0)

#: the PX4 releases the project knows: the attitude modes are documented from v1.10, the
#: simulated PX4 models v1.13-v1.16 (docs/px4_bridge.md "Modes and PX4 versions"), and main
#: reports the next minor (1.17) as dev/alpha. Anything else (0.0.0, 255.255.255, 2.x, another
#: autopilot's numbering) is not a PX4 the bridge can reason about: refused.
PX4_VERSION_MIN = (1, 10, 0)
PX4_VERSION_MAX = (1, 17, 255)

_FW_TYPES = {mavlink2.FIRMWARE_VERSION_TYPE_DEV: "dev", mavlink2.FIRMWARE_VERSION_TYPE_ALPHA: "alpha",
             mavlink2.FIRMWARE_VERSION_TYPE_BETA: "beta", mavlink2.FIRMWARE_VERSION_TYPE_RC: "rc",
             mavlink2.FIRMWARE_VERSION_TYPE_OFFICIAL: ""}


@dataclass(frozen=True)
class AutopilotInfo:
    version: tuple[int, int, int]
    fw_type: int
    capabilities: int

    @property
    def text(self) -> str:
        kind = _FW_TYPES.get(self.fw_type, f"type {self.fw_type}")
        return ".".join(str(v) for v in self.version) + (f" ({kind})" if kind else "")


def decode_sw_version(flight_sw_version: int) -> tuple[tuple[int, int, int], int]:
    """PX4's packing: major << 24 | minor << 16 | patch << 8 | FIRMWARE_VERSION_TYPE."""
    v = int(flight_sw_version) & 0xFFFFFFFF
    return ((v >> 24) & 0xFF, (v >> 16) & 0xFF, (v >> 8) & 0xFF), v & 0xFF


def info_from_msg(msg) -> AutopilotInfo:
    version, fw_type = decode_sw_version(msg.flight_sw_version)
    return AutopilotInfo(version, fw_type, int(msg.capabilities))


def implausible_version(info: AutopilotInfo) -> str | None:
    """None for a PX4 release the project knows, else the one-line reason it is refused."""
    v = ".".join(str(x) for x in info.version)
    if info.fw_type not in _FW_TYPES:
        return (f"AUTOPILOT_VERSION reports {v} with release type {info.fw_type} (flight_sw_version's low byte "
                "is none of FIRMWARE_VERSION_TYPE dev/alpha/beta/rc/official): not a PX4 version")
    if not PX4_VERSION_MIN <= tuple(info.version) <= PX4_VERSION_MAX:
        lo, hi = (".".join(str(x) for x in b[:2]) for b in (PX4_VERSION_MIN, PX4_VERSION_MAX))
        return (f"AUTOPILOT_VERSION reports PX4 {v}: not a PX4 release the bridge knows (v{lo} .. v{hi}); "
                "check target_system / fcu_url (is this PX4?) or its firmware")
    return None


def why_not(mode: str, info: AutopilotInfo | None) -> str | None:
    """None if ``mode`` works on this PX4 (or the version is unknown), else the reason."""
    if info is None:
        return None
    if mode == "actuator_control" and info.version >= V1_14:
        return "SET_ACTUATOR_CONTROL_TARGET was removed in PX4 v1.14"
    if mode == "rates_scheduled" and info.version < V1_14:
        return ("needs PX4's control allocator (v1.14+), whose CA_ROTOR* geometry and "
                "normalisation the gain schedule models")
    return None


def usable_modes(info: AutopilotInfo | None) -> list[str]:
    return [m for m in SETPOINT_MODES if why_not(m, info) is None]


def default_mode(info: AutopilotInfo) -> str:
    """``auto``: torque and thrust through PX4's mixer (the paper's control structure) where PX4
    still takes them over MAVLink (up to v1.13), else the scheduled rate mode."""
    return "actuator_control" if info.version < V1_14 else "rates_scheduled"


def resolve_mode(requested: str, info: AutopilotInfo | None) -> tuple[str | None, str | None]:
    """(mode to fly, None) or (None, one error naming the version and the modes that work)."""
    if requested == "auto":
        if info is None:
            return None, ("setpoint_mode auto: the flight controller did not answer AUTOPILOT_VERSION, "
                          f"so its PX4 version is unknown; set setpoint_mode to one of {list(SETPOINT_MODES)}")
        return default_mode(info), None
    reason = why_not(requested, info)
    if reason is None:
        return requested, None
    return None, (f"setpoint_mode {requested} does not work on PX4 {info.text}: {reason}; "
                  f"modes that work: {', '.join(usable_modes(info))}")
