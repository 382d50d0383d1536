# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'hover at alpha 0: the whole run (start-up, arming, take-off, 2 s hover,
  landing)'
command: morpho run --out /tmp/morpho_golden_724syo5x/hover_a0 --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet --mission /work/main/test/data/missions/hover_a0.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 12.48
  pos_ned:
  - 0.002457976991089042
  - 0.0018684957564282145
  - 9.090763340033187e-05
  paused_s: 0.0
mission_start_s: 15.480287
window_s: null
recorded: '2026-12-23'
