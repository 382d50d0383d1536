"""Alpha geometry of the MorphoCopter(4-2): arm angle, inertia, control action, rotors.

Frames: body FRD with x on the arms' midline (the paper's choice). The joint angle alpha
is split evenly: the upper arm lies at +A and the lower arm at -A from body x, where
A = pi/4 - alpha/2 (section II-B). The flight controller sits on the lower arm, whose
frame is the body frame yawed by +alpha/2 (eq. 18, 22).

Rotor order is PX4's quad X: 0 = front-right (upper arm), 1 = rear-left (upper arm),
2 = front-left (lower arm), 3 = rear-right (lower arm). Index 0-based here, 1-based in PX4.
"""
from __future__ import annotations

import numpy as np

from .vehicle import Vehicle

#: Which arm each rotor is on (True = upper) and the sign of its position along that arm.
ROTOR_ON_UPPER = np.array([True, True, False, False])
ROTOR_ARM_SIGN = np.array([1.0, -1.0, 1.0, -1.0])


def arm_angle_A(alpha_rad):
    """A(alpha) = pi/4 - alpha/2: angle between body x and either arm (section II-B)."""
    return np.pi / 4.0 - 0.5 * np.asarray(alpha_rad, dtype=float)


def inertia_x(A_rad, vehicle: Vehicle):
    """I_x(A) = (I_uy + I_ly) sin^2 A + (I_ux + I_lx) cos^2 A — paper eq. (3), roll axis."""
    i = vehicle.inertia
    A = np.asarray(A_rad, dtype=float)
    return (i.I_uy + i.I_ly) * np.sin(A) ** 2 + (i.I_ux + i.I_lx) * np.cos(A) ** 2


def inertia_y(A_rad, vehicle: Vehicle):
    """I_y(A) = (I_uy + I_ly) cos^2 A + (I_ux + I_lx) sin^2 A — paper eq. (4), pitch axis."""
    i = vehicle.inertia
    A = np.asarray(A_rad, dtype=float)
    return (i.I_uy + i.I_ly) * np.cos(A) ** 2 + (i.I_ux + i.I_lx) * np.sin(A) ** 2


def inertia_z(vehicle: Vehicle) -> float:
    """I_z: yaw inertia, constant in alpha.

    The paper gives no I_z. The arms are treated as planar bodies in the x-y plane, so by
    the perpendicular-axis theorem each arm's axial moment is I_ax + I_ay and the sum does
    not depend on how the arms are rotated about z.
    """
    i = vehicle.inertia
    return i.I_ux + i.I_uy + i.I_lx + i.I_ly


def inertia_tensor_frd(alpha_rad: float, vehicle: Vehicle) -> np.ndarray:
    """Full 3x3 inertia tensor about the pivot in body FRD at joint angle alpha.

    Each arm's tensor diag(I_ax, I_ay, I_ax + I_ay) is rotated about z by its arm angle
    (+A upper, -A lower) and summed. The diagonal reproduces eq. (3)-(4); unlike the paper
    this keeps the product of inertia I_xy = [(I_ux - I_uy) - (I_lx - I_ly)] sin A cos A,
    which is non-zero because the two arms differ (about 6 % of I_x at alpha = 0).
    """
    A = float(arm_angle_A(alpha_rad))
    i = vehicle.inertia
    total = np.zeros((3, 3))
    for ix, iy, angle in ((i.I_ux, i.I_uy, A), (i.I_lx, i.I_ly, -A)):
        c, s = np.cos(angle), np.sin(angle)
        rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        total += rz @ np.diag([ix, iy, ix + iy]) @ rz.T
    return total


def tau_x_paper(A_rad, thrust_n, vehicle: Vehicle):
    """tau_x(A) = T/4 cos(delta) l sin A + K_m T/4 sin(delta) cos A — paper eq. (6).

    Roll moment per propeller for total thrust T. The reaction-moment term adds to the
    thrust term only for the spin directions of the vehicle file (see rotors.spin).
    """
    g, km = vehicle.geometry, vehicle.rotors.moment_coefficient_m
    A = np.asarray(A_rad, dtype=float)
    d = g.motor_tilt_rad
    return thrust_n / 4.0 * (np.cos(d) * g.arm_length_m * np.sin(A) + km * np.sin(d) * np.cos(A))


def tau_y_paper(A_rad, thrust_n, vehicle: Vehicle):
    """tau_y(A) = T/4 cos(delta) l cos A + K_m T/4 sin(delta) sin A — paper eq. (7), as printed.

    As printed the reaction term carries a + sign. For a physical vehicle it cannot have
    the same sign in eq. (6) and (7) at once: the horizontal part of rotor i's reaction
    moment is s_i K_m T_i sin(delta) u_i (u_i the outward arm direction, s_i its spin), and
    the roll pattern weights it by -sign(y_i) while the pitch pattern weights it by
    +sign(x_i), so whatever spin makes it add to roll makes it subtract from pitch. See
    :func:`tau_y_consistent` and docs/paper-notes.md.
    """
    g, km = vehicle.geometry, vehicle.rotors.moment_coefficient_m
    A = np.asarray(A_rad, dtype=float)
    d = g.motor_tilt_rad
    return thrust_n / 4.0 * (np.cos(d) * g.arm_length_m * np.cos(A) + km * np.sin(d) * np.sin(A))


def tau_y_consistent(A_rad, thrust_n, vehicle: Vehicle):
    """Pitch moment per propeller consistent with eq. (6) and the spin directions.

    tau_y(A) = T/4 cos(delta) l cos A - K_m T/4 sin(delta) sin A: the correction of eq. (7)
    for a vehicle whose tilt reaction adds to roll (proved against B(alpha) in the tests).
    """
    g, km = vehicle.geometry, vehicle.rotors.moment_coefficient_m
    A = np.asarray(A_rad, dtype=float)
    d = g.motor_tilt_rad
    return thrust_n / 4.0 * (np.cos(d) * g.arm_length_m * np.cos(A) - km * np.sin(d) * np.sin(A))


def adaptation_factors(alpha_rad, vehicle: Vehicle, *, pitch: str = "consistent"):
    """(k_roll, k_pitch) of eq. (25): gain multipliers relative to alpha = 0.

    k_roll = I_x(A)/I_x(A0) * tau_x(A0)/tau_x(A) and likewise for pitch, with A0 = pi/4.
    ``pitch='consistent'`` (default) uses :func:`tau_y_consistent`, the sign a physical
    vehicle has; it is also the one that reproduces the paper's own statement that the
    pitch gains stay "almost constant" (1.00-1.09 over alpha, against 1.00-1.36 with
    eq. (7) as printed). ``pitch='paper'`` uses eq. (7) as printed.
    """
    if pitch not in ("paper", "consistent"):
        raise ValueError(f"pitch must be 'paper' or 'consistent', got {pitch!r}")
    A = arm_angle_A(alpha_rad)
    A0 = np.pi / 4.0
    tau_y = tau_y_paper if pitch == "paper" else tau_y_consistent
    k_roll = inertia_x(A, vehicle) / inertia_x(A0, vehicle) * (
        tau_x_paper(A0, 1.0, vehicle) / tau_x_paper(A, 1.0, vehicle))
    k_pitch = inertia_y(A, vehicle) / inertia_y(A0, vehicle) * (
        tau_y(A0, 1.0, vehicle) / tau_y(A, 1.0, vehicle))
    return k_roll, k_pitch


def arm_directions_frd(alpha_rad: float) -> np.ndarray:
    """Unit vectors (4x3) from the pivot outward to each rotor, horizontal, body FRD."""
    A = float(arm_angle_A(alpha_rad))
    angles = np.where(ROTOR_ON_UPPER, A, -A)
    dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(4)], axis=1)
    return dirs * ROTOR_ARM_SIGN[:, None]


def rotor_positions_frd(alpha_rad: float, vehicle: Vehicle) -> np.ndarray:
    """Rotor hub positions (4x3, metres) relative to the C.O.M. in body FRD.

    Horizontal: l along each arm direction; vertical: the upper/lower arm rotor planes.
    """
    g = vehicle.geometry
    pos = arm_directions_frd(alpha_rad) * g.arm_length_m
    pos[:, 2] = np.where(ROTOR_ON_UPPER, g.rotor_z_upper_m, g.rotor_z_lower_m)
    return pos


def rotor_thrust_axes_frd(alpha_rad: float, vehicle: Vehicle) -> np.ndarray:
    """Unit thrust directions (4x3) in body FRD: up (-z) tilted inward along the arm by delta."""
    d = vehicle.geometry.motor_tilt_rad
    axes = -np.sin(d) * arm_directions_frd(alpha_rad)
    axes[:, 2] = -np.cos(d)
    return axes


def effectiveness_matrix(alpha_rad: float, vehicle: Vehicle) -> np.ndarray:
    """B(alpha), 4x4: rotor thrusts [N] -> [T, tau_x, tau_y, tau_z] (N, N m, body FRD).

    Column i: T_i's upward thrust component (-z), and the moment r_i x a_i from the thrust
    along its tilted axis a_i plus the reaction moment -s_i K_m a_i (s_i = +1 for a rotor
    spinning counter-clockwise seen from above, whose drag twists the body clockwise).
    """
    r = rotor_positions_frd(alpha_rad, vehicle)
    a = rotor_thrust_axes_frd(alpha_rad, vehicle)
    s = np.asarray(vehicle.rotors.spin, dtype=float)
    km = vehicle.rotors.moment_coefficient_m
    moments = np.cross(r, a) - (s * km)[:, None] * a
    return np.vstack([-a[:, 2], moments.T])


def wrench_from_thrusts(alpha_rad: float, thrusts_n, vehicle: Vehicle):
    """Body force (3,) and moment (3,) in FRD produced by the four rotor thrusts."""
    thrusts_n = np.asarray(thrusts_n, dtype=float)
    r = rotor_positions_frd(alpha_rad, vehicle)
    a = rotor_thrust_axes_frd(alpha_rad, vehicle)
    s = np.asarray(vehicle.rotors.spin, dtype=float)
    km = vehicle.rotors.moment_coefficient_m
    forces = a * thrusts_n[:, None]
    moment = np.cross(r, forces).sum(axis=0) - ((s * km * thrusts_n)[:, None] * a).sum(axis=0)
    return forces.sum(axis=0), moment


def hover_thrusts(alpha_rad: float, vehicle: Vehicle) -> np.ndarray:
    """Rotor thrusts that give upward thrust m g and zero moment at joint angle alpha."""
    B = effectiveness_matrix(alpha_rad, vehicle)
    return np.linalg.solve(B, np.array([vehicle.weight_n, 0.0, 0.0, 0.0]))
