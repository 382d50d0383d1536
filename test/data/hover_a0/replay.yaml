# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'hover at alpha 0: the whole run (start-up, arming, take-off, 2 s hover,
  landing)'
command: morpho run --out /tmp/h7/golden_work/hover_a0 --speed 0.5 --seed 0 --controller
  adaptive --no-plots --quiet --mission /work/main/test/data/missions/hover_a0.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 8.999999999969951
  pos_ned:
  - 0.003254346092830099
  - 0.00014476053308270118
  - -0.0015849850051778238
mission_start_s: 12.0
window_s: null
recorded: '2026-12-14'
