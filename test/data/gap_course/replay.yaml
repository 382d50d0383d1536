# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'the planned gap course (morpho run''s default): the fold into and through
  the first gap'
command: morpho run --out /tmp/gw/work/gap_course --speed 1.0 --seed 0 --controller
  adaptive --no-plots --quiet
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 17.06
  pos_ned:
  - 0.006977496891671232
  - 0.004636777820005943
  - 0.00031640626659060585
  paused_s: 0.0
mission_start_s: 20.661037
window_s:
- 24.661037
- 28.661037
recorded: '2026-12-17'
