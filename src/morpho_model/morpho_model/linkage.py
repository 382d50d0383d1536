"""Four-bar linkage of the MorphoCopter actuated rotary joint (paper: "Actuated Rotary Joint").

Pure numpy/scipy; never imports rclpy. Lengths are in metres, angles in radians.

Links
-----
* ``a`` - servo horn (crank), pivots at the servo axis ``O``; its tip is joint ``A``.
* ``b`` - coupler, from ``A`` to joint ``B`` on the upper arm.
* ``c`` - rocker, the upper arm from its pivot ``P`` to ``B``.
* ``d`` - ground link ``O``-``P``.

Frame used internally: ``O = (0, 0)``, ``P = (d, 0)``; ``B`` lies in the upper half-plane.
The crank angle ``theta`` is the absolute angle of ``O->A`` and the rocker angle ``psi`` the
absolute angle of ``P->B``, both counter-clockwise from ``O->P``. The coupler angle is ``phi``
(direction ``A->B``). The loop closure is

    a e^{i theta} + b e^{i phi} = d + c e^{i psi}.                                       (L)

The derivation (toggle positions, crank-rocker existence, the corrected eqs. 1-2, the input
range, the calibration, the transmission angle) and the published dimensions' figures are in
docs/linkage.md.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

__all__ = [
    "Linkage",
    "AsBuilt",
    "forward",
    "inverse",
    "transmission_angle",
    "servo_rate_to_alpha_rate",
    "joint_positions",
    "as_built",
    "synthesize",
    "toggle_angles",
]

#: Angle tolerance (rad) used when checking that an input lies inside the operating range.
RANGE_TOL_RAD = 1e-9
#: Maximum residual (rad) accepted from the synthesis solver.
SYNTH_TOL_RAD = 1e-9


def _cos_angle(opposite, side1, side2):
    """Angle opposite ``opposite`` in a triangle with the other sides ``side1``, ``side2``."""
    cosv = (side1 * side1 + side2 * side2 - opposite * opposite) / (2.0 * side1 * side2)
    return math.acos(max(-1.0, min(1.0, cosv)))


def _ext_angle(opposite, side1, side2):
    """Law-of-cosines angle, continued monotonically (linear in the cosine) beyond |cos| = 1."""
    cosv = (side1 * side1 + side2 * side2 - opposite * opposite) / (2.0 * side1 * side2)
    if cosv > 1.0:
        return -(cosv - 1.0)
    if cosv < -1.0:
        return math.pi + (-1.0 - cosv)
    return math.acos(cosv)


def _is_crank_rocker(a: float, b: float, c: float, d: float) -> bool:
    """Strict Grashof crank-rocker test with horn ``a`` as crank and ``d`` as ground."""
    return (a + b < c + d) and (a + c < b + d) and (a + d < b + c)


def toggle_angles(a_m: float, b_m: float, c_m: float, d_m: float) -> tuple[float, float, float, float]:
    """``(epsilon_1, gamma_1, epsilon_2, gamma_2)`` at the folded and extended toggles (rad).

    Paper eqs. 1-2 (corrected, written as the law of cosines): ``epsilon`` is the angle at the
    servo axis opposite ``c``, ``gamma`` the angle at the arm pivot opposite ``b -/+ a``.
    Raises ValueError unless the dimensions form a crank-rocker (only then do both toggle
    triangles exist).
    """
    a, b, c, d = (float(x) for x in (a_m, b_m, c_m, d_m))
    if not _is_crank_rocker(a, b, c, d):
        raise ValueError(
            f"linkage a={a:.6g}, b={b:.6g}, c={c:.6g}, d={d:.6g} m is not a crank-rocker "
            "(needs a+b<c+d, a+c<b+d, a+d<b+c): the toggle triangles (c, b-a, d) and "
            "(c, b+a, d) do not both exist"
        )
    e1 = _cos_angle(c, b - a, d)
    g1 = _cos_angle(b - a, c, d)
    e2 = _cos_angle(c, b + a, d)
    g2 = _cos_angle(b + a, c, d)
    return e1, g1, e2, g2


@dataclass(frozen=True)
class Linkage:
    """Four-bar dimensions (m) plus the calibration derived from them.

    The calibration fields are computed in ``__post_init__`` (derivation steps 5-6 of the
    module docstring); they are not constructor arguments:

    * ``servo0_rad`` - absolute crank angle (from ``O->P``, CCW) at ``alpha = 0``, the folded toggle.
    * ``alpha0_rocker_rad`` - absolute rocker angle (``P->B`` from ``O->P``, CCW) at ``alpha = 0``.
    * ``servo_sign`` / ``alpha_sign`` - +1/-1 so that servo and alpha both grow from 0.
    * ``branch`` - assembly branch (+1/-1: side of line ``A-P`` on which ``B`` lies).
    * ``input_range_rad`` - servo travel between the toggles (short arc).
    * ``alpha_max_rad`` - arm swing between the toggles.

    For a linkage that is not a crank-rocker these fields are NaN and the kinematic functions
    raise ValueError; :func:`as_built` still reports ``is_crank_rocker=False``.
    """

    a_m: float
    b_m: float
    c_m: float
    d_m: float
    servo0_rad: float = field(init=False)
    alpha0_rocker_rad: float = field(init=False)
    servo_sign: float = field(init=False)
    alpha_sign: float = field(init=False)
    branch: float = field(init=False)
    input_range_rad: float = field(init=False)
    alpha_max_rad: float = field(init=False)

    def __post_init__(self):
        for name in ("a_m", "b_m", "c_m", "d_m"):
            v = getattr(self, name)
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ValueError(f"Linkage.{name} must be a number, got {v!r}") from None
            if not math.isfinite(fv) or fv <= 0.0:
                raise ValueError(f"Linkage.{name} must be a positive finite length in m, got {v!r}")
            object.__setattr__(self, name, fv)
        a, b, c, d = self.a_m, self.b_m, self.c_m, self.d_m
        nan = float("nan")
        cal = dict(servo0_rad=nan, alpha0_rocker_rad=nan, servo_sign=nan, alpha_sign=nan,
                   branch=nan, input_range_rad=nan, alpha_max_rad=nan)
        if _is_crank_rocker(a, b, c, d):
            e1, g1, e2, g2 = toggle_angles(a, b, c, d)
            theta1 = e1 + math.pi                 # folded: horn points away from B
            theta2 = e2                           # extended: horn points at B
            psi1, psi2 = math.pi - g1, math.pi - g2
            dtheta = math.remainder(theta2 - theta1, 2.0 * math.pi)   # short arc, signed
            # Branch from the folded toggle: side of line A->P on which B lies.
            ax, ay = a * math.cos(theta1), a * math.sin(theta1)
            bx, by = (b - a) * math.cos(e1), (b - a) * math.sin(e1)
            cross = (d - ax) * (by - ay) - (0.0 - ay) * (bx - ax)
            cal.update(
                servo0_rad=theta1,
                alpha0_rocker_rad=psi1,
                servo_sign=1.0 if dtheta >= 0.0 else -1.0,
                alpha_sign=1.0 if psi2 >= psi1 else -1.0,
                branch=1.0 if cross >= 0.0 else -1.0,
                input_range_rad=abs(dtheta),
                alpha_max_rad=abs(psi2 - psi1),
            )
        for k, v in cal.items():
            object.__setattr__(self, k, v)

    @classmethod
    def from_lengths(cls, a_m: float, b_m: float, c_m: float, d_m: float) -> "Linkage":
        """Linkage whose ``alpha = 0`` is the folded toggle (``b - a``, the paper's red triangle)."""
        return cls(a_m, b_m, c_m, d_m)

    @property
    def is_crank_rocker(self) -> bool:
        """Strict Grashof crank-rocker (horn fully rotatable, arm a rocker)."""
        return _is_crank_rocker(self.a_m, self.b_m, self.c_m, self.d_m)


@dataclass
class AsBuilt:
    """What a given set of dimensions really achieves (see :func:`as_built`)."""

    output_swing_rad: float      # arm swing between the two toggles (paper: 90 deg)
    input_range_rad: float       # servo travel between the toggles, short arc (paper: 160 deg)
    min_transmission_rad: float  # over the operating range
    max_transmission_rad: float
    is_crank_rocker: bool        # strict Grashof, horn = crank
    alpha_max_rad: float         # largest reachable alpha (= output_swing_rad)
    toggle_shift_rad: float = float("nan")  # epsilon_2 - epsilon_1 (paper: +20 deg)


def _require_crank_rocker(linkage: Linkage) -> None:
    if not isinstance(linkage, Linkage):
        raise TypeError(f"expected a Linkage, got {type(linkage).__name__}")
    if not linkage.is_crank_rocker:
        toggle_angles(linkage.a_m, linkage.b_m, linkage.c_m, linkage.d_m)  # raises with message


def _as_array(x, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return arr


def _ret(arr: np.ndarray, like) -> float | np.ndarray:
    return float(arr) if np.ndim(like) == 0 else arr


def _check_servo(linkage: Linkage, servo: np.ndarray) -> np.ndarray:
    lo, hi = 0.0, linkage.input_range_rad
    bad = (servo < lo - RANGE_TOL_RAD) | (servo > hi + RANGE_TOL_RAD)
    if np.any(bad):
        worst = servo[bad].flat[0] if servo.ndim else float(servo)
        raise ValueError(
            f"servo angle {worst:.9g} rad ({math.degrees(worst):.6g} deg) is outside the "
            f"reachable range [0, {hi:.9g}] rad ([0, {math.degrees(hi):.6g}] deg) between the "
            "two toggle positions of this linkage"
        )
    return np.clip(servo, lo, hi)


def _positions_abs(linkage: Linkage, theta: np.ndarray):
    """Joint positions A, B (arrays ``(..., 2)``) for absolute crank angles on the linkage's branch."""
    a, b, c, d = linkage.a_m, linkage.b_m, linkage.c_m, linkage.d_m
    ax, ay = a * np.cos(theta), a * np.sin(theta)
    rx, ry = d - ax, -ay                                  # A -> P
    e = np.hypot(rx, ry)
    cosb = np.clip((b * b + e * e - c * c) / (2.0 * b * e), -1.0, 1.0)
    beta = linkage.branch * np.arccos(cosb)               # angle at A from A->P to A->B
    ang = np.arctan2(ry, rx) + beta
    bx, by = ax + b * np.cos(ang), ay + b * np.sin(ang)
    return np.stack([ax, ay], axis=-1), np.stack([bx, by], axis=-1)


def _rocker_abs(linkage: Linkage, theta: np.ndarray) -> np.ndarray:
    _, B = _positions_abs(linkage, theta)
    return np.arctan2(B[..., 1], B[..., 0] - linkage.d_m)


def joint_positions(linkage: Linkage, servo_rad):
    """Positions (m) of ``O, A, B, P`` for servo angles in the operating range.

    Returns a dict of arrays of shape ``(..., 2)`` in the internal frame (``O`` at the origin,
    ``P`` on +x). No paper equation; used for plotting and to verify loop closure.
    """
    _require_crank_rocker(linkage)
    s = _check_servo(linkage, _as_array(servo_rad, "servo_rad"))
    theta = linkage.servo0_rad + linkage.servo_sign * s
    A, B = _positions_abs(linkage, theta)
    O = np.zeros_like(A)
    P = np.zeros_like(A)
    P[..., 0] = linkage.d_m
    return {"O": O, "A": A, "B": B, "P": P}


def forward(linkage: Linkage, servo_rad, *, full_rotation: bool = False):
    """Arm angle ``alpha`` (rad) for servo angle(s) ``servo_rad`` (rad, 0 at ``alpha = 0``).

    Position analysis of loop (L) on the linkage's assembly branch; the paper gives no explicit
    equation (its eqs. 1-2 are the two end points: ``forward(0) = 0``,
    ``forward(input_range) = alpha_max``). Vectorised. Raises ValueError outside
    ``[0, input_range_rad]``. With ``full_rotation=True`` any servo angle is accepted and the
    physically resulting alpha is returned (servo malfunction case: the crank-rocker keeps
    alpha in ``[0, alpha_max]``; outside the operating range alpha retraces the range).
    """
    _require_crank_rocker(linkage)
    s = _as_array(servo_rad, "servo_rad")
    if not full_rotation:
        s = _check_servo(linkage, s)
    theta = linkage.servo0_rad + linkage.servo_sign * s
    psi = _rocker_abs(linkage, theta)
    alpha = linkage.alpha_sign * (psi - linkage.alpha0_rocker_rad)
    alpha = np.clip(alpha, 0.0, linkage.alpha_max_rad)
    return _ret(alpha, servo_rad)


def inverse(linkage: Linkage, alpha_rad):
    """Servo angle (rad) that puts the arm at ``alpha_rad`` (rad); inverse of :func:`forward`.

    For a rocker position the horn tip is on circle(O, a) and circle(B, b): two solutions,
    one on each crank arc between the toggles; the one on the operating (short) arc is returned.
    No paper equation. Vectorised. Raises ValueError outside ``[0, alpha_max_rad]``.
    """
    _require_crank_rocker(linkage)
    al = _as_array(alpha_rad, "alpha_rad")
    amax = linkage.alpha_max_rad
    bad = (al < -RANGE_TOL_RAD) | (al > amax + RANGE_TOL_RAD)
    if np.any(bad):
        worst = al[bad].flat[0] if al.ndim else float(al)
        raise ValueError(
            f"alpha {worst:.9g} rad ({math.degrees(worst):.6g} deg) is outside the range "
            f"[0, {amax:.9g}] rad ([0, {math.degrees(amax):.6g} deg]) this linkage can reach"
        )
    al = np.clip(al, 0.0, amax)
    a, b, c, d = linkage.a_m, linkage.b_m, linkage.c_m, linkage.d_m
    psi = linkage.alpha0_rocker_rad + linkage.alpha_sign * al
    bx, by = d + c * np.cos(psi), c * np.sin(psi)
    L = np.hypot(bx, by)
    kappa = np.arccos(np.clip((a * a + L * L - b * b) / (2.0 * a * L), -1.0, 1.0))
    phib = np.arctan2(by, bx)
    R = linkage.input_range_rad
    best = None
    best_err = None
    for th in (phib + kappa, phib - kappa):
        u = linkage.servo_sign * (th - linkage.servo0_rad)
        u = np.mod(u - R / 2.0 + np.pi, 2.0 * np.pi) - np.pi + R / 2.0   # centre on the arc
        err = np.abs(u - np.clip(u, 0.0, R))
        if best is None:
            best, best_err = u, err
        else:
            take = err < best_err
            best = np.where(take, u, best)
            best_err = np.where(take, err, best_err)
    return _ret(np.clip(best, 0.0, R), alpha_rad)


def transmission_angle(linkage: Linkage, servo_rad):
    """Transmission angle (rad, in (0, pi)): interior angle at ``B`` between coupler and rocker.

    ``cos mu = (b^2 + c^2 - |AP|^2) / (2 b c)``, ``|AP|^2 = a^2 + d^2 - 2 a d cos theta``.
    No paper equation. Vectorised; ValueError outside the operating servo range.
    """
    _require_crank_rocker(linkage)
    s = _check_servo(linkage, _as_array(servo_rad, "servo_rad"))
    a, b, c, d = linkage.a_m, linkage.b_m, linkage.c_m, linkage.d_m
    theta = linkage.servo0_rad + linkage.servo_sign * s
    ap2 = a * a + d * d - 2.0 * a * d * np.cos(theta)
    mu = np.arccos(np.clip((b * b + c * c - ap2) / (2.0 * b * c), -1.0, 1.0))
    return _ret(mu, servo_rad)


def servo_rate_to_alpha_rate(linkage: Linkage, servo_rad, servo_rate):
    """``d alpha / dt = (d alpha / d servo) * servo_rate`` at servo angle ``servo_rad``.

    Chain rule on loop (L): ``d psi/d theta = a sin(theta - phi) / (c sin(psi - phi))`` (eq. R
    of the module docstring; no paper equation). The factor is >= 0 over the operating range
    and 0 at both toggles. Units follow ``servo_rate`` (e.g. rad/s in, rad/s out); use it to
    turn a servo speed limit into an alpha rate limit. Vectorised.
    """
    _require_crank_rocker(linkage)
    s = _check_servo(linkage, _as_array(servo_rad, "servo_rad"))
    rate = _as_array(servo_rate, "servo_rate")
    theta = linkage.servo0_rad + linkage.servo_sign * s
    A, B = _positions_abs(linkage, theta)
    phi = np.arctan2(B[..., 1] - A[..., 1], B[..., 0] - A[..., 0])
    psi = np.arctan2(B[..., 1], B[..., 0] - linkage.d_m)
    gain = (linkage.a_m * np.sin(theta - phi)) / (linkage.c_m * np.sin(psi - phi))
    gain = linkage.alpha_sign * linkage.servo_sign * gain
    out = gain * rate
    return float(out) if np.ndim(servo_rad) == 0 and np.ndim(servo_rate) == 0 else out


def as_built(linkage: Linkage) -> AsBuilt:
    """What the dimensions really achieve: toggle-to-toggle swing and input range, extremes
    of the transmission angle over the operating range, Grashof crank-rocker test.

    Swing/range follow the corrected paper eqs. 1-2 (module docstring steps 3-5). For a
    non-crank-rocker every angle is NaN and ``is_crank_rocker`` is False.
    """
    if not isinstance(linkage, Linkage):
        raise TypeError(f"expected a Linkage, got {type(linkage).__name__}")
    nan = float("nan")
    if not linkage.is_crank_rocker:
        return AsBuilt(nan, nan, nan, nan, False, nan, nan)
    e1, _, e2, _ = toggle_angles(linkage.a_m, linkage.b_m, linkage.c_m, linkage.d_m)
    R = linkage.input_range_rad
    # mu(theta) is monotone in cos(theta): extremes at the arc ends or at theta = 0, pi.
    cands = [0.0, R]
    for th in (0.0, math.pi):
        u = math.remainder(linkage.servo_sign * (th - linkage.servo0_rad) - R / 2.0, 2.0 * math.pi) + R / 2.0
        if 0.0 <= u <= R:
            cands.append(u)
    mus = np.asarray(transmission_angle(linkage, np.asarray(cands)))
    return AsBuilt(
        output_swing_rad=linkage.alpha_max_rad,
        input_range_rad=R,
        min_transmission_rad=float(mus.min()),
        max_transmission_rad=float(mus.max()),
        is_crank_rocker=True,
        alpha_max_rad=linkage.alpha_max_rad,
        toggle_shift_rad=e2 - e1,
    )


def synthesize(
    a_m: float,
    c_m: float,
    input_range_rad: float = math.radians(160.0),
    output_range_rad: float = math.radians(90.0),
    b0: float = 0.03569,
    d0: float = 0.04248,
    *,
    toggle_shift_sign: int = +1,
) -> Linkage:
    """Solve for coupler ``b`` and ground ``d`` given horn ``a`` and rocker ``c`` (paper eqs. 1-2).

    Unknowns ``b, d``; the paper's auxiliary angles ``epsilon, gamma`` are eliminated with the
    law of cosines (module docstring step 3). Residuals (rad)::

        gamma_2 - gamma_1 - output_range                                 (paper: 90 deg)
        epsilon_2 - epsilon_1 - toggle_shift_sign * (pi - input_range)   (paper: +20 deg)

    solved by ``scipy.optimize.least_squares(method='trf')`` (trust region) with ``b > a``,
    ``d > 0``. ``toggle_shift_sign=+1`` is the paper's figure (epsilon grows from red to blue);
    ``-1`` gives the mirror solution, which also has a 160 deg short arc. The default initial
    guess is the paper's published b, d. Raises ValueError if the residual exceeds
    ``SYNTH_TOL_RAD``, a length is non-positive, or the result is not a crank-rocker; the result
    is re-checked with :func:`as_built`.
    """
    a, c = float(a_m), float(c_m)
    if not (math.isfinite(a) and math.isfinite(c) and a > 0 and c > 0):
        raise ValueError(f"a_m and c_m must be positive lengths, got a={a_m!r}, c={c_m!r}")
    if not 0.0 < input_range_rad < math.pi:
        raise ValueError(f"input_range_rad must be in (0, pi) (short crank arc), got {input_range_rad!r}")
    if not 0.0 < output_range_rad < math.pi:
        raise ValueError(f"output_range_rad must be in (0, pi), got {output_range_rad!r}")
    if toggle_shift_sign not in (1, -1):
        raise ValueError(f"toggle_shift_sign must be +1 or -1, got {toggle_shift_sign!r}")
    shift = toggle_shift_sign * (math.pi - input_range_rad)

    def resid(x):
        # Unknowns are b/a and d/a (dimensionless, well scaled). Outside the crank-rocker
        # region a toggle triangle does not exist; _ext_angle continues the angle linearly
        # there so the residual is not flat (a clamped acos would give spurious "solutions"
        # with degenerate triangles). Any such result is rejected below.
        b, d = x[0] * a, x[1] * a
        e1 = _ext_angle(c, b - a, d)
        g1 = _ext_angle(b - a, c, d)
        e2 = _ext_angle(c, b + a, d)
        g2 = _ext_angle(b + a, c, d)
        return np.array([g2 - g1 - output_range_rad, (e2 - e1) - shift])

    lb = [1.0 + 1e-9, 1e-9]
    x0 = np.maximum([float(b0) / a, float(d0) / a], [1.0 + 1e-6, 1e-6])
    sol = least_squares(resid, x0, method="trf", bounds=(lb, [np.inf, np.inf]),
                        xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    b, d = (float(v) * a for v in sol.x)
    res = float(np.max(np.abs(sol.fun)))
    req = f"(a={a:.6g} m, c={c:.6g} m, input {math.degrees(input_range_rad):.6g} deg, output {math.degrees(output_range_rad):.6g} deg)"
    if not (b > 0 and d > 0):
        raise ValueError(f"synthesis gave non-positive lengths b={b!r}, d={d!r} {req}")
    if res > SYNTH_TOL_RAD or not _is_crank_rocker(a, b, c, d):
        raise ValueError(
            f"no valid crank-rocker found {req}: best b={b:.6g} m, d={d:.6g} m, residual "
            f"{res:.3g} rad, crank-rocker={_is_crank_rocker(a, b, c, d)}; the requirements may "
            "be infeasible for these a, c, or try other b0/d0"
        )
    link = Linkage(a, b, c, d)
    ab = as_built(link)
    if (abs(ab.output_swing_rad - output_range_rad) > 1e-8
            or abs(ab.input_range_rad - input_range_rad) > 1e-8):
        raise ValueError(f"synthesized linkage b={b:.6g}, d={d:.6g} m fails the as-built check {req}")
    return link
