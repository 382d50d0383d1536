# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'hover at alpha 0: the whole run (start-up, arming, take-off, 2 s hover,
  landing)'
command: morpho run --out /tmp/morpho_golden_k22ownyx/hover_a0 --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet --mission /work/main/test/data/missions/hover_a0.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 15.06
  pos_ned:
  - 0.007825567160880136
  - 0.005694966886664983
  - -0.000543488301189093
  paused_s: 0.0
mission_start_s: 18.06
window_s: null
recorded: '2026-12-23'
