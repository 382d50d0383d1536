# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold 0 -> pi/2, folded hover and the start of the unfold (adaptive
  law)
command: morpho run --out /tmp/h7/golden_work/fold_adaptive --speed 0.5 --seed 0 --controller
  adaptive --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 6.000000000000424
  pos_ned:
  - 0.0020986992244462098
  - 0.0015223906243521232
  - -0.0007041220816644282
mission_start_s: 9.0
window_s:
- 9.3
- 13.3
recorded: '2026-12-14'
