"""The vehicle parameter file: load, validate, and hold it as immutable dataclasses.

``load_vehicle(path)`` is the only way a vehicle enters the stack. Every field is checked
(present, numeric, finite, in range, no unknown keys); any problem is one ConfigError
naming the file, the field and the value. Angles are degrees in the file and radians here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from .config import ConfigError, Fields, load_yaml_mapping
from .paths import default_vehicle_path


@dataclass(frozen=True)
class Geometry:
    arm_length_m: float
    motor_tilt_rad: float
    footprint_diameter_m: float
    prop_diameter_m: float
    rotor_z_upper_m: float
    rotor_z_lower_m: float


@dataclass(frozen=True)
class ArmInertia:
    """Arm moments of inertia about the joint pivot (paper eq. 3-4 notation)."""

    I_ux: float
    I_uy: float
    I_lx: float
    I_ly: float


@dataclass(frozen=True)
class Rotors:
    moment_coefficient_m: float
    thrust_max_n: float
    thrust_min_n: float
    time_constant_s: float
    spin: tuple[int, int, int, int]
    #: measured thrust / modelled thrust for the same command (``morpho calibrate thrust``):
    #: the real rotor gives thrust_scale (T_min + u (T_max - T_min)) for a PX4 output u.
    #: Only the bridge's thrust -> PX4 control map divides by it; 1 = uncalibrated.
    thrust_scale: float = 1.0


@dataclass(frozen=True)
class Fold:
    alpha_min_rad: float
    alpha_max_rad: float
    full_fold_time_s: float

    @property
    def max_rate_rad_s(self) -> float:
        """Largest fold rate the servo can give: the full range in ``full_fold_time_s``."""
        return (self.alpha_max_rad - self.alpha_min_rad) / self.full_fold_time_s


@dataclass(frozen=True)
class LinkageDims:
    a_m: float
    b_m: float
    c_m: float
    d_m: float
    input_range_rad: float
    output_range_rad: float
    published_b_m: float | None = None
    published_d_m: float | None = None

    def mechanism(self):
        """The four-bar as a :class:`morpho_model.linkage.Linkage` (calibrated at alpha = 0)."""
        from .linkage import Linkage

        return Linkage.from_lengths(self.a_m, self.b_m, self.c_m, self.d_m)


@dataclass(frozen=True)
class Limits:
    max_tilt_rad: float
    max_speed_mps: float
    max_thrust_fraction: float


@dataclass(frozen=True)
class PID:
    kp: float
    ki: float
    kd: float


@dataclass(frozen=True)
class Gains:
    position_xy: PID           # kd is the velocity gain k_v of eq. (11)
    position_z: PID
    attitude_roll_pitch: PID   # kd is k_v,inner of eq. (23)
    attitude_yaw: PID
    integral_limit_position_m_s: float
    integral_limit_attitude_rad_s: float


@dataclass(frozen=True)
class Vehicle:
    name: str
    mass_kg: float
    gravity_mps2: float
    geometry: Geometry
    inertia: ArmInertia
    rotors: Rotors
    fold: Fold
    linkage: LinkageDims
    limits: Limits
    gains: Gains
    paper_gains: dict = field(default_factory=dict)
    source: str = "<memory>"

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_mps2


def _pid(f: Fields, key: str, velocity_name: str) -> PID:
    s = f.sub(key)
    pid = PID(kp=s.number("kp", lo=0.0, lo_open=True, hi=1e3), ki=s.number("ki", lo=0.0, hi=1e3),
              kd=s.number(velocity_name, lo=0.0, lo_open=True, hi=1e3))
    s.finish()
    return pid


def _published(lf: Fields) -> dict:
    if not lf.has("published"):
        return {}
    pf = lf.sub("published")
    out = {"published_b_m": pf.number("b_m", lo=0.0, lo_open=True, hi=0.5),
           "published_d_m": pf.number("d_m", lo=0.0, lo_open=True, hi=0.5)}
    pf.finish()
    return out


def _check_linkage(file, dims: LinkageDims, fold: Fold) -> None:
    """The linkage must be a crank-rocker whose swing covers the fold range."""
    from .linkage import as_built

    try:
        built = as_built(dims.mechanism())
    except ValueError as exc:
        raise ConfigError(file, "linkage", {"a_m": dims.a_m, "b_m": dims.b_m, "c_m": dims.c_m,
                                            "d_m": dims.d_m}, f"not a usable four-bar: {exc}") from None
    if not built.is_crank_rocker or not math.isfinite(built.alpha_max_rad):
        # as_built gives NaN for a four-bar that cannot close (e.g. d > a + b + c), and a
        # NaN swing would pass the comparison below
        raise ConfigError(file, "linkage", {"a_m": dims.a_m, "b_m": dims.b_m, "c_m": dims.c_m,
                                            "d_m": dims.d_m},
                          "not a crank-rocker four-bar (Grashof: the horn a must turn fully and "
                          "the loop must close)")
    if built.alpha_max_rad < fold.alpha_max_rad - 1e-6:
        raise ConfigError(file, "linkage.d_m", dims.d_m,
                          f"this linkage swings the arm only {math.degrees(built.alpha_max_rad):.2f} deg, "
                          f"less than fold.alpha_max_rad = {math.degrees(fold.alpha_max_rad):.2f} deg")


def _check_position_gains(file, key: str, pid: PID) -> None:
    """Reject position gains whose nominal loop is unstable.

    With eq. (11) on a double integrator, e'' = -kv e' - kp e - ki int e, the
    characteristic polynomial is s^3 + kv s^2 + kp s + ki; Routh-Hurwitz needs kv kp > ki.
    """
    if pid.kd * pid.kp <= pid.ki:
        raise ConfigError(file, f"gains.{key}", {"kp": pid.kp, "ki": pid.ki, "kv": pid.kd},
                          "unstable: eq. (11) on a double integrator needs kv * kp > ki "
                          "(Routh-Hurwitz on s^3 + kv s^2 + kp s + ki)")


def vehicle_from_dict(data: dict, file: str | Path | None = None) -> Vehicle:
    """Build a validated Vehicle from the parsed YAML mapping ``data``."""
    f = Fields(data, file)
    name = f.string("name")
    mass = f.number("mass_kg", lo=0.05, hi=50.0)
    g = f.number("gravity_mps2", 9.81, lo=9.7, hi=9.9)

    gf = f.sub("geometry")
    geometry = Geometry(
        arm_length_m=gf.number("arm_length_m", lo=0.02, hi=2.0),
        motor_tilt_rad=math.radians(gf.number("motor_tilt_deg", lo=0.0, hi=60.0)),
        footprint_diameter_m=gf.number("footprint_diameter_m", lo=0.01, hi=2.0),
        prop_diameter_m=gf.number("prop_diameter_m", lo=0.01, hi=2.0),
        rotor_z_upper_m=gf.number("rotor_z_upper_m", lo=-0.5, hi=0.5),
        rotor_z_lower_m=gf.number("rotor_z_lower_m", lo=-0.5, hi=0.5),
    )
    gf.finish()
    if geometry.prop_diameter_m > geometry.footprint_diameter_m:
        raise ConfigError(file, "geometry.prop_diameter_m", geometry.prop_diameter_m,
                          "must not exceed geometry.footprint_diameter_m (the envelope disc)")
    if geometry.rotor_z_upper_m >= geometry.rotor_z_lower_m:
        raise ConfigError(file, "geometry.rotor_z_upper_m", geometry.rotor_z_upper_m,
                          "upper arm must be above the lower arm (smaller z in FRD) so the "
                          "propellers can overlap when folded")

    inf = f.sub("inertia")
    inertia = ArmInertia(*(inf.number(k, lo=1e-6, hi=10.0, lo_open=True)
                           for k in ("I_ux_kgm2", "I_uy_kgm2", "I_lx_kgm2", "I_ly_kgm2")))
    inf.finish()

    rf = f.sub("rotors")
    km = rf.number("moment_coefficient_m", lo=0.0, lo_open=True, hi=0.5)
    tmax = rf.number("thrust_max_n", lo=0.1, hi=500.0)
    tmin = rf.number("thrust_min_n", lo=0.0, hi=tmax, hi_open=True)
    tau = rf.number("time_constant_s", lo=0.001, hi=1.0)
    spin_raw = rf.raw("spin")
    if (not isinstance(spin_raw, list) or len(spin_raw) != 4
            or any(s not in (1, -1) or isinstance(s, bool) for s in spin_raw)):
        raise ConfigError(file, "rotors.spin", spin_raw, "must be a list of four values, each +1 or -1")
    if spin_raw[0] != spin_raw[1] or spin_raw[2] != spin_raw[3] or spin_raw[0] == spin_raw[2]:
        raise ConfigError(file, "rotors.spin", spin_raw,
                          "the two rotors of an arm must spin alike and the arms oppositely "
                          "(PX4 quad X order: 1 FR, 2 RL upper arm; 3 FL, 4 RR lower arm)")
    # optional (default 1): a vehicle file without a calibration flies the model as written;
    # beyond 0.5-2 the thrust limits themselves are wrong, not their calibration
    thrust_scale = rf.number("thrust_scale", 1.0, lo=0.5, hi=2.0)
    rotors = Rotors(km, tmax, tmin, tau, tuple(int(s) for s in spin_raw), thrust_scale)
    rf.finish()

    ff = f.sub("fold")
    amin = ff.number("alpha_min_rad", lo=0.0, hi=math.pi / 2)
    amax = ff.number("alpha_max_rad", lo=amin, lo_open=True, hi=math.pi / 2 + 1e-9)
    fold = Fold(amin, min(amax, math.pi / 2), ff.number("full_fold_time_s", lo=0.1, hi=60.0))
    ff.finish()

    lf = f.sub("linkage")
    linkage = LinkageDims(
        a_m=lf.number("a_m", lo=0.0, lo_open=True, hi=0.5),
        b_m=lf.number("b_m", lo=0.0, lo_open=True, hi=0.5),
        c_m=lf.number("c_m", lo=0.0, lo_open=True, hi=0.5),
        d_m=lf.number("d_m", lo=0.0, lo_open=True, hi=0.5),
        input_range_rad=math.radians(lf.number("input_range_deg", lo=1.0, hi=180.0)),
        output_range_rad=math.radians(lf.number("output_range_deg", lo=1.0, hi=180.0)),
        **_published(lf),
    )
    lf.finish()
    _check_linkage(file, linkage, fold)

    lm = f.sub("limits")
    limits = Limits(
        max_tilt_rad=math.radians(lm.number("max_tilt_deg", lo=1.0, hi=80.0)),
        max_speed_mps=lm.number("max_speed_mps", lo=0.0, lo_open=True, hi=50.0),
        max_thrust_fraction=lm.number("max_thrust_fraction", lo=0.0, lo_open=True, hi=1.0),
    )
    lm.finish()

    gn = f.sub("gains")
    gains = Gains(
        position_xy=_pid(gn, "position_xy", "kv"),
        position_z=_pid(gn, "position_z", "kv"),
        attitude_roll_pitch=_pid(gn, "attitude_roll_pitch", "kd"),
        attitude_yaw=_pid(gn, "attitude_yaw", "kd"),
        integral_limit_position_m_s=gn.number("integral_limit_position_m_s", lo=0.0, hi=100.0),
        integral_limit_attitude_rad_s=gn.number("integral_limit_attitude_rad_s", lo=0.0, hi=100.0),
    )
    gn.finish()
    _check_position_gains(file, "position_xy", gains.position_xy)
    _check_position_gains(file, "position_z", gains.position_z)

    paper_gains = {}
    if f.has("paper_gains"):
        pf = f.sub("paper_gains")
        for key in list(pf.data):
            paper_gains[str(key)] = pf.vector(str(key), 3)
        pf.finish()
    f.finish()

    hover_per_rotor = mass * g / (4.0 * math.cos(geometry.motor_tilt_rad))
    if hover_per_rotor >= tmax * thrust_scale:
        # the motors really give thrust_scale x the modelled maximum
        raise ConfigError(file, "rotors.thrust_max_n", tmax,
                          f"cannot hover: each rotor needs {hover_per_rotor:.2f} N "
                          f"(m g / (4 cos delta))"
                          + ("" if thrust_scale == 1.0 else
                             f", the calibrated maximum is {tmax * thrust_scale:.2f} N "
                             f"(rotors.thrust_scale {thrust_scale:g})"))
    return Vehicle(name, mass, g, geometry, inertia, rotors, fold, linkage, limits, gains,
                   paper_gains, str(file) if file is not None else "<memory>")


def load_vehicle(path: str | Path | None = None) -> Vehicle:
    """Load and validate a vehicle file (default: the shipped MorphoCopter 4-2)."""
    path = Path(path) if path is not None else default_vehicle_path()
    return vehicle_from_dict(load_yaml_mapping(path), path)
