# MorphoCopter(4-2), as built in the paper (appendix table "hardware details") plus the
# geometry the paper implies. SI units; angles in degrees in this file only (converted on
# load). Values marked "estimate" are not in the paper; see docs/paper-notes.md.
name: MorphoCopter(4-2)
mass_kg: 1.8                      # table: m
gravity_mps2: 9.81

geometry:
  arm_length_m: 0.21821           # table: propeller to C.O.M. distance l
  motor_tilt_deg: 25.0            # section II-D: 23.49 deg rounded up to 25 for manufacture
  # Envelope disc per rotor used for width and clearance. The paper's 447 mm at alpha = 0
  # is 2 l sin(pi/4) + D, so D = 447 - 308.6 = 138.4 mm; its 138 mm folded width is D.
  footprint_diameter_m: 0.1384
  prop_diameter_m: 0.1245         # T-Motor 4943 tri-blade: 4.9 in
  rotor_z_upper_m: -0.030         # estimate: upper-arm rotor plane above the C.O.M. (FRD, z down)
  rotor_z_lower_m: 0.015          # estimate: lower-arm rotor plane below the C.O.M.

inertia:                          # about the joint pivot (table)
  I_ux_kgm2: 1.80e-3              # upper arm, axis along the arm
  I_uy_kgm2: 11.72e-3             # upper arm, axis across the arm
  I_lx_kgm2: 2.42e-3              # lower arm, axis along the arm
  I_ly_kgm2: 14.29e-3             # lower arm, axis across the arm

rotors:
  moment_coefficient_m: 0.055     # table: K_m (reaction moment per newton of thrust)
  thrust_max_n: 10.0              # estimate: 2207 2500 KV + 4943 on 4S, per motor
  thrust_min_n: 0.2               # estimate: idle thrust of a spinning motor
  time_constant_s: 0.03           # estimate: first-order motor response
  # Rotor order is PX4's quad X: 1 front-right and 2 rear-left on the upper arm,
  # 3 front-left and 4 rear-right on the lower arm. +1 = counter-clockwise seen from
  # above. These are reversed from PX4's default quad X so that the inward tilt's
  # reaction moment adds to roll, as eq. (6) requires (see docs/paper-notes.md).
  spin: [-1, -1, 1, 1]

fold:
  alpha_min_rad: 0.0
  alpha_max_rad: 1.5707963267948966
  full_fold_time_s: 2.0           # "in just a few seconds": time for 0 -> pi/2 at servo speed

# Four-bar: servo horn a -> coupler b -> rocker c on the upper arm, ground link d.
# The published d = 42.48 mm does not meet the paper's own requirements: as built it swings
# the arm only 88.4 deg over a 172.1 deg servo range (`morpho design`). The stack flies the
# linkage that meets them, solved from the corrected eq. (1)-(2); the published dimensions
# stay here for the as-built check.
linkage:
  a_m: 0.02433                    # servo horn (given)
  b_m: 0.035686                   # coupler: synthesis (published 35.69 mm agrees)
  c_m: 0.035                      # rocker on the upper arm (design choice)
  d_m: 0.045810                   # servo axis to upper-arm pivot: synthesis (published 42.48 mm)
  input_range_deg: 160.0          # requirement
  output_range_deg: 90.0          # requirement
  published: {b_m: 0.03569, d_m: 0.04248}

limits:
  max_tilt_deg: 35.0              # position controller tilt limit
  max_speed_mps: 2.0              # trajectory feasibility
  max_thrust_fraction: 0.85       # of the upward thrust the motors can give, for trajectories

# Gains the stack flies with. The appendix's gains cannot be used literally in the paper's
# equations (11) and (23): with f = m(a + kp e_p + kv e_v + ki int e_p) the x/y triple
# [P, I, D] = [1.4, 1.4, 0.2] gives s^3 + 0.2 s^2 + 1.4 s + 1.4, which Routh-Hurwitz
# rejects (0.2 * 1.4 < 1.4). They are kept below as paper_gains for reference.
gains:
  # Position ki sized for the campaign's winds and C.O.M. offsets (docs/paper-notes.md item 19):
  # xy s^3 + 3 s^2 + 4 s + 2 = (s + 1)(s^2 + 2 s + 2), a 1 s integral mode (was ~6 s with ki
  # 0.6); ki x limit = 1.0 m/s^2 xy (a 3 m/s gust's drag plus a 2 cm offset's tilt), 1.25 z
  # (the 30 % motor loss's 1.05 m/s^2 deficit, an 8 % heavier vehicle with weak motors).
  position_xy: {kp: 4.0, ki: 2.0, kv: 3.0}      # 1/s^2, 1/s^3, 1/s (acceleration per metre ...)
  position_z: {kp: 6.0, ki: 2.5, kv: 4.0}
  # Attitude ki and the integral limit trim a 2 cm C.O.M. offset of one arm and a 30 % loss of
  # one motor (docs/paper-notes.md items 18, 19): trim torque ki * limit = 0.9 N m roll/pitch,
  # 0.18 N m yaw (the 30 % loss needs 0.345 / 0.104 N m, a 2 cm lower-arm offset 0.178 N m);
  # kp/ki = 0.73 s roll/pitch, 1.3 s yaw, so the trim is in place within a 5 s hover.
  attitude_roll_pitch: {kp: 2.2, ki: 3.0, kd: 0.30}   # N m / rad, N m / (rad s), N m s / rad at alpha = 0
  attitude_yaw: {kp: 0.8, ki: 0.6, kd: 0.25}
  integral_limit_position_m_s: 0.5       # 1.0 winds up on take-off (the integrator has no error-size anti-windup)
  integral_limit_attitude_rad_s: 0.3

paper_gains:                      # appendix table, [P, I, D]
  xy: [1.4, 1.4, 0.2]
  z: [5.0, 4.5, 0.75]
  roll_pitch: [0.5, 0.075, 0.004]
  yaw: [0.2, 0.1, 0.004]
