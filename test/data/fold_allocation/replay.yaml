# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the allocation attitude law
command: morpho run --out /tmp/morpho_golden_724syo5x/fold_allocation --speed 1.0
  --seed 0 --controller allocation --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: allocation
mission: mission.yaml
trajectory_start:
  t_s: 11.52
  pos_ned:
  - 0.003021117365531323
  - 0.0034644111153019934
  - 7.447958377115052e-05
  paused_s: 0.0
mission_start_s: 14.520255
window_s:
- 14.820255
- 17.820255
recorded: '2026-12-23'
