# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the allocation attitude law
command: morpho run --out /tmp/morpho_golden_ui1yzmzj/fold_allocation --speed 1.0
  --seed 0 --controller allocation --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: allocation
mission: mission.yaml
trajectory_start:
  t_s: 15.48
  pos_ned:
  - 0.004362369654471865
  - 0.003553242893187876
  - 0.00011294086407056056
  paused_s: 0.0
mission_start_s: 18.480386
window_s:
- 18.780386
- 21.780386
recorded: '2026-12-23'
