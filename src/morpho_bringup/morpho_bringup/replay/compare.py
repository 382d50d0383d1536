"""Comparing a replayed output with the recorded one: tolerances, checks, the report."""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .topics import ANGLE_FIELDS, ATT_SP, AXES, FOLD_SP, ODOM, ROTATION_FIELDS, TRAJ_SP, WRENCH


# --------------------------------------------------------------------------------------------
# tolerances and comparison
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Tolerance:
    """|got - expected| <= atol + rtol |expected| per component (angle for rotations)."""

    atol: float
    rtol: float = 0.0

    def allowed(self, expected: float) -> float:
        return self.atol + self.rtol * abs(expected)


#: Default tolerances per (topic, field) (docs/rosbags.md, "Measured mismatch"). Set when the
#: controllers ran on timers and which inputs a tick had seen was a guess; now that every
#: output names its triggering sample, the golden bags replay far inside them (estimator and
#: trajectory generator to 1e-7 or better, the controllers to 3 % of these at most). They
#: are kept as the margin for bags of real flights, and a 10 % gain change still fails. A
#: replay passes with at most ``ReplayReport.max_glitch_fraction`` of its outputs over them
#: (none by more than ``max_glitch_ratio`` times).
DEFAULT_TOLERANCES: dict[tuple[str, str], Tolerance] = {
    (ATT_SP, "f_des_over_m_ned"): Tolerance(0.03),         # m/s^2
    (ATT_SP, "R_des"): Tolerance(0.004),                   # rad
    (WRENCH, "thrust_n"): Tolerance(0.02),                 # N
    (WRENCH, "torque_frd"): Tolerance(0.003),              # N m
    (ODOM, "pos_ned"): Tolerance(1e-6),                    # m
    (ODOM, "vel_ned"): Tolerance(1e-5),                    # m/s
    (ODOM, "attitude"): Tolerance(1e-6),                   # rad
    (ODOM, "omega_frd"): Tolerance(0.05),                  # rad/s (filtered differences of attitudes)
    (TRAJ_SP, "pos_ned"): Tolerance(1e-6),
    (TRAJ_SP, "vel_ned"): Tolerance(1e-5),
    (TRAJ_SP, "acc_ned"): Tolerance(1e-4),
    (TRAJ_SP, "yaw_rad"): Tolerance(1e-6),
    (TRAJ_SP, "yaw_rate_rad_s"): Tolerance(1e-5),
    (FOLD_SP, "alpha_rad"): Tolerance(1e-6),
    (FOLD_SP, "alpha_rate_rad_s"): Tolerance(1e-5),
}


@dataclass
class Check:
    """One compared component of one output message."""

    topic: str
    t: float
    field: str
    expected: Any
    got: Any
    error: float
    allowed: float

    @property
    def ok(self) -> bool:
        return self.error <= self.allowed

    @staticmethod
    def shown(v):
        """Rotation matrices are shown as quaternions (x, y, z, w)."""
        a = np.asarray(v) if isinstance(v, (list, tuple, np.ndarray)) else None
        if a is not None and a.shape == (3, 3):
            return Rotation.from_matrix(a).as_quat()
        return v

    def text(self) -> str:
        def fmt(v):
            v = self.shown(v)
            if isinstance(v, (list, tuple, np.ndarray)):
                return "[" + ", ".join(f"{float(x):.6g}" for x in v) + "]"
            return f"{float(v):.6g}" if isinstance(v, (int, float, np.floating)) else str(v)
        return (f"{self.topic} t={self.t:.3f} s field {self.field}: expected {fmt(self.expected)}, "
                f"got {fmt(self.got)} (error {self.error:.3g}, allowed {self.allowed:.3g})")


def _rotation_angle(R_a: np.ndarray, R_b: np.ndarray) -> float:
    c = (np.trace(R_a.T @ R_b) - 1.0) / 2.0
    return float(math.acos(max(-1.0, min(1.0, c))))


def compare_output(topic: str, t: float, expected: dict, got: dict | None,
                   tolerances: dict) -> list[Check]:
    """Checks of every field (vector fields per component) of one output message."""
    if got is None:
        return [Check(topic, t, "<message>", "published", "no output", math.inf, 0.0)]
    checks = []
    for name, exp in expected.items():
        tol = tolerances.get((topic, name), Tolerance(1e-6))
        val = got[name]
        if name in ROTATION_FIELDS:
            err = _rotation_angle(np.asarray(exp), np.asarray(val))
            checks.append(Check(topic, t, name + " (angle)", exp, val, err, tol.allowed(0.0)))
            continue
        e, g = np.atleast_1d(np.asarray(exp, float)), np.atleast_1d(np.asarray(val, float))
        for i in range(len(e)):
            d = g[i] - e[i]
            if name in ANGLE_FIELDS:
                d = (d + math.pi) % (2 * math.pi) - math.pi
            label = name if len(e) == 1 else f"{name}.{AXES[i] if len(e) == 3 else i}"
            checks.append(Check(topic, t, label, float(e[i]), float(g[i]), abs(float(d)), tol.allowed(e[i])))
    return checks


def _score(checks: list[Check]) -> float:
    """Largest error relative to what is allowed (inf for a missing output)."""
    s = 0.0
    for c in checks:
        if c.allowed <= 0.0:
            return math.inf if c.error > 0 else s
        s = max(s, c.error / c.allowed)
    return s


# --------------------------------------------------------------------------------------------
# report
# --------------------------------------------------------------------------------------------

@dataclass
class FieldStats:
    count: int = 0
    max_error: float = 0.0
    sum_sq: float = 0.0
    t_max: float | None = None
    allowed_min: float = math.inf
    exceeded: int = 0

    def add(self, c: Check) -> None:
        self.count += 1
        if math.isfinite(c.error):
            self.sum_sq += c.error ** 2
        if c.error > self.max_error or self.t_max is None:
            self.max_error, self.t_max = max(self.max_error, c.error), c.t
        self.allowed_min = min(self.allowed_min, c.allowed)
        self.exceeded += 0 if c.ok else 1

    @property
    def rms(self) -> float:
        return math.sqrt(self.sum_sq / self.count) if self.count else 0.0


@dataclass
class ReplayReport:
    """What a replay compared, where it first diverged, and per-field error statistics."""

    node: str
    bag: str
    driver: str                                   # "core" or "dds"
    outputs: dict = field(default_factory=dict)   # topic -> {"recorded", "compared", "skipped", "missing"}
    fields: dict = field(default_factory=dict)    # (topic, field) -> FieldStats
    first: Check | None = None
    divergences: int = 0
    alignment: dict = field(default_factory=dict)  # {"ticks", "off_default", "unrecorded", "dropped"}
    notes: list = field(default_factory=list)
    max_missing_fraction: float = 0.02
    #: isolated outputs over tolerance that still pass (unobservable node timing: a stall, a
    #: message the recorder missed); a behaviour change exceeds on many outputs
    max_glitch_fraction: float = 0.005
    max_glitch_ratio: float = 5.0
    #: and the RMS error of every field must stay below this fraction of its tolerance (the
    #: unchanged stack's golden bags stay below 0.003; a small but systematic change does not)
    max_rms_fraction: float = 0.25
    glitches: int = 0
    worst_ratio: float = 0.0

    def add(self, checks: list[Check]) -> None:
        over = [c for c in checks if not c.ok and c.field != "<message>"]
        if over:
            self.glitches += 1
            self.worst_ratio = max(self.worst_ratio, max(c.error / c.allowed if c.allowed > 0 else math.inf
                                                         for c in over))
        for c in checks:
            if c.field == "<message>":
                self.outputs[c.topic]["missing"] += 1
            else:
                self.fields.setdefault((c.topic, c.field), FieldStats()).add(c)
            if not c.ok and c.field != "<message>":
                self.divergences += 1
                if self.first is None:
                    self.first = c

    def missing_fraction(self, topic: str) -> float:
        o = self.outputs[topic]
        return o["missing"] / max(1, o["compared"])

    @property
    def compared(self) -> int:
        return sum(o["compared"] for o in self.outputs.values())

    @property
    def within_glitch_allowance(self) -> bool:
        return (self.glitches <= int(self.max_glitch_fraction * self.compared)
                and self.worst_ratio <= self.max_glitch_ratio)

    def rms_exceeded(self) -> list:
        return [(k, s) for k, s in self.fields.items() if s.rms > self.max_rms_fraction * s.allowed_min]

    @property
    def ok(self) -> bool:
        return (self.compared > 0 and (self.first is None or self.within_glitch_allowance)
                and not self.rms_exceeded()
                and all(self.missing_fraction(t) <= self.max_missing_fraction for t in self.outputs))

    def first_divergence(self) -> str:
        if self.first is not None:
            return self.first.text()
        for (t, f), s in self.rms_exceeded():
            return (f"{t} field {f}: RMS error {s.rms:.3g} over {s.count} outputs exceeds "
                    f"{self.max_rms_fraction:g} x the tolerance {s.allowed_min:.3g} (largest {s.max_error:.3g} "
                    f"at t={s.t_max:.3f} s)")
        for t in self.outputs:
            if self.missing_fraction(t) > self.max_missing_fraction:
                o = self.outputs[t]
                return (f"{t}: the replay produced no output for {o['missing']} of {o['compared']} "
                        f"recorded messages")
        if not sum(o["compared"] for o in self.outputs.values()):
            return "nothing was compared (no recorded outputs of this node in the bag)"
        return "none"

    def summary(self) -> str:
        lines = [f"replay of {self.node} ({self.driver}) on {self.bag}: "
                 f"{'OK' if self.ok else 'DIVERGED'}"]
        for t, o in self.outputs.items():
            lines.append(f"  {t}: {o['recorded']} recorded, {o['compared']} compared, "
                         f"{o['skipped']} skipped (warm-up/outside), {o['missing']} without a replayed output")
        if "off_default" in self.alignment:
            a = self.alignment
            lines.append(f"  input alignment: of {a['ticks']} outputs, {a['off_default']} matched side inputs other "
                         f"than the newest the recorder had received before the triggering sample")
            if a.get("unrecorded") or a.get("dropped"):
                lines.append(f"  triggering samples between them without a recorded output: {a['unrecorded']} "
                             f"replayed (not compared), {a['dropped']} taken as never received by the node")
        lines.append(f"  {'field':42s} {'max error':>11s} {'rms':>11s} {'allowed':>10s} {'over':>5s}  at t")
        for (t, f), s in self.fields.items():
            lines.append(f"  {t + ' ' + f:42s} {s.max_error:11.3g} {s.rms:11.3g} {s.allowed_min:10.3g} "
                         f"{s.exceeded:5d}  {s.t_max if s.t_max is not None else float('nan'):.3f}")
        lines.append(f"  first divergence: {self.first_divergence()}")
        if self.glitches:
            lines.append(f"  outputs over tolerance: {self.glitches} of {self.compared} (worst {self.worst_ratio:.2g}x "
                         f"the tolerance; {'within' if self.within_glitch_allowance else 'beyond'} the allowance of "
                         f"{100 * self.max_glitch_fraction:.1f} % isolated glitches up to {self.max_glitch_ratio:g}x)")
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)

    def to_dict(self) -> dict:
        f = self.first
        return {
            "node": self.node, "bag": self.bag, "driver": self.driver, "ok": self.ok,
            "outputs": self.outputs, "alignment": self.alignment, "notes": self.notes,
            "first_divergence": None if f is None else {
                "topic": f.topic, "t": f.t, "field": f.field, "expected": _jsonable(Check.shown(f.expected)),
                "got": _jsonable(Check.shown(f.got)), "error": f.error, "allowed": f.allowed},
            "divergences": self.divergences, "outputs_over_tolerance": self.glitches,
            "worst_ratio": self.worst_ratio,
            "fields": {f"{t} {name}": {"count": s.count, "max_error": s.max_error, "rms": s.rms,
                                       "allowed": s.allowed_min, "exceeded": s.exceeded, "t_max": s.t_max}
                       for (t, name), s in self.fields.items()},
        }


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return v
