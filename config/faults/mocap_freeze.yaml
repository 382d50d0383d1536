# The tracker repeats its last pose (bit-identical, stamps advancing) for 1 s: the estimator
# flags it frozen after freeze_samples (25) identical poses and stops the odometry.
description: "mocap frozen for 1.0 s at t = 5 s"
faults:
  - {kind: mocap_freeze, start_s: 5.0, duration_s: 1.0}
