# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold 0 -> pi/2, folded hover and the start of the unfold (adaptive
  law)
command: morpho run --out /tmp/morpho_golden_724syo5x/fold_adaptive --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 13.04
  pos_ned:
  - 0.0008385678462795374
  - 0.0009109268646085027
  - -0.0005804490846315544
  paused_s: 0.0
mission_start_s: 16.04
window_s:
- 16.34
- 20.34
recorded: '2026-12-23'
