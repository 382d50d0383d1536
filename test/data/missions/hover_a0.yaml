# Golden bag "hover_a0": hover at alpha = 0 (paper IV-A, shortened to 2 s so the whole run,
# take-off and landing included, stays a small bag). Regenerate: tools/make_golden_bags.py
order: snap
description: "golden bag: 2 s hover at (0, 0, -1.0) m, alpha 0"
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0}
  - {t: 2.0, pos: [0.0, 0.0, -1.0]}
