# Written by tools/make_golden_bags.py: how the nodes were configured when
# this bag was recorded (read by morpho bag replay).
description: in-flight fold with the fixed-gain attitude law
command: morpho run --out /tmp/h7/golden_work/fold_fixed --speed 0.5 --seed 0 --controller
  fixed --no-plots --quiet --mission /work/main/test/data/missions/fold_unfold.yaml
controller: fixed
mission: mission.yaml
trajectory_start:
  t_s: 7.99999980585196
  pos_ned:
  - 0.00025981182663675697
  - -7.0658694575089745e-06
  - 0.00012363888112854125
mission_start_s: 11.000371
window_s:
- 11.300371
- 14.300371
recorded: '2026-12-14'
