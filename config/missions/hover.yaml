# Paper section IV-A: hover at x = 0, y = 0, z = -1.2 m (map_ned) at a fixed fold angle.
# The fold angle is the mission-level `alpha` (radians); fly it folded with
#   morpho traj config/missions/hover.yaml --alpha 1.5708
order: snap
description: "Hover at (0, 0, -1.2) m for 30 s (paper IV-A), at the mission-level alpha"
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0}
  - {t: 30.0, pos: [0.0, 0.0, -1.2]}
