# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold 0 -> pi/2, folded hover and the start of the unfold (adaptive
  law)
command: morpho run --out /tmp/morpho_golden_k22ownyx/fold_adaptive --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 15.540000000000001
  pos_ned:
  - 0.005751594127655041
  - 0.005089730394486995
  - -0.0002170208327206299
  paused_s: 0.0
mission_start_s: 18.54
window_s:
- 18.84
- 22.84
recorded: '2026-12-23'
