# The fuzz flight (docs/failure-modes.md, test/test_fuzz_flight.py): absurd values on each input in turn,
# 1.5 s each at 20 Hz from 2 s after the trajectory starts (use --fault-clock mission).
description: "fuzz flight: absurd values on each input in turn"
faults:
  - absurd_input@2:1.5,input=px4_imu,rate_hz=20
  - absurd_input@3.5:1.5,input=px4_attitude,rate_hz=20
  - absurd_input@5:1.5,input=px4_battery,rate_hz=20
  - absurd_input@6.5:1.5,input=px4_param,rate_hz=20
  - absurd_input@8:1.5,input=mocap,rate_hz=20
  - absurd_input@9.5:1.5,input=odometry,rate_hz=20
  - absurd_input@11:1.5,input=imu,rate_hz=20
  - absurd_input@12.5:1.5,input=fold_state,rate_hz=20
  - absurd_input@14:1.5,input=trajectory_setpoint,rate_hz=20
  - absurd_input@15.5:1.5,input=attitude_setpoint,rate_hz=20
