"""Build and read diagnostic_msgs/DiagnosticArray status messages (no rclpy)."""
from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from .convert import sec_to_stamp

#: The standard topic every node's status also goes to (REP-107 / ROS diagnostics).
DIAGNOSTICS_TOPIC = "/diagnostics"

LEVELS = {"ok": DiagnosticStatus.OK, "warn": DiagnosticStatus.WARN,
          "error": DiagnosticStatus.ERROR, "stale": DiagnosticStatus.STALE}


def status_msg(t: float, name: str, level: str, message: str, values: dict) -> DiagnosticArray:
    """One DiagnosticStatus in an array; ``values`` become key/value strings."""
    st = DiagnosticStatus(level=LEVELS[level], name=name, message=message,
                          hardware_id="morphocopter",
                          values=[KeyValue(key=str(k), value=str(v)) for k, v in values.items()])
    arr = DiagnosticArray()
    arr.header.stamp = sec_to_stamp(t)
    arr.status = [st]
    return arr


def status_values(msg: DiagnosticArray, name: str | None = None) -> dict:
    """Key/values (plus 'level' and 'message') of the first status named ``name``."""
    for st in msg.status:
        if name is None or st.name == name:
            out = {kv.key: kv.value for kv in st.values}
            out["level"] = _level_int(st.level)
            out["message"] = st.message
            return out
    return {}


def mission_epoch(stamp_s: float, values: dict) -> float | None:
    """Where the mission clock was 0, from one trajectory generator status (its
    /morpho/trajectory/status or /diagnostics copy): the stamp minus the mission time ``t_s``
    while ``running``; None in any other state or without ``t_s``. The clock pauses when the
    generator stalls or freezes, so the first running status is the one to take."""
    if values.get("state") != "running":
        return None
    try:
        return float(stamp_s) - float(values["t_s"])
    except (KeyError, ValueError):
        return None


def _level_int(level) -> int:
    return int.from_bytes(level, "little") if isinstance(level, bytes) else int(level)


def level_name(level) -> str:
    """'ok' | 'warn' | 'error' | 'stale' of a DiagnosticStatus level (an int, or the byte rclpy gives)."""
    names = {_level_int(v): k for k, v in LEVELS.items()}
    n = _level_int(level)
    return names.get(n, f"level {n}")
