# flown by morpho run (/work/main/test/data/missions/fold_unfold.yaml)
order: snap
description: 'golden bag: fold and unfold while hovering'
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.0], yaw: 0.0, alpha: 0.0}
  - {t: 3.0, pos: [0.0, 0.0, -1.0], alpha: 1.5708}
  - {t: 3.5, pos: [0.0, 0.0, -1.0]}
  - {t: 6.5, pos: [0.0, 0.0, -1.0], alpha: 0.0}
  - {t: 7.0, pos: [0.0, 0.0, -1.0]}
