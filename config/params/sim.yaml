# sim: the simulated PX4 (UDP like PX4 SITL's offboard link), the mocap and /clock.
# Every parameter with its default; see docs/px4_bridge.md. Use: sim --ros-args --params-file this.yaml
/**:
  ros__parameters:
    vehicle_file: ""                      # '' = config/vehicles/morphocopter_4_2.yaml
    host: "127.0.0.1"
    listen_port: 14580                    # PX4 SITL listens here ...
    remote_port: 14540                    # ... and sends here (px4_bridge fcu_url udpin:127.0.0.1:14540)
    link: "udp"                           # udp | serial:BAUD[:MAV_x_RATE]: a UART model on simulated time
                                          # (docs/serial-link.md), e.g. serial:921600
    speed: 1.0                            # upper bound: simulated s per wall s (other nodes: use_sim_time true)
    lockstep: true                        # step only once the stack answered the previous sample
    lockstep_timeout_s: 1.0               # longest wall-clock wait for an answer (counted)
    clock_rate_hz: 50.0                   # /clock (the nodes' watchdog timers)
    clock: "sim"                          # sim: /clock + lockstep | wall: real time, system-clock stamps (bench)
    max_lag_s: 0.1                        # beyond this, simulated time slows instead of catching up
    stats_file: ""                        # JSON figures at exit (morpho run: <run>/sim_stats.json)
    seed: 0
    system_id: 1
    component_id: 1
    px4_version: "1.13"                   # 1.13: legacy mixer, actuator-control offboard + DO_SET_SERVO;
                                          # 1.14 / 1.15: PX4's rate controller + control allocator, neither
    strict_px4: false                     # the strict simulated PX4 (docs/strict-px4.md; px4_version 1.14-1.16)
    ca_apply_armed: false                 # 1.14/1.15: CA_* changes while armed apply at once (modified PX4)
    px4_params_file: ""                   # 1.14/1.15: '' = config/px4/morphocopter_4_2.params
    px4_params: ""                        # PX4 parameters after that file: "NAME=VALUE; ..." ('' = none)
    com_of_loss_t_s: 1.0                  # COM_OF_LOSS_T
    offboard_loss_action: "land"          # land | hold
    disarm_land_s: 2.0                    # COM_DISARM_LAND
    disarm_preflight_s: 10.0              # COM_DISARM_PRFLT
    land_speed_mps: 0.7                   # MPC_LAND_SPEED
    attitude_rate_hz: 250.0               # default ATTITUDE_QUATERNION rate
    imu_rate_hz: 250.0                    # default HIGHRES_IMU rate
    battery_rate_hz: 1.0
    sensor_noise: true
    fold_actuator_set: 1                  # must match px4_bridge's fold_* calibration
    fold_servo_output: 9
    fold_value_at_alpha_min: -1.0
    fold_value_at_alpha_max: 1.0
    fold_pwm_at_alpha_min_us: 1000.0
    fold_pwm_at_alpha_max_us: 2000.0
    servo_output_telemetry: true          # SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS streams (false: old PX4)
    initial_pos_ned: [0.0, 0.0, 0.0]      # on the ground
    initial_yaw_rad: 0.0
    initial_alpha_rad: 0.0
    mocap_topic: "/mocap/pose"
    mocap_convention: "enu"               # enu (z up, FLU body) | ned | yup
    mocap_frame_id: "mocap"
    mocap_upper_arm_topic: ""             # a second body on the upper arm (the fold measured); '' = none
    mocap_rate_hz: 120.0
    mocap_pos_noise_m: 0.0005
    mocap_att_noise_rad: 0.0017453        # 0.1 deg
    mocap_latency_s: 0.01
    mocap_dropout_prob: 0.005
    mocap_dropout_mean_s: 0.05
    # fault injection (morpho_sim.faults; docs/failure-modes.md). morpho run --fault/--fault-file
    # writes <run>/faults.yaml and sets fault_file; fault times count from fault_clock.
    fault_file: ""                        # '' = no fault file
    faults: ""                            # specs separated by ';', e.g. "mocap_dropout@5:1.5"
    fault_clock: "armed"                  # armed: seconds since the first arming | mission: since the
                                          # trajectory generator's start (/morpho/trajectory/status) | sim: simulated time
