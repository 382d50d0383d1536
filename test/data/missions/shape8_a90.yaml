# Golden bag "shape8_a90": a shape-8 (paper IV-C) fully folded, alpha = pi/2. Lemniscate of
# Gerono 1.2 m wide (y) and 0.6 m deep (x) at z = -1.0 m in 10 s; the golden bag keeps a
# 4 s excerpt of the figure. Regenerate: tools/make_golden_bags.py
order: snap
description: "golden bag: shape-8 1.2 m x 0.6 m in 10 s at alpha pi/2"
alpha: 1.5708
waypoints:
  - {t: 0.00, pos: [0.0000, 0.0000, -1.0], yaw: 0.0}
  - {t: 1.30, pos: [0.2121, 0.2296, -1.0]}
  - {t: 1.85, pos: [0.3000, 0.4243, -1.0]}
  - {t: 2.40, pos: [0.2121, 0.5543, -1.0]}
  - {t: 2.95, pos: [0.0000, 0.6000, -1.0]}
  - {t: 3.50, pos: [-0.2121, 0.5543, -1.0]}
  - {t: 4.05, pos: [-0.3000, 0.4243, -1.0]}
  - {t: 4.60, pos: [-0.2121, 0.2296, -1.0]}
  - {t: 5.00, pos: [0.0000, 0.0000, -1.0]}
  - {t: 5.40, pos: [0.2121, -0.2296, -1.0]}
  - {t: 5.95, pos: [0.3000, -0.4243, -1.0]}
  - {t: 6.50, pos: [0.2121, -0.5543, -1.0]}
  - {t: 7.05, pos: [0.0000, -0.6000, -1.0]}
  - {t: 7.60, pos: [-0.2121, -0.5543, -1.0]}
  - {t: 8.15, pos: [-0.3000, -0.4243, -1.0]}
  - {t: 8.70, pos: [-0.2121, -0.2296, -1.0]}
  - {t: 10.00, pos: [0.0000, 0.0000, -1.0]}
