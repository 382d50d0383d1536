"""When the simulation may step: lockstep with the flight stack, as PX4 SITL is with Gazebo.

No rclpy, no sockets, no clock of its own: the node tells it what it sent and received and
when (wall-clock seconds), and asks whether it may advance.

* Every IMU sample the simulated PX4 sends (HIGHRES_IMU, key = its ``time_usec``) and
  every mocap pose the simulator publishes (key = its stamp in ms) is remembered for a
  while.
* A setpoint that carries the time of such a sample answers it: SET_ACTUATOR_CONTROL_TARGET
  ``time_usec`` an IMU sample (the attitude loop runs on the IMU), SET_ATTITUDE_TARGET
  ``time_boot_ms`` a mocap pose (the position loop runs on the mocap). px4_bridge stamps
  its setpoints that way when the FCU's clock is the ROS clock (``imu_stamp`` fcu).
* The first answer engages the lockstep on that kind of sample: from then on the
  simulation does not step past a sample of that kind until its answer is in, or until
  ``timeout_s`` of wall-clock time has passed (counted in :attr:`timeouts`; the lockstep
  then lets the simulation run free, paced by its speed, until the next answer engages it
  again). So a slow or busy machine slows simulated time instead of starving the
  controllers, and a stack that stops answering (a node killed, a failsafe) costs one
  timeout, not one per sample.
* The wall time from sending a sample to its answer is the stack's latency on the wire:
  IMU -> actuator setpoint, or mocap pose -> attitude setpoint.
"""
from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

KINDS = ("imu", "mocap")


@dataclass
class _Awaited:
    kind: str
    key: int
    wall_s: float


class Lockstep:
    """See the module docstring. ``remember``: how many recent samples of each kind can still
    be matched by a late answer."""

    def __init__(self, timeout_s: float = 0.5, remember: int = 64):
        if not (math.isfinite(timeout_s) and timeout_s > 0.0):
            raise ValueError(f"timeout_s must be a positive number of seconds, got {timeout_s!r}")
        self.timeout_s = float(timeout_s)
        self.remember = int(remember)
        self.engaged: str | None = None
        self.awaiting: _Awaited | None = None
        self._sent: dict[str, OrderedDict] = {k: OrderedDict() for k in KINDS}
        self._answered_once = {k: False for k in KINDS}
        self.latency_s: dict[str, list[float]] = {k: [] for k in KINDS}
        self.timeouts = 0
        self.timeout_at_s: list[float] = []     # sample time of each timeout (missed control periods)
        self.unanswered = {k: 0 for k in KINDS}
        self.events: list[str] = []

    # --- what the simulation sent ----------------------------------------------------------
    def sent(self, kind: str, key: int, wall_s: float) -> None:
        """A sample of ``kind`` with time ``key`` went out at ``wall_s``."""
        sent = self._sent[kind]
        sent[int(key)] = float(wall_s)
        while len(sent) > self.remember:
            sent.popitem(last=False)
            if self._answered_once[kind]:
                self.unanswered[kind] += 1
        if self.engaged == kind:
            self.awaiting = _Awaited(kind, int(key), float(wall_s))

    # --- what the stack answered -------------------------------------------------------------
    def answered(self, kind: str, key: int, wall_s: float) -> bool:
        """A setpoint answering the ``kind`` sample with time ``key`` arrived at ``wall_s``.
        False if no remembered sample has that time (not a lockstep answer)."""
        sent_wall = self._sent[kind].pop(int(key), None)
        if sent_wall is None:
            return False
        self.latency_s[kind].append(float(wall_s) - sent_wall)
        self._answered_once[kind] = True
        if self.engaged != kind:
            self.engaged = kind
            self.events.append(f"lockstep engaged on {kind} samples")
        a = self.awaiting
        if a is not None and a.kind == kind and int(key) >= a.key:
            self.awaiting = None
        return True

    # --- may the simulation step? -------------------------------------------------------------
    def blocked(self, wall_s: float) -> bool:
        """True while an answer is awaited and its wall-clock wait has not run out; a wait
        that has run out is counted, and the lockstep runs free until the next answer."""
        a = self.awaiting
        if a is None:
            return False
        if wall_s - a.wall_s < self.timeout_s:
            return True
        self.timeouts += 1
        self.timeout_at_s.append(a.key * (1e-6 if a.kind == "imu" else 1e-3))
        self.events.append(f"lockstep timeout: no answer to the {a.kind} sample at "
                           f"{a.key * (1e-6 if a.kind == 'imu' else 1e-3):.3f} s within "
                           f"{self.timeout_s:.2f} s wall time; running free until the next answer")
        self.awaiting = None
        self.engaged = None
        return False

    def deadline(self) -> float | None:
        """Wall time at which the awaited answer's wait runs out (None: nothing awaited)."""
        return None if self.awaiting is None else self.awaiting.wall_s + self.timeout_s

    # --- figures -----------------------------------------------------------------------------------
    def latency_summary(self, kind: str) -> dict:
        """n, p50, p99 and max of the ``kind`` latencies [s] (NaN without any)."""
        x = np.asarray(self.latency_s[kind], float)
        if not len(x):
            return {"n": 0, "p50_s": math.nan, "p99_s": math.nan, "max_s": math.nan}
        return {"n": int(len(x)), "p50_s": float(np.percentile(x, 50)), "p99_s": float(np.percentile(x, 99)),
                "max_s": float(x.max())}

    def summary(self) -> dict:
        return {"engaged": self.engaged or "off", "timeouts": self.timeouts,
                "timeout_at_s": [round(t, 4) for t in self.timeout_at_s[-100:]],
                "timeout_s": self.timeout_s,
                "answered": {k: len(self.latency_s[k]) for k in KINDS},
                "unanswered": dict(self.unanswered),
                "latency": {k: self.latency_summary(k) for k in KINDS}}


class Pace:
    """Simulated time no faster than ``speed`` x wall time; when the simulation falls more
    than ``max_lag_s`` (wall) behind that pace it is re-anchored, so it slows down instead
    of sprinting to catch up. :meth:`rtf` is the real-time factor achieved."""

    def __init__(self, speed: float, max_lag_s: float, wall0: float, sim0: float = 0.0):
        if not (math.isfinite(speed) and speed > 0.0):
            raise ValueError(f"speed must be positive, got {speed!r}")
        self.speed, self.max_lag_s = float(speed), float(max_lag_s)
        self._anchor = (float(wall0), float(sim0))
        self.start = (float(wall0), float(sim0))
        self._window: list[tuple[float, float]] = [(float(wall0), float(sim0))]

    def due(self, t_sim: float) -> float:
        """Wall time at which simulated time ``t_sim`` may be reached."""
        w0, s0 = self._anchor
        return w0 + (t_sim - s0) / self.speed

    def stepped(self, wall_s: float, t_sim: float) -> None:
        """The simulation reached ``t_sim`` at ``wall_s``."""
        if wall_s - self.due(t_sim) > self.max_lag_s:
            self._anchor = (wall_s, t_sim)
        w = self._window
        if wall_s - w[-1][0] >= 0.25:
            w.append((wall_s, t_sim))
            while len(w) > 2 and wall_s - w[1][0] >= 5.0:
                w.pop(0)

    def rtf(self, wall_s: float, t_sim: float, since: tuple[float, float] | None = None) -> float:
        """Simulated seconds per wall second since ``since`` (wall, sim) (default: the start)."""
        w0, s0 = since or self.start
        return (t_sim - s0) / (wall_s - w0) if wall_s > w0 else math.nan

    def rtf_recent(self, wall_s: float, t_sim: float) -> float:
        """Real-time factor over about the last 5 s of wall time."""
        return self.rtf(wall_s, t_sim, self._window[0])
