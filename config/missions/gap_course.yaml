# Planned by `morpho plan config/worlds/gap_course.yaml -o config/missions/gap_course.yaml --margin 0.06`.
# Verified: the trajectory keeps the footprint (rotor discs + arms) at least 60.3 mm from every obstacle (margin 60 mm).
# Regenerate instead of editing by hand.
order: snap
description: 'planned by morpho plan from config/worlds/gap_course.yaml with a 60 mm margin; passages: 330 mm at (1.51, 1.20) -> alpha 1.288; 468 mm at (3.61, -1.00) -> alpha 0.621'
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 1.289, pos: [0.1012, 0.228, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 1.831, pos: [0.2023, 0.4559, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 2.33, pos: [0.3035, 0.6839, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 2.956, pos: [0.4047, 0.9118, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 3.934, pos: [0.555, 1.1071, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 6.306, pos: [1.1277, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 6.946, pos: [1.2877, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 7.586, pos: [1.4477, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 8.226, pos: [1.6077, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 8.866, pos: [1.7677, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 9.506, pos: [1.9277, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 10.146, pos: [2.0877, 1.2, -1.2], yaw: 0.0, alpha: 1.288}
  - {t: 12.518, pos: [2.628, 1.0521, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 13.228, pos: [2.671, 0.8824, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 13.799, pos: [2.6731, 0.7049, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 14.191, pos: [2.6751, 0.5274, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 14.546, pos: [2.6771, 0.35, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 14.901, pos: [2.6792, 0.1725, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 15.256, pos: [2.6812, -0.005, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 15.611, pos: [2.6832, -0.1825, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 15.966, pos: [2.6853, -0.3599, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 16.324, pos: [2.6873, -0.5374, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 16.761, pos: [2.6897, -0.7149, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 17.337, pos: [2.7502, -0.8791, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 18.047, pos: [2.8912, -0.9826, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 19.476, pos: [3.2464, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 20.733, pos: [3.5607, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 21.99, pos: [3.8749, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 23.247, pos: [4.1892, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 24.504, pos: [4.5035, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 25.762, pos: [4.8178, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 27.019, pos: [5.1321, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 28.276, pos: [5.4464, -1.0, -1.2], yaw: 0.0, alpha: 0.621}
  - {t: 29.704, pos: [5.8025, -0.988, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 30.57, pos: [5.9869, -0.8788, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 31.185, pos: [6.0843, -0.6877, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 31.648, pos: [6.1363, -0.4767, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 32.083, pos: [6.1883, -0.2657, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 32.517, pos: [6.2402, -0.0548, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 32.952, pos: [6.2922, 0.1562, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 33.386, pos: [6.3441, 0.3671, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 33.821, pos: [6.3961, 0.5781, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 34.32, pos: [6.448, 0.789, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 35.523, pos: [6.5, 1.0, -1.2], yaw: 0.0, alpha: 0.0}
