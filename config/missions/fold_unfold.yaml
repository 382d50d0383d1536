# In-flight fold and unfold (paper: "fold ... in just a few seconds"): 0 -> pi/2 -> 0 while
# hovering, then 0 -> pi/2 while flying 2 m north and pi/2 -> 0 while flying back.
# A waypoint's alpha is reached by that waypoint's time; the change starts at the previous
# waypoint (see docs/trajectory.md). Consecutive waypoints at the same place hover.
order: snap
description: "Fold/unfold while hovering and while moving"
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 4.0, pos: [0.0, 0.0, -1.2], alpha: 1.5708}
  - {t: 7.0, pos: [0.0, 0.0, -1.2]}
  - {t: 11.0, pos: [0.0, 0.0, -1.2], alpha: 0.0}
  - {t: 17.0, pos: [2.0, 0.0, -1.2], alpha: 1.5708}
  - {t: 23.0, pos: [0.0, 0.0, -1.2], alpha: 0.0}
  - {t: 26.0, pos: [0.0, 0.0, -1.2]}
