# Paper section IV-D: diamond at constant altitude -1.2 m with sharp corners, flown at
# alpha = 0, 1 and pi/2. The corners are true corners: `stop: true` brings the vehicle to
# rest there (a polynomial flown through a corner would round it off and overshoot).
# Override the fold angle with  morpho traj config/missions/diamond.yaml --alpha 1.0
order: snap
description: "Diamond (paper IV-D), vertices 1 m from the centre, z = -1.2 m, stops at the corners"
alpha: 0.0
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0}
  - {t: 3.0, pos: [1.0, 0.0, -1.2], stop: true}
  - {t: 7.0, pos: [0.0, 1.0, -1.2], stop: true}
  - {t: 11.0, pos: [-1.0, 0.0, -1.2], stop: true}
  - {t: 15.0, pos: [0.0, -1.0, -1.2], stop: true}
  - {t: 19.0, pos: [1.0, 0.0, -1.2], stop: true}
  - {t: 22.0, pos: [0.0, 0.0, -1.2]}
