# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'shape-8 at alpha pi/2: 4 s in the middle of the figure'
command: morpho run --out /tmp/morpho_golden_uksp3qaw/shape8_a90 --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet --mission /work/main/test/data/missions/shape8_a90.yaml
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 11.98
  pos_ned:
  - 0.0060902529045331055
  - 0.0057116582332613205
  - 4.1424923395001035e-05
  paused_s: 0.0
mission_start_s: 14.980229
window_s:
- 17.980229
- 21.980229
recorded: '2026-12-23'
