# Paper section IV-C: "shape 8" at constant altitude -1.2 m, flown at alpha = 0, pi/4, pi/2.
# Lemniscate of Gerono, 2 m wide (y) and 1 m deep (x), one loop in 20 s (peak ~0.55 m/s).
# The fold angle is the mission-level `alpha`; override it with
#   morpho traj config/missions/figure8.yaml --alpha 0.7854
order: snap
description: "Shape-8 (paper IV-C), 2 m x 1 m at z = -1.2 m in 20 s, at the mission-level alpha"
alpha: 0.0
waypoints:
  - {t: 0.00, pos: [0.0000, 0.0000, -1.2], yaw: 0.0}
  - {t: 1.25, pos: [0.3536, 0.3827, -1.2]}
  - {t: 2.50, pos: [0.5000, 0.7071, -1.2]}
  - {t: 3.75, pos: [0.3536, 0.9239, -1.2]}
  - {t: 5.00, pos: [0.0000, 1.0000, -1.2]}
  - {t: 6.25, pos: [-0.3536, 0.9239, -1.2]}
  - {t: 7.50, pos: [-0.5000, 0.7071, -1.2]}
  - {t: 8.75, pos: [-0.3536, 0.3827, -1.2]}
  - {t: 10.00, pos: [0.0000, 0.0000, -1.2]}
  - {t: 11.25, pos: [0.3536, -0.3827, -1.2]}
  - {t: 12.50, pos: [0.5000, -0.7071, -1.2]}
  - {t: 13.75, pos: [0.3536, -0.9239, -1.2]}
  - {t: 15.00, pos: [0.0000, -1.0000, -1.2]}
  - {t: 16.25, pos: [-0.3536, -0.9239, -1.2]}
  - {t: 17.50, pos: [-0.5000, -0.7071, -1.2]}
  - {t: 18.75, pos: [-0.3536, -0.3827, -1.2]}
  - {t: 20.00, pos: [0.0000, 0.0000, -1.2]}
