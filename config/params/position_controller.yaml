# position_controller (morpho_control): odometry + trajectory setpoint -> attitude setpoint.
# Gains default to the vehicle file's; set gains.xy.kp etc. here or at run time.
/**:
  ros__parameters:
    vehicle_file: ""               # "" = config/vehicles/morphocopter_4_2.yaml
    rate_hz: 120.0                  # nominal odometry rate (runs on every sample)
    odometry_timeout_s: 0.1
    setpoint_timeout_s: 0.2
