# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'the planned gap course (morpho run''s default): the fold into and through
  the first gap'
command: morpho run --out /tmp/morpho_golden_pcr7xfkp/gap_course --speed 1.0 --seed
  0 --controller adaptive --no-plots --quiet
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 11.24
  pos_ned:
  - 9.731908564829036e-05
  - -0.00032598122110457305
  - -8.280440131514305e-05
  paused_s: 0.0
mission_start_s: 14.839752
window_s:
- 18.839752
- 22.839752
recorded: '2026-12-23'
