# Graph fault and split tests: take off, hover at 1.0 m for 10 s, land (alpha 0).
order: snap
description: "hover at 1.0 m (fault and split tests)"
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0}
  - {t: 10.0, pos: [0.0, 0.0, -1.0]}
