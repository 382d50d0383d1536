# The mocap never comes back: the attitude controller's damped descent (0.5 m/s from the
# IMU) lands the vehicle; PX4's land detector disarms it.
description: "mocap lost for good at t = 5 s"
faults:
  - {kind: mocap_dropout, start_s: 5.0}
