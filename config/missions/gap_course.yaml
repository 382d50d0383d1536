# Planned by `morpho plan config/worlds/gap_course.yaml -o config/missions/gap_course.yaml --margin 0.03`.
# Verified: the trajectory keeps the footprint (rotor discs + arms) at least 30.6 mm from every obstacle (margin 30 mm).
# Regenerate instead of editing by hand.
order: snap
description: 'planned by morpho plan from config/worlds/gap_course.yaml with a 30 mm margin; passages: 330 mm at (1.51, 1.20) -> alpha 1.007; 468 mm at (3.62, -1.00) -> alpha 0.297'
waypoints:
  - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 1.34, pos: [0.116, 0.243, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 1.91, pos: [0.2319, 0.486, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 2.449, pos: [0.3479, 0.7291, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 3.09, pos: [0.4659, 0.971, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 4.13, pos: [0.6617, 1.1507, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 6.105, pos: [1.1477, 1.2, -1.2], yaw: 0.0, alpha: 1.007}
  - {t: 7.305, pos: [1.4477, 1.2, -1.2], yaw: 0.0, alpha: 1.007}
  - {t: 8.505, pos: [1.7477, 1.2, -1.2], yaw: 0.0, alpha: 1.007}
  - {t: 9.105, pos: [1.8977, 1.2, -1.2], yaw: 0.0, alpha: 1.007}
  - {t: 9.705, pos: [2.0477, 1.2, -1.2], yaw: 0.0, alpha: 1.007}
  - {t: 11.679, pos: [2.5254, 1.1303, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 12.4, pos: [2.6271, 0.9844, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 12.97, pos: [2.648, 0.806, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 13.363, pos: [2.6575, 0.626, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 13.723, pos: [2.6669, 0.4459, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 14.084, pos: [2.6763, 0.2659, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 14.445, pos: [2.6857, 0.0858, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 14.805, pos: [2.6952, -0.0942, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 15.166, pos: [2.7046, -0.2743, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 15.526, pos: [2.714, -0.4543, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 15.913, pos: [2.7234, -0.6343, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 16.406, pos: [2.7531, -0.8109, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 16.986, pos: [2.8675, -0.9471, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 17.707, pos: [3.0373, -1.0, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 18.677, pos: [3.2798, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 19.9, pos: [3.5855, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 21.123, pos: [3.8913, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 22.345, pos: [4.197, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 23.568, pos: [4.5027, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 24.791, pos: [4.8084, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 26.014, pos: [5.1141, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 27.237, pos: [5.4198, -1.0, -1.2], yaw: 0.0, alpha: 0.297}
  - {t: 28.207, pos: [5.6624, -1.0, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 29.112, pos: [5.8769, -0.9328, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 29.741, pos: [6.0193, -0.759, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 30.26, pos: [6.0822, -0.54, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 30.716, pos: [6.1419, -0.32, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 31.172, pos: [6.2016, -0.1, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 31.628, pos: [6.2613, 0.12, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 32.084, pos: [6.3209, 0.34, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 32.54, pos: [6.3806, 0.56, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 33.052, pos: [6.4403, 0.78, -1.2], yaw: 0.0, alpha: 0.0}
  - {t: 34.285, pos: [6.5, 1.0, -1.2], yaw: 0.0, alpha: 0.0}
