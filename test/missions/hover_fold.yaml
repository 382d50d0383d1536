# Graph test: hover, fold to pi/2 in flight, unfold, hover (about 11 s after take-off).
order: snap
description: "Hover with an in-flight fold and unfold (graph test)"
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0, alpha: 0.0}
  - {t: 1.5, pos: [0.0, 0.0, -1.0], alpha: 0.0}
  - {t: 4.5, pos: [0.0, 0.0, -1.0], alpha: 1.5708}
  - {t: 6.0, pos: [0.0, 0.0, -1.0], alpha: 1.5708}
  - {t: 9.0, pos: [0.0, 0.0, -1.0], alpha: 0.0}
  - {t: 10.0, pos: [0.0, 0.0, -1.0], alpha: 0.0}
