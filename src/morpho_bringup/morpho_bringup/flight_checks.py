"""The runner's in-flight checks, without ROS: is the vehicle lost, and why.

* :func:`sim_crash` reads the simulator's status (``/morpho/sim/status``): the plant's own
  crash detection (ground impact, wall contact, tilt).
* :class:`AttitudeWatch` watches the odometry: upside down (body z pointing up) for longer
  than ``hold_s`` while armed means the vehicle is lost, whatever reported it.
Both give one line naming the cause and the simulated time, or None.
"""
from __future__ import annotations

import math


def sim_crash(status: dict) -> str | None:
    """The crash the simulator reports in its status values, as one line (None: no crash)."""
    if status.get("crashed") != "true":
        return None
    t = status.get("crash_t_s") or status.get("t_s") or "?"
    return f"the simulator reports a crash at t = {t} s: {status.get('crash') or 'no cause given'}"


def tilt_rad(quat_xyzw) -> float:
    """Angle between body z (down, FRD) and world down (NED) for a body -> NED quaternion."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    n = x * x + y * y + z * z + w * w
    if not (math.isfinite(n) and n > 0.0):
        return math.nan
    r22 = 1.0 - 2.0 * (x * x + y * y) / n       # R[2, 2] = cos(tilt)
    return math.acos(min(1.0, max(-1.0, r22)))


class AttitudeWatch:
    """Upside down (tilt above ``limit_rad``, default 90 deg) for ``hold_s`` of simulated
    time while armed: :meth:`update` returns the cause once, then None."""

    def __init__(self, limit_rad: float = math.pi / 2, hold_s: float = 0.3):
        self.limit_rad, self.hold_s = float(limit_rad), float(hold_s)
        self._since: float | None = None
        self.reported = False

    def update(self, t: float, quat_xyzw, armed: bool) -> str | None:
        tilt = tilt_rad(quat_xyzw)
        if not armed or not tilt > self.limit_rad:
            self._since = None
            return None
        if self._since is None:
            self._since = t
        if t - self._since >= self.hold_s and not self.reported:
            self.reported = True
            return (f"vehicle upside down: tilt {math.degrees(tilt):.0f} deg since t = {self._since:.3f} s "
                    f"(odometry)")
        return None
