# The paper's simulation environment (section IV-E-1, Fig. "Simulation Environment"),
# rebuilt from its description: a 330 mm narrow entrance, a 468 mm narrow space, and walls
# that force several turns. The unfolded vehicle is 447 mm wide: it cannot pass the
# entrance and would have 10.5 mm per side in the narrow space.
#
#   x (north)
#   ^   goal (6.5, 1.0)
#   |
#   |  ######## corridor_west ###|   |#### corridor_east ##########   x 3.6 .. 5.1
#   |                          468 mm narrow space at y = -1.0
#   |      (antechamber: turn west, then north)
#   |  ############### entrance_west ##############|   |## east ##   x 1.5 .. 1.7
#   |                                       330 mm entrance at y = 1.2
#   |   start (0, 0)
#   +------------------------------------------------------> y (east)
#
# All walls are floor-to-ceiling boxes (z from -3 to 0, map_ned); the flight area's bounds
# are walls too. Plan it with:
#   morpho plan config/worlds/gap_course.yaml -o config/missions/gap_course.yaml
description: "Narrow-gap course after the paper's simulation environment: 330 mm entrance, 468 mm narrow space"
start: [0.0, 0.0, -1.2]
start_yaw: 0.0
goal: [6.5, 1.0, -1.2]
bounds: {min: [-1.0, -2.5, -3.0], max: [7.5, 2.5, 0.0]}
obstacles:
  - {name: entrance_west, min: [1.5, -2.5, -3.0], max: [1.7, 1.035, 0.0]}
  - {name: entrance_east, min: [1.5, 1.365, -3.0], max: [1.7, 2.5, 0.0]}
  - {name: corridor_west, min: [3.6, -2.5, -3.0], max: [5.1, -1.234, 0.0]}
  - {name: corridor_east, min: [3.6, -0.766, -3.0], max: [5.1, 2.5, 0.0]}
