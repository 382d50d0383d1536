# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'shape-8 at alpha pi/2: 4 s in the middle of the figure'
command: morpho run --out /tmp/gw/work/shape8_a90 --speed 1.0 --seed 0 --controller
  adaptive --no-plots --quiet --mission /work/main/test/data/missions/shape8_a90.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 30.02
  pos_ned:
  - 0.006956505010824199
  - 0.004578864078263457
  - -1.611068502914843e-06
  paused_s: 0.12000000000000056
mission_start_s: 33.020099
window_s:
- 36.020099
- 40.020099
recorded: '2026-12-17'
