# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the fixed-gain attitude law
command: morpho run --out /tmp/morpho_golden_pcr7xfkp/fold_fixed --speed 1.0 --seed
  0 --controller fixed --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: fixed
mission: mission.yaml
trajectory_start:
  t_s: 15.12
  pos_ned:
  - 0.002597020755744326
  - 0.002090164540812177
  - 0.0005511126190610173
  paused_s: 0.0
mission_start_s: 18.12167
window_s:
- 18.42167
- 21.42167
recorded: '2026-12-23'
