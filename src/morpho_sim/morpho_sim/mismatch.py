"""Model mismatch for the robustness campaign: the stated ranges as data, one draw per seed.

Issue 14 item 5 states the ranges a randomized flight draws from:

=========================  ==========================================  =====================
knob                       range (default)                            drawn per
=========================  ==========================================  =====================
mass                       nominal x [0.9, 1.1]                        flight
centre of mass             each arm's C.O.M. up to 2 cm along its arm  arm (upper, lower)
inertia                    nominal x [0.8, 1.2]                        flight
motor constant             nominal x [0.9, 1.1]                        motor
motor time constant        [20, 60] ms                                 motor
gusts                      peak wind up to 3 m/s, any heading          flight
mocap latency              [5, 30] ms                                  flight
thrust map                 all rotors x [1 - f, 1 + f], f = 0 (off)    flight
=========================  ==========================================  =====================

The thrust map (``thrust_scale_frac``, issue 25 item 3) is the stack's thrust-per-command
model being wrong for the whole vehicle (a wrong ``rotors.thrust_max_n``, other propellers,
a different battery): every rotor's thrust for a given command times one factor. It is off
by default, so the campaign's figures stand; a campaign file's ``ranges`` turn it on (e.g.
``thrust_scale_frac: 0.2`` for the 0.8-1.2 a vehicle without ``morpho calibrate thrust``
can be off by).

All draws are uniform. A flight is a pure function of its seed: :func:`draw` uses its own
random stream (``default_rng([seed, STREAM_TAG])``), independent of the simulator's sensor
and disturbance streams seeded with the same number, so the same seed gives the same
mismatch and the same flight on any machine.

:meth:`Mismatch.to_kwargs` turns a draw into the simulator's inputs (``plant_kwargs``,
``mocap_kwargs``, ``disturbances``): the plant's mismatch knobs (:class:`morpho_sim.plant.Plant`),
the mocap's latency and a Dryden gust (:class:`morpho_sim.disturbances.DrydenGust`) whose
peak (mean + 3 sigma) is the drawn wind speed.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

__all__ = ["Ranges", "Mismatch", "draw", "load_ranges", "STREAM_TAG", "FACTORS"]

#: Second word of the draw's seed, so the mismatch stream never coincides with the
#: simulator's own streams seeded from the same flight seed ("mism" in ASCII).
STREAM_TAG = 0x6D69736D


@dataclass(frozen=True)
class Ranges:
    """Half-widths and intervals of the mismatch (the issue's numbers by default)."""

    mass_frac: float = 0.10                      # mass x [1 - f, 1 + f]
    com_offset_m: float = 0.02                   # each arm's C.O.M. in [-c, c] along its arm
    inertia_frac: float = 0.20                   # inertia x [1 - f, 1 + f]
    motor_constant_frac: float = 0.10            # each motor's thrust constant x [1 - f, 1 + f]
    motor_time_constant_s: tuple = (0.020, 0.060)  # each motor's lag, [lo, hi] s
    gust_mps: float = 3.0                        # wind speed in [0, g], heading uniform
    mocap_latency_s: tuple = (0.005, 0.030)      # [lo, hi] s
    thrust_scale_frac: float = 0.0               # every rotor's thrust x [1 - f, 1 + f] (off)

    def __post_init__(self):
        for name in ("mass_frac", "inertia_frac", "motor_constant_frac", "thrust_scale_frac"):
            v = getattr(self, name)
            if not (math.isfinite(v) and 0.0 <= v < 1.0):
                raise ValueError(f"Ranges.{name} must be in [0, 1), got {v!r}")
        for name in ("com_offset_m", "gust_mps"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"Ranges.{name} must be a finite number >= 0, got {v!r}")
        for name in ("motor_time_constant_s", "mocap_latency_s"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo <= hi):
                raise ValueError(f"Ranges.{name} must be [lo, hi] with 0 <= lo <= hi, got {[lo, hi]}")
        if self.motor_time_constant_s[0] <= 0.0:
            raise ValueError("Ranges.motor_time_constant_s must be > 0 s")

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}


#: Config keys of :class:`Ranges` -> (kind, bounds a file may set). The bounds are
#: physical sanity, not the campaign's ranges: a mass or inertia scale must stay positive,
#: a C.O.M. offset beyond 10 cm leaves the 22 cm arm's hub, a motor lag beyond 0.5 s or a
#: mocap latency beyond 0.5 s is no longer the vehicle of the paper.
_FILE_KEYS = {
    "mass_frac": ("number", 0.0, 0.9),
    "com_offset_m": ("number", 0.0, 0.10),
    "inertia_frac": ("number", 0.0, 0.9),
    "motor_constant_frac": ("number", 0.0, 0.9),
    "motor_time_constant_s": ("interval", 0.001, 0.5),
    "gust_mps": ("number", 0.0, 20.0),
    "mocap_latency_s": ("interval", 0.0, 0.5),
    # a thrust map off by more than half is not a calibration error but another propulsion
    "thrust_scale_frac": ("number", 0.0, 0.5),
}


def ranges_from_fields(f) -> Ranges:
    """A :class:`Ranges` from a config ``Fields`` mapping (missing keys keep the defaults)."""
    from morpho_model.config import ConfigError, check_vector

    base = Ranges()
    kw = {}
    for key, (kind, lo, hi) in _FILE_KEYS.items():
        if not f.has(key):
            f.raw(key, None)
            continue
        if kind == "number":
            kw[key] = f.number(key, lo=lo, hi=hi)
        else:
            v = check_vector(f.raw(key), 2, f.file, f._name(key), lo=lo, hi=hi)
            if v[0] > v[1]:
                raise ConfigError(f.file, f._name(key), list(v), "must be [lo, hi] with lo <= hi")
            if kind == "interval" and key == "motor_time_constant_s" and v[0] <= 0:
                raise ConfigError(f.file, f._name(key), list(v), "must be > 0 s")
            kw[key] = v
    f.finish()
    return Ranges(**{**asdict(base), **kw})


def load_ranges(path) -> Ranges:
    """The ``ranges`` mapping of a campaign file (config/campaign/*.yaml); ConfigError naming
    file, field and value on any problem."""
    from .campaign import load_campaign_config

    return load_campaign_config(path).ranges


@dataclass(frozen=True)
class Mismatch:
    """One flight's drawn model mismatch (plain floats and tuples: JSON and pickle safe)."""

    seed: int
    mass_scale: float
    inertia_scale: float
    arm_com_offsets_m: tuple           # (upper, lower) along each arm, m
    motor_constant_scale: tuple        # 4 factors on each motor's thrust
    motor_time_constants_s: tuple      # 4 lags, s
    wind_ned: tuple                    # horizontal wind (m/s, NED)
    mocap_latency_s: float
    thrust_scale: float = 1.0          # every rotor's thrust per command (1: the model is right)

    @property
    def gust_mps(self) -> float:
        return float(math.hypot(self.wind_ned[0], self.wind_ned[1]))

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "Mismatch":
        # results written before a knob existed lack its key: that flight had the default
        return cls(**{f.name: (tuple(d[f.name]) if isinstance(d[f.name], list) else d[f.name])
                      for f in fields(cls) if f.name in d})

    def factors(self, ranges: Ranges) -> dict:
        """Each knob's size as a fraction of its range (0 = nominal / range bottom, 1 = the
        range's edge), for plotting pass/fail against the biggest factors."""
        def frac(x, half):
            return float(abs(x) / half) if half > 0 else 0.0

        lo, hi = ranges.motor_time_constant_s
        llo, lhi = ranges.mocap_latency_s
        return {
            "mass": frac(self.mass_scale - 1.0, ranges.mass_frac),
            "inertia": frac(self.inertia_scale - 1.0, ranges.inertia_frac),
            "com_offset": max(frac(o, ranges.com_offset_m) for o in self.arm_com_offsets_m),
            "motor_constant": max(frac(k - 1.0, ranges.motor_constant_frac)
                                  for k in self.motor_constant_scale),
            "motor_time_constant": (float((max(self.motor_time_constants_s) - lo) / (hi - lo))
                                    if hi > lo else 0.0),
            "gust": frac(self.gust_mps, ranges.gust_mps),
            "mocap_latency": (float((self.mocap_latency_s - llo) / (lhi - llo)) if lhi > llo else 0.0),
            "thrust_scale": frac(self.thrust_scale - 1.0, ranges.thrust_scale_frac),
        }

    def to_kwargs(self) -> dict:
        """The simulator's inputs for this draw: ``{"plant_kwargs": ..., "mocap_kwargs": ...,
        "disturbances": [...]}`` for :func:`morpho_sim.scenarios.run_scenario` /
        :func:`morpho_sim.closed_loop.run_closed_loop`.

        Plant: ``mass_scale``, ``inertia_scale``, ``arm_com_offsets_m``,
        ``motor_constant_scale``, ``motor_time_constants_s``, and ``thrust_scale`` when it
        is not 1 (the controllers keep the vehicle file's numbers). Mocap: ``latency_s``. Wind: a
        :class:`~morpho_sim.disturbances.DrydenGust` whose mean is half the drawn wind and
        whose turbulence sigma is a sixth of it, so mean + 3 sigma -- the gust peak -- is the
        drawn speed ("gusts up to 3 m/s"); its seed is drawn from the flight seed on the
        mismatch's own stream.
        """
        from .disturbances import DrydenGust

        g = self.gust_mps
        mean = tuple(0.5 * w for w in self.wind_ned)
        gust = DrydenGust(mean_wind_ned=mean, sigma_mps=g / 6.0,
                          # Taylor's hypothesis: eddies convected at the mean wind, at least
                          # 1 m/s (the class's default, indoor recirculation)
                          airspeed_mps=max(1.0, 0.5 * g),
                          seed=int(np.random.SeedSequence([self.seed, STREAM_TAG, 1]).generate_state(1)[0]))
        plant = {"mass_scale": float(self.mass_scale), "inertia_scale": float(self.inertia_scale),
                 "arm_com_offsets_m": tuple(self.arm_com_offsets_m),
                 "motor_constant_scale": tuple(self.motor_constant_scale),
                 "motor_time_constants_s": tuple(self.motor_time_constants_s)}
        if self.thrust_scale != 1.0:     # absent when off: the plant's kwargs stay as before
            plant["thrust_scale"] = float(self.thrust_scale)
        return {"plant_kwargs": plant, "mocap_kwargs": {"latency_s": float(self.mocap_latency_s)},
                "disturbances": [gust]}


def draw(seed: int, ranges: Ranges = Ranges()) -> Mismatch:
    """The mismatch of flight ``seed``: every knob uniform in its range (table above).

    Deterministic in (seed, ranges); the draw order is fixed, so adding a knob later must
    append its draw at the end to keep old seeds' draws unchanged.
    """
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    rng = np.random.default_rng([int(seed), STREAM_TAG])
    r = ranges
    mass = 1.0 + rng.uniform(-r.mass_frac, r.mass_frac)
    inertia = 1.0 + rng.uniform(-r.inertia_frac, r.inertia_frac)
    com = rng.uniform(-r.com_offset_m, r.com_offset_m, 2)
    kf = 1.0 + rng.uniform(-r.motor_constant_frac, r.motor_constant_frac, 4)
    tau = rng.uniform(r.motor_time_constant_s[0], r.motor_time_constant_s[1], 4)
    speed = rng.uniform(0.0, r.gust_mps)
    heading = rng.uniform(0.0, 2.0 * math.pi)
    latency = rng.uniform(r.mocap_latency_s[0], r.mocap_latency_s[1])
    # appended last (see above): the older knobs' draws of every seed stay what they were
    thrust = 1.0 + rng.uniform(-r.thrust_scale_frac, r.thrust_scale_frac)
    return Mismatch(
        seed=int(seed), mass_scale=float(mass), inertia_scale=float(inertia),
        arm_com_offsets_m=tuple(float(x) for x in com),
        motor_constant_scale=tuple(float(x) for x in kf),
        motor_time_constants_s=tuple(float(x) for x in tau),
        wind_ned=(float(speed * math.cos(heading)), float(speed * math.sin(heading)), 0.0),
        mocap_latency_s=float(latency), thrust_scale=float(thrust))


FACTORS = ("mass", "inertia", "com_offset", "motor_constant", "motor_time_constant", "gust",
           "mocap_latency")
