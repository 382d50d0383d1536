# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'the planned gap course (morpho run''s default): the fold into and through
  the first gap'
command: morpho run --out /tmp/morpho_golden_ui1yzmzj/gap_course --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 15.4
  pos_ned:
  - 0.0017928319874979733
  - 0.0011347126706858987
  - -7.569138596781792e-05
  paused_s: 0.0
mission_start_s: 18.999779
window_s:
- 22.999779
- 26.999779
recorded: '2026-12-23'
