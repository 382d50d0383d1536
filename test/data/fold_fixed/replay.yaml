# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the fixed-gain attitude law
command: morpho run --out /tmp/gw/work/fold_fixed --speed 1.0 --seed 0 --controller
  fixed --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: fixed
mission: mission.yaml
trajectory_start:
  t_s: 33.94
  pos_ned:
  - 0.007026887229934449
  - 0.007876629089852804
  - -1.7787255269357475e-05
  paused_s: 0.0
mission_start_s: 36.940114
window_s:
- 37.240114
- 40.240114
recorded: '2026-12-17'
