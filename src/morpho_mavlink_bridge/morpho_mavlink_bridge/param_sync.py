"""Keep a set of PX4 parameters at target values over MAVLink's parameter protocol.

Pure (no rclpy, no sockets). :class:`ParamSync` reads each parameter's original value
(PARAM_REQUEST_READ), sends PARAM_SET for every target that differs from what PX4 last
confirmed, counts a set as done only when PX4's PARAM_VALUE echoes the value, resends after
``timeout_s`` up to ``retries`` times, and gives the originals back as the restore targets.
The schedule itself (which values, when) is the bridge core's; see docs/px4_bridge.md
"Gain and geometry scheduling".

Values travel as float32 (PX4 stores float32; INT32 parameters are packed bytewise into the
float field, MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), so "equal" means equal after a
round trip through float32.
"""
from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field

from .mav import mavlink2

REAL32 = mavlink2.MAV_PARAM_TYPE_REAL32
INT32 = mavlink2.MAV_PARAM_TYPE_INT32

#: PX4's own min/max of every parameter the bridge reads or writes (regex on the name ->
#: (lo, hi, where PX4 defines it)). A value PX4 reports outside it (NaN, inf, 1e30) is not a
#: setting anyone made: it is never taken as an original, never restored, never written to the
#: backup file; a PARAM_SET outside it is never sent. Any other name: finite only.
PX4_RANGES: tuple[tuple[str, float, float, str], ...] = (
    (r"MC_(ROLL|PITCH)RATE_K", 0.01, 5.0, "mc_rate_control_params.c: @min 0.01 @max 5.0"),
    (r"CA_ROTOR_COUNT", 0.0, 12.0, "control_allocator/module.yaml: enum of rotor counts (0..8 in v1.14/v1.15)"),
    (r"CA_ROTOR\d+_P[XYZ]", -100.0, 100.0, "control_allocator/module.yaml: min -100 max 100 [m]"),
    (r"CA_ROTOR\d+_A[XYZ]", -100.0, 100.0, "control_allocator/module.yaml: min -100 max 100"),
    (r"CA_ROTOR\d+_CT", 0.0, 100.0, "control_allocator/module.yaml: min 0 max 100"),
    (r"CA_ROTOR\d+_KM", -1.0, 1.0, "control_allocator/module.yaml: min -1 max 1"),
    (r"COM_PREARM_MODE", 0.0, 2.0, "commander: enum 0 disabled, 1 safety button, 2 always"),
)


def param_range(name: str) -> tuple[float, float, str] | None:
    for pattern, lo, hi, where in PX4_RANGES:
        if re.fullmatch(pattern, name):
            return lo, hi, where
    return None


def implausible(name: str, value: float) -> str | None:
    """None if ``value`` is a plausible value of PX4 parameter ``name``, else why not."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return f"{value!r} is not a number"
    if not math.isfinite(v):
        return f"{v!r} is not finite"
    r = param_range(name)
    if r is not None and not r[0] <= v <= r[1]:
        return f"{v:g} is outside PX4's range {r[0]:g}..{r[1]:g} ({r[2]})"
    return None


def f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", float(x)))[0]


def decode_value(value: float, param_type: int) -> float:
    """PARAM_VALUE.param_value as a number (INT32: the float field's bytes are the integer)."""
    if param_type in (INT32, mavlink2.MAV_PARAM_TYPE_UINT32, mavlink2.MAV_PARAM_TYPE_INT16,
                      mavlink2.MAV_PARAM_TYPE_UINT16, mavlink2.MAV_PARAM_TYPE_INT8,
                      mavlink2.MAV_PARAM_TYPE_UINT8):
        return float(struct.unpack("<i", struct.pack("<f", float(value)))[0])
    return float(value)


def encode_value(value: float, param_type: int) -> float:
    if param_type == INT32:
        return struct.unpack("<f", struct.pack("<i", int(round(value))))[0]
    return f32(value)


def same(a: float | None, b: float | None) -> bool:
    return a is not None and b is not None and f32(a) == f32(b)


@dataclass
class _Param:
    name: str
    ptype: int = REAL32
    original: float | None = None
    confirmed: float | None = None          # PX4's value as last reported
    target: float | None = None
    sent_value: float | None = None
    sent_t: float | None = None
    tries: int = 0
    reading: bool = False
    failed: str = ""
    last_bad: str = ""                      # why PX4's last implausible report of it was refused


@dataclass
class SyncConfig:
    timeout_s: float = 0.3                  # no PARAM_VALUE this long: resend
    retries: int = 5                        # resends before a parameter counts as failed
    max_in_flight: int = 8                  # PARAM_SETs / READs outstanding at once (link budget)

    def __post_init__(self):
        if not self.timeout_s > 0 or self.retries < 0 or self.max_in_flight < 1:
            raise ValueError("param sync: timeout_s > 0, retries >= 0, max_in_flight >= 1")


@dataclass
class ParamSync:
    names: list[str]
    cfg: SyncConfig = field(default_factory=SyncConfig)

    def __post_init__(self):
        self.params = {n: _Param(n) for n in self.names}
        self.started = False
        self.sets_sent = 0
        self.resends = 0
        #: implausible values PX4 reported or the bridge refused to send: (name, value, why),
        #: drained by the caller (logged as errors); ``rejected`` counts them all
        self.rejections: list[tuple[str, float, str]] = []
        self.rejected = 0

    # --- reading the originals -----------------------------------------------------------------
    def start(self) -> None:
        """Read every parameter (again): after link-up, or when PX4 may have changed them."""
        self.started = True
        for p in self.params.values():
            p.reading, p.tries, p.sent_t, p.failed, p.last_bad = True, 0, None, "", ""

    @property
    def originals_known(self) -> bool:
        return self.started and all(p.original is not None for p in self.params.values())

    def failed(self) -> list[str]:
        return [f"{p.name} ({p.failed})" for p in self.params.values() if p.failed]

    def originals(self) -> dict[str, float]:
        return {n: p.original for n, p in self.params.items() if p.original is not None}

    def adopt_originals(self, values: dict[str, float]) -> None:
        """Originals from a backup (a bridge that died before restoring): they win over PX4's.
        An implausible one is not adopted (PX4's own value is read instead)."""
        for n, v in values.items():
            if n in self.params:
                why = implausible(n, v)
                if why is not None:
                    self._reject(n, v, f"backup value {why}: not restored")
                    continue
                self.params[n].original = float(v)

    def _reject(self, name: str, value, why: str) -> None:
        self.rejected += 1
        self.rejections.append((name, value, why))

    # --- targets ---------------------------------------------------------------------------------
    def set_targets(self, values: dict[str, float]) -> None:
        for n, v in values.items():
            p = self.params[n]
            if p.target is None or not same(p.target, v):
                p.target = float(v)
                if not same(p.confirmed, v):
                    p.tries, p.failed = 0, ""

    def restore_targets(self) -> None:
        self.set_targets(self.originals())

    def in_sync(self, names=None) -> bool:
        """Every target (of ``names``) confirmed by PX4."""
        ps = [self.params[n] for n in names] if names is not None else self.params.values()
        return self.originals_known and all(p.target is None or same(p.confirmed, p.target) for p in ps)

    def out_of_sync(self) -> list[str]:
        return [f"{p.name}: PX4 {p.confirmed!r}, wanted {p.target!r}" for p in self.params.values()
                if p.target is not None and not same(p.confirmed, p.target)]

    # --- protocol --------------------------------------------------------------------------------
    def on_param_value(self, name: str, value: float, param_type: int) -> bool:
        """A PARAM_VALUE from PX4; True if it is one of ours."""
        p = self.params.get(name)
        if p is None:
            return False
        v = decode_value(value, param_type)
        why = implausible(name, v)
        if why is not None:
            # not PX4's setting: never an original, never "confirmed", so a flood of them changes
            # nothing. A read keeps asking; answered only like this it fails (poll), which
            # blocks scheduling and arming with the reason
            self._reject(name, v, f"PX4 reports {why}")
            p.last_bad = why
            return True
        p.ptype = param_type
        p.confirmed = v
        if p.reading:
            p.reading, p.sent_t, p.tries = False, None, 0
            if p.original is None:
                p.original = v
        if p.sent_value is not None and same(v, p.sent_value):
            p.sent_value, p.sent_t, p.tries = None, None, 0
        return True

    def on_link_lost(self) -> None:
        """Nothing PX4 said before is trusted after the link comes back: read again."""
        for p in self.params.values():
            p.confirmed, p.sent_value, p.sent_t = None, None, None

    def poll(self, t: float) -> list[tuple]:
        """What to send now: ('read', name) and ('set', name, wire_value, type)."""
        out = []
        in_flight = sum(1 for p in self.params.values()
                        if p.sent_t is not None and t - p.sent_t < self.cfg.timeout_s)
        for p in self.params.values():
            if len(out) + in_flight >= self.cfg.max_in_flight:
                break
            if p.failed or (p.sent_t is not None and t - p.sent_t < self.cfg.timeout_s):
                continue
            if p.reading:
                if p.tries > self.cfg.retries:
                    p.failed = (f"PX4 reports {p.last_bad}: not taken as the original, nothing scheduled"
                                if p.last_bad else "no answer to PARAM_REQUEST_READ")
                    p.reading = False
                    continue
                p.tries += 1
                p.sent_t = t
                out.append(("read", p.name))
            elif p.original is not None and p.target is not None and not same(p.confirmed, p.target):
                why = implausible(p.name, p.target)
                if why is not None:                 # the one place a PARAM_SET is made: checked first
                    p.failed = f"PARAM_SET {why}: not sent"
                    self._reject(p.name, p.target, p.failed)
                    continue
                if p.tries > self.cfg.retries:
                    p.failed = f"PARAM_SET {p.target:g} not confirmed after {p.tries} tries"
                    continue
                self.resends += int(p.tries > 0)
                p.tries += 1
                p.sent_t, p.sent_value = t, f32(p.target) if p.ptype != INT32 else p.target
                self.sets_sent += 1
                out.append(("set", p.name, encode_value(p.target, p.ptype), p.ptype))
        return out
