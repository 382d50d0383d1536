# state_estimator (morpho_control): /mocap/pose -> /morpho/odometry
/**:
  ros__parameters:
    mocap_topic: /mocap/pose       # vrpn_mocap: /vrpn_mocap/<tracker>/pose; mocap4r2: /rigid_bodies
    mocap_message: pose_stamped    # pose_stamped | mocap4r2_rigid_bodies
    mocap_rigid_body: "1"          # mocap4r2: the rigid_body_name to follow
    mocap_convention: enu          # enu (z up, FLU body) | ned | yup (OptiTrack Motive's default)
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
    publish_tf: true               # map -> base_link on /tf where tf2_msgs is installed
    mocap_upper_arm_topic: ""      # a second rigid body on the upper arm: /morpho/fold/measured ('' = off)
    mocap_upper_arm_rigid_body: "2"  # its name with mocap_message mocap4r2_rigid_bodies
