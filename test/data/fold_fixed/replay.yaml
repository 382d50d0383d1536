# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the fixed-gain attitude law
command: morpho run --out /tmp/morpho_golden_k22ownyx/fold_fixed --speed 1.0 --seed
  0 --controller fixed --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: fixed
mission: mission.yaml
trajectory_start:
  t_s: 11.540000000000001
  pos_ned:
  - 0.005225123193298838
  - 0.005506202218020129
  - -0.00022421497092782084
  paused_s: 0.0
mission_start_s: 14.54
window_s:
- 14.84
- 17.84
recorded: '2026-12-23'
