"""Feasibility of a whole trajectory against the vehicle's limits.

Checked densely (every ``dt_s`` and at every knot):

* **rotor thrust**: the collective thrust m |a - g e3| split over the four rotors as the
  vehicle shares it at that fold angle (``hover_thrusts(alpha)`` scaled; with the tilted
  motors only cos(delta) of each rotor's thrust is upward, so each rotor carries
  T / (4 cos delta) when the shares are equal). The largest rotor must stay within
  ``limits.max_thrust_fraction`` x ``rotors.thrust_max_n`` -- i.e. the collective within that
  fraction of 4 T_max cos(delta) -- and the smallest above ``rotors.thrust_min_n``. The headroom
  (1 - fraction) is left for attitude torques, which a collective check cannot see.
* **tilt**: the thrust axis' angle from vertical (eq. 12) <= ``limits.max_tilt_rad``;
* **speed**: |v| <= ``limits.max_speed_mps``;
* **fold**: |alpha rate| <= ``fold.max_rate_rad_s`` and alpha within [alpha_min, alpha_max].

:func:`check_feasibility` raises :class:`InfeasibleTrajectory` naming the segment, the time,
the quantity, its value, the limit and by how much it is exceeded.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morpho_model.geometry import hover_thrusts
from morpho_model.vehicle import Vehicle

from .flatness import specific_thrust_ned, tilt_angle_rad

DEFAULT_DT_S = 0.01
#: Upper bound on the number of samples of one check (memory bound for hour-long missions).
MAX_SAMPLES = 400_000


@dataclass(frozen=True)
class Violation:
    quantity: str
    segment_index: int
    time_s: float
    value: float
    limit: float
    unit: str
    kind: str          # 'max' (value above limit), 'min' (below limit), 'finite' (NaN or inf)

    @property
    def excess(self) -> float:
        if self.kind == "finite":
            return float("inf")
        return self.value - self.limit if self.kind == "max" else self.limit - self.value

    @property
    def ratio(self) -> float:
        """Relative excess (0.1 = 10 % beyond the limit)."""
        if self.kind == "finite":
            return float("inf")
        return self.excess / abs(self.limit) if self.limit else float("inf")

    def message(self) -> str:
        if self.kind == "finite":
            return (f"segment {self.segment_index} (waypoints[{self.segment_index}] -> "
                    f"waypoints[{self.segment_index + 1}]) at t = {self.time_s:.2f} s: {self.quantity} "
                    f"is {self.value} (not a number: the trajectory is numerically broken)")
        word = "exceeds" if self.kind == "max" else "is below"
        return (f"segment {self.segment_index} (waypoints[{self.segment_index}] -> "
                f"waypoints[{self.segment_index + 1}]) at t = {self.time_s:.2f} s: {self.quantity} "
                f"{self.value:.3f} {self.unit} {word} the limit {self.limit:.3f} {self.unit} by "
                f"{self.excess:.3f} {self.unit} ({100.0 * self.ratio:.1f} %)")


class InfeasibleTrajectory(ValueError):
    """The trajectory breaks a vehicle limit; ``violations`` holds the worst of each kind."""

    def __init__(self, violations: list, source: str = "<memory>"):
        self.violations = sorted(violations, key=lambda v: -v.ratio)
        worst = self.violations[0]
        self.segment_index, self.time_s = worst.segment_index, worst.time_s
        self.quantity, self.value, self.limit = worst.quantity, worst.value, worst.limit
        text = f"{source}: infeasible trajectory: {worst.message()}"
        if len(self.violations) > 1:
            text += "; also " + "; ".join(v.message() for v in self.violations[1:])
        super().__init__(text)


@dataclass(frozen=True)
class FeasibilityReport:
    duration_s: float
    max_speed_mps: float
    max_thrust_fraction: float      # largest rotor thrust / thrust_max
    min_thrust_fraction: float      # smallest rotor thrust / thrust_max
    max_collective_thrust_n: float
    max_tilt_rad: float
    max_fold_rate_rad_s: float
    max_body_rate_rad_s: float
    violations: list = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return not self.violations


def rotor_share_table(vehicle: Vehicle, n: int = 91) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(alpha grid, largest and smallest rotor share of the collective thrust) at rest."""
    alphas = np.linspace(vehicle.fold.alpha_min_rad, vehicle.fold.alpha_max_rad, n)
    shares = np.array([hover_thrusts(a, vehicle) / vehicle.weight_n for a in alphas])
    return alphas, shares.max(axis=1), shares.min(axis=1)


def sample_times(traj, dt_s: float = DEFAULT_DT_S) -> np.ndarray:
    """Uniform times every dt_s plus every knot (sorted, unique).

    For very long trajectories the step grows so that at most MAX_SAMPLES are taken.
    """
    dt_s = max(dt_s, traj.duration_s / MAX_SAMPLES)
    ts = np.arange(0.0, traj.duration_s, dt_s)
    return np.unique(np.concatenate([ts, np.asarray(traj.times_s, dtype=float), [traj.duration_s]]))


def limit_quantities(samples: dict, vehicle: Vehicle, table=None) -> dict:
    """Per-sample checked quantities: name -> (values, limit, unit, kind)."""
    g = vehicle.gravity_mps2
    alphas, share_max, share_min = table if table is not None else rotor_share_table(vehicle)
    f = specific_thrust_ned(samples["acc_ned"], g)
    collective = vehicle.mass_kg * np.linalg.norm(f, axis=1)
    alpha = samples["alpha_rad"]
    rotor_max = collective * np.interp(alpha, alphas, share_max) / vehicle.rotors.thrust_max_n
    rotor_min = collective * np.interp(alpha, alphas, share_min) / vehicle.rotors.thrust_max_n
    lim, fold = vehicle.limits, vehicle.fold
    return {
        "speed": (np.linalg.norm(samples["vel_ned"], axis=1), lim.max_speed_mps, "m/s", "max"),
        "rotor thrust fraction": (rotor_max, lim.max_thrust_fraction, "", "max"),
        "minimum rotor thrust fraction": (rotor_min, vehicle.rotors.thrust_min_n / vehicle.rotors.thrust_max_n,
                                          "", "min"),
        "tilt": (tilt_angle_rad(samples["acc_ned"], g), lim.max_tilt_rad, "rad", "max"),
        "fold rate": (np.abs(samples["alpha_rate_rad_s"]), fold.max_rate_rad_s * (1 + 1e-9), "rad/s", "max"),
        "alpha": (alpha, fold.alpha_max_rad + 1e-9, "rad", "max"),
        "alpha (low)": (alpha, fold.alpha_min_rad - 1e-9, "rad", "min"),
        "_collective": (collective, np.inf, "N", "max"),
    }


def evaluate_feasibility(traj, vehicle: Vehicle, dt_s: float = DEFAULT_DT_S) -> FeasibilityReport:
    """Sample ``traj`` densely and report peaks and the worst violation of each limit."""
    ts = sample_times(traj, dt_s)
    s = traj.sample_many(ts)
    q = limit_quantities(s, vehicle)
    seg = traj.segment_index(ts)
    violations = []
    for name, (values, limit, unit, kind) in q.items():
        if name.startswith("_"):
            continue
        # NaN compares False with any limit: a NaN quantity is its own, worst violation
        nonfinite = ~np.isfinite(values)
        if np.any(nonfinite):
            i = int(np.argmax(nonfinite))
            violations.append(Violation(name, int(seg[i]), float(ts[i]), float(values[i]), float(limit), unit,
                                        "finite"))
            continue
        bad = values > limit if kind == "max" else values < limit
        if np.any(bad):
            i = int(np.argmax(values) if kind == "max" else np.argmin(values))
            violations.append(Violation(name, int(seg[i]), float(ts[i]), float(values[i]), float(limit), unit, kind))
    omega = s["omega_ff_frd"]
    body_rate = np.nanmax(np.linalg.norm(omega, axis=1)) if np.any(np.isfinite(omega)) else float("nan")
    return FeasibilityReport(
        duration_s=float(traj.duration_s),
        max_speed_mps=float(q["speed"][0].max()),
        max_thrust_fraction=float(q["rotor thrust fraction"][0].max()),
        min_thrust_fraction=float(q["minimum rotor thrust fraction"][0].min()),
        max_collective_thrust_n=float(q["_collective"][0].max()),
        max_tilt_rad=float(q["tilt"][0].max()),
        max_fold_rate_rad_s=float(q["fold rate"][0].max()),
        max_body_rate_rad_s=float(body_rate),
        violations=violations,
    )


def check_feasibility(traj, vehicle: Vehicle, dt_s: float = DEFAULT_DT_S) -> FeasibilityReport:
    """Like :func:`evaluate_feasibility`, but raise InfeasibleTrajectory on any violation."""
    report = evaluate_feasibility(traj, vehicle, dt_s)
    if report.violations:
        raise InfeasibleTrajectory(report.violations, getattr(traj, "source", "<memory>"))
    return report


def segment_limit_ratios(traj, vehicle: Vehicle, speed_limit_mps: float,
                         dt_s: float = 0.02, table=None) -> np.ndarray:
    """Per segment, the largest value/limit ratio of speed (against ``speed_limit_mps``),
    rotor thrust, tilt and minimum thrust; > 1 means the segment breaks a limit.

    Used by time allocation to stretch only the segments that need it.
    """
    ts = sample_times(traj, dt_s)
    s = traj.sample_many(ts)
    q = limit_quantities(s, vehicle, table)
    seg = traj.segment_index(ts)
    ratio = np.maximum.reduce([
        q["speed"][0] / speed_limit_mps,
        q["rotor thrust fraction"][0] / q["rotor thrust fraction"][1],
        q["tilt"][0] / q["tilt"][1],
        np.where(q["minimum rotor thrust fraction"][0] > 0,
                 q["minimum rotor thrust fraction"][1] / np.maximum(q["minimum rotor thrust fraction"][0], 1e-12),
                 np.inf),
    ])
    out = np.zeros(len(traj.times_s) - 1)
    np.maximum.at(out, seg, ratio)
    return out


__all__ = ["FeasibilityReport", "InfeasibleTrajectory", "Violation", "check_feasibility",
           "evaluate_feasibility", "segment_limit_ratios", "rotor_share_table"]
