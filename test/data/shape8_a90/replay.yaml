# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'shape-8 at alpha pi/2: 4 s in the middle of the figure'
command: morpho run --out /tmp/h7/golden_work/shape8_a90 --speed 0.5 --seed 0 --controller
  adaptive --no-plots --quiet --mission /work/main/test/data/missions/shape8_a90.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 8.496000001091987
  pos_ned:
  - 0.004482578218129413
  - 0.0037384154225507137
  - -0.0004076573012468761
mission_start_s: 11.496
window_s:
- 14.496
- 18.496
recorded: '2026-12-14'
