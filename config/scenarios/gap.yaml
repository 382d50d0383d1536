# Narrow-gap course for `morpho sim gap` (paper section IV-E), hand-written: used until the
# gap planner's world (config/worlds/gap_course.yaml) and planned mission
# (config/missions/gap_course.yaml) are in this build; then those are flown instead.
#
# Walls are axis-aligned boxes in map_ned (metres, z down, floor at 0, 3 m high).
# Gap 1 (north of the start): 330 mm opening in a wall across x = 2.0..2.2 m -- narrower
#   than the unfolded vehicle (447 mm): flown fully folded (138 mm wide, 96 mm each side).
# Gap 2 (after a left turn): 468 mm opening in a wall across y = 2.0..2.2 m, the two walls
#   meeting in a corner -- flown heading east at alpha = 0.77 rad (299 mm wide: the least fold
#   leaving 80 mm each side, morpho_model.footprint.alpha_for_width(0.468, v, 0.08)).
description: "Gap course: 330 mm then 468 mm with a turn, paper IV-E (hand-written mission)"
world:
  boxes:
    - {name: gap1_west, min_ned: [2.0, -2.0, -3.0], max_ned: [2.2, -0.165, 0.0]}
    - {name: gap1_east, min_ned: [2.0, 0.165, -3.0], max_ned: [2.2, 2.0, 0.0]}
    - {name: gap2_south, min_ned: [2.2, 2.0, -3.0], max_ned: [3.266, 2.2, 0.0]}
    - {name: gap2_north, min_ned: [3.734, 2.0, -3.0], max_ned: [5.0, 2.2, 0.0]}
mission:
  order: snap
  waypoints:
    - {t: 0.0, pos: [0.0, 0.0, -1.2], yaw: 0.0, alpha: 0.0}
    - {t: 4.0, pos: [1.0, 0.0, -1.2], alpha: 1.5708}     # fold while approaching gap 1
    - {t: 6.5, pos: [2.1, 0.0, -1.2]}                   # in gap 1
    - {t: 9.0, pos: [3.5, 0.0, -1.2], stop: true}
    - {t: 12.0, pos: [3.5, 0.0, -1.2], yaw: 1.5708, alpha: 0.7725}   # turn, partial unfold
    - {t: 15.0, pos: [3.5, 1.4, -1.2]}
    - {t: 17.0, pos: [3.5, 2.1, -1.2]}                  # in gap 2
    - {t: 19.0, pos: [3.5, 2.9, -1.2]}
    - {t: 22.0, pos: [3.5, 3.5, -1.2], alpha: 0.0, stop: true}
    - {t: 24.0, pos: [3.5, 3.5, -1.2]}
