# Golden bags "fold_<controller>": in-flight fold 0 -> pi/2 (3 s), 0.5 s folded, unfold
# pi/2 -> 0 (3 s) while hovering at (0, 0, -1.0) m; flown once per attitude controller
# (adaptive, fixed, allocation). A waypoint's alpha is reached by that waypoint's time.
# Regenerate: tools/make_golden_bags.py
order: snap
description: "golden bag: fold and unfold while hovering"
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0, alpha: 0.0}
  - {t: 3.0, pos: [0.0, 0.0, -1.0], alpha: 1.5708}
  - {t: 3.5, pos: [0.0, 0.0, -1.0]}
  - {t: 6.5, pos: [0.0, 0.0, -1.0], alpha: 0.0}
  - {t: 7.0, pos: [0.0, 0.0, -1.0]}
