# flown by morpho run (/work/main/test/data/missions/hover_a0.yaml)
order: snap
description: 'golden bag: 2 s hover at (0, 0, -1.0) m, alpha 0'
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0}
  - {t: 2.0, pos: [0.0, 0.0, -1.0]}
