# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the allocation attitude law
command: morpho run --out /tmp/h7/golden_work/fold_allocation --speed 0.5 --seed 0
  --controller allocation --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: allocation
mission: mission.yaml
trajectory_start:
  t_s: 9.500000000055985
  pos_ned:
  - 0.0006329968032534394
  - 0.000536399618008411
  - -4.595465668915286e-05
mission_start_s: 12.5
window_s:
- 12.8
- 15.8
recorded: '2026-12-14'
