# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'shape-8 at alpha pi/2: 4 s in the middle of the figure'
command: morpho run --out /tmp/morpho_golden_724syo5x/shape8_a90 --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet --mission /work/main/test/data/missions/shape8_a90.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 13.84
  pos_ned:
  - 0.00478581737487985
  - 0.004050436679404095
  - -0.0003751393320168962
  paused_s: 0.0
mission_start_s: 16.84
window_s:
- 19.84
- 23.84
recorded: '2026-12-23'
