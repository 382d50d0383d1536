# attitude_controller (morpho_control): attitude setpoint + IMU + fold -> wrench setpoint.
/**:
  ros__parameters:
    vehicle_file: ""
    controller: adaptive           # adaptive | fixed | allocation
    rate_hz: 250.0                 # nominal IMU rate (runs on every sample)
    setpoint_timeout_s: 0.1
    imu_timeout_s: 0.05
    failsafe_thrust_fraction: 0.9
    failsafe_descent_mps: 0.5      # safe output: descent speed held from the IMU
    failsafe_idle_after_s: 10.0    # safe output: idle thrust after this long (on the ground)
