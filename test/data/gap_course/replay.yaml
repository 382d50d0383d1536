# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: 'the planned gap course (morpho run''s default): the fold into and through
  the first gap'
command: morpho run --out /tmp/h7/golden_work/gap_course --speed 0.5 --seed 0 --controller
  adaptive --no-plots --quiet
controller: adaptive
mission: mission.yaml
trajectory_start:
  t_s: 8.000000194148027
  pos_ned:
  - 0.0001667507535145625
  - 9.892747996482381e-05
  - 0.0001643637323759194
mission_start_s: 11.600493
window_s:
- 15.600493
- 19.600493
recorded: '2026-12-14'
