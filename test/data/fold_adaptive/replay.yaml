# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold 0 -> pi/2, folded hover and the start of the unfold (adaptive
  law)
command: morpho run --out /tmp/gw/work/fold_adaptive --speed 1.0 --seed 0 --controller
  adaptive --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 27.98
  pos_ned:
  - 0.007765538665472729
  - 0.005292980329393179
  - -0.0007713080460384883
  paused_s: 0.0
mission_start_s: 30.98
window_s:
- 31.28
- 35.28
recorded: '2026-12-17'
