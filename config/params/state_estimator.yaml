# state_estimator (morpho_control): /mocap/pose -> /morpho/odometry
/**:
  ros__parameters:
    mocap_topic: /mocap/pose
    mocap_convention: enu          # enu (z up, FLU body) | ned | yup
    marker_on_lower_arm: true      # rigid body defined on the lower arm (yawed +alpha/2)
    pos_noise_m: 0.002
    accel_noise_mps2: 4.0
    gate_sigma: 6.0
    jump_m: 0.15
    reinit_after: 10
    freeze_samples: 25
    predict_s: 0.02
    stale_s: 0.25
    watchdog_rate_hz: 50.0         # dropout prediction and staleness checks
