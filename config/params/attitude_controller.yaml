# attitude_controller (morpho_control): attitude setpoint + IMU + fold -> wrench setpoint.
/**:
  ros__parameters:
    vehicle_file: ""
    controller: adaptive           # adaptive | fixed | allocation
    rate_hz: 250.0
    setpoint_timeout_s: 0.1
    imu_timeout_s: 0.05
    failsafe_thrust_fraction: 0.9
