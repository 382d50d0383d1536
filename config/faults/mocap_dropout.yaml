# A 1 s mocap dropout (longer than the estimator's stale_s = 0.25 s): the estimator stops the
# odometry, the position controller stops, the attitude controller flies its damped descent,
# and the stack recovers when the mocap returns. docs/failure-modes.md.
#   morpho sim hover --alpha 0 --duration 10 --fault-file config/faults/mocap_dropout.yaml
#   morpho run --mission config/missions/hover.yaml --fault-file config/faults/mocap_dropout.yaml
description: "mocap dropout of 1.0 s at t = 5 s"
faults:
  - {kind: mocap_dropout, start_s: 5.0, duration_s: 1.0}
