# Paper section IV-C: "shape 8" at constant altitude -1.2 m, flown at alpha = 0, pi/4, pi/2.
# Lemniscate of Gerono, 2 m wide (y) and 1 m deep (x), one loop in 20 s, starting and
# ending at rest at the crossing point (the waypoint times ease in and out over 2.5 s, so
# the speed peaks at ~0.5 m/s instead of overshooting the lobes).
# The fold angle is the mission-level `alpha`; override it with
#   morpho traj config/missions/figure8.yaml --alpha 0.7854
order: snap
description: "Shape-8 (paper IV-C), 2 m x 1 m at z = -1.2 m in 20 s, at the mission-level alpha"
alpha: 0.0
waypoints:
  - {t: 0.00, pos: [0.0000, 0.0000, -1.2], yaw: 0.0}
  - {t: 2.34, pos: [0.3536, 0.3827, -1.2]}
  - {t: 3.44, pos: [0.5000, 0.7071, -1.2]}
  - {t: 4.53, pos: [0.3536, 0.9239, -1.2]}
  - {t: 5.63, pos: [0.0000, 1.0000, -1.2]}
  - {t: 6.72, pos: [-0.3536, 0.9239, -1.2]}
  - {t: 7.81, pos: [-0.5000, 0.7071, -1.2]}
  - {t: 8.91, pos: [-0.3536, 0.3827, -1.2]}
  - {t: 10.00, pos: [0.0000, 0.0000, -1.2]}
  - {t: 11.09, pos: [0.3536, -0.3827, -1.2]}
  - {t: 12.19, pos: [0.5000, -0.7071, -1.2]}
  - {t: 13.28, pos: [0.3536, -0.9239, -1.2]}
  - {t: 14.38, pos: [0.0000, -1.0000, -1.2]}
  - {t: 15.47, pos: [-0.3536, -0.9239, -1.2]}
  - {t: 16.56, pos: [-0.5000, -0.7071, -1.2]}
  - {t: 17.66, pos: [-0.3536, -0.3827, -1.2]}
  - {t: 20.00, pos: [0.0000, 0.0000, -1.2]}
