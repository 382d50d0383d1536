# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'hover at alpha 0: the whole run (start-up, arming, take-off, 2 s hover,
  landing)'
command: morpho run --out /tmp/gw/work/hover_a0 --speed 1.0 --seed 0 --controller
  adaptive --no-plots --quiet --mission /work/main/test/data/missions/hover_a0.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 34.54
  pos_ned:
  - 0.0073406350537595965
  - 0.005604176088689741
  - -3.7727276425924996e-05
  paused_s: 0.0
mission_start_s: 37.540015
window_s: null
recorded: '2026-12-17'
