# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the allocation attitude law
command: morpho run --out /tmp/gw/work/fold_allocation --speed 1.0 --seed 0 --controller
  allocation --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: allocation
mission: mission.yaml
trajectory_start:
  t_s: 29.12
  pos_ned:
  - 0.0052819448305411335
  - 0.004265626037699554
  - 0.00020562450128796888
  paused_s: 0.0
mission_start_s: 32.120686
window_s:
- 32.420686
- 35.420686
recorded: '2026-12-17'
