# px4_bridge: the stack <-> PX4 over MAVLink 2. Every parameter with its default; see
# docs/px4_bridge.md for what each does. Use: px4_bridge --ros-args --params-file this.yaml
/**:
  ros__parameters:
    # link
    fcu_url: "udpin:127.0.0.1:14540"      # SITL offboard link; bench: "serial:/dev/ttyAMA0:921600"
    link_baud: 0                          # UART baud for the byte budget (> 80 % of it: exit 2); 0 = a serial fcu_url's baud, network links not limited
    system_id: 1                          # ours (same system as the autopilot)
    component_id: 191                     # MAV_COMP_ID_ONBOARD_COMPUTER
    target_system: 1                      # PX4 (MAV_SYS_ID)
    target_component: 1                   # MAV_COMP_ID_AUTOPILOT1
    link_timeout_s: 3.0                   # no vehicle HEARTBEAT (1 Hz) this long = link lost
    imu_stamp: "auto"                     # fcu: FCU clock is the ROS clock (simulation) | arrival (real PX4) | auto: fcu with use_sim_time
    vehicle_file: ""                      # '' = config/vehicles/morphocopter_4_2.yaml
    # setpoints and the offboard sequence
    setpoint_mode: "auto"                 # auto (from AUTOPILOT_VERSION: actuator_control up to 1.13, rates_scheduled from 1.14) | actuator_control | attitude_rates | attitude | rates_scheduled
    watchdog_rate_hz: 50.0                # offboard sequence / setpoint-loss checks; setpoints go out on arrival
    setpoint_max_age_s: 0.1               # older setpoints are never forwarded
    setpoint_timeout_s: 0.5               # in OFFBOARD without setpoints this long -> NAV_LAND (< COM_OF_LOSS_T)
    pre_stream_s: 1.0                     # stream this long before asking for OFFBOARD
    offboard_request_timeout_s: 5.0       # an OFFBOARD request waits this long for the stream
    ack_timeout_s: 0.5                    # resend a command without COMMAND_ACK after this long
    command_retries: 3                    # resends (timeout or TEMPORARILY_REJECTED)
    auto_arm: false                       # simulation only (loopback fcu_url): OFFBOARD + arm once
    invert_yaw_control: false             # actuator_control with PX4's stock quad_x mixer
    rates_kp_roll_pitch: 6.5              # attitude_rates: omega = -kp e_R (PX4's MC_ROLL_P default)
    rates_kp_yaw: 2.8                     # (MC_YAW_P)
    rates_max_roll_pitch_rad_s: 3.839724  # 220 deg/s (MC_ROLLRATE_MAX)
    rates_max_yaw_rad_s: 3.490659         # 200 deg/s (MC_YAWRATE_MAX)
    # rates_scheduled: PX4's MC_ROLLRATE_K / MC_PITCHRATE_K and CA_ROTOR* follow the fold
    geometry_schedule: "auto"             # auto: inflight on PX4 1.16+, else prearm (1.14/1.15 apply CA_ROTOR* only disarmed) | prearm | inflight | off
    schedule_hysteresis_rad: 0.02         # reschedule when alpha moved this much
    schedule_rate_hz: 10.0                # at most this many new schedules per second
    k_factor_max: 4.0                     # gain factors within [1/4, 4]
    param_timeout_s: 0.3                  # resend PARAM_SET / PARAM_REQUEST_READ without PARAM_VALUE
    param_retries: 5
    param_backup_file: ""                 # '' = $ROS_HOME/morpho/px4_params_sys<target_system>.yaml
    # the bridge's pre-arm checks (docs/px4_bridge.md "First flight"); an arm request fails with the reason
    prearm_checks: "auto"                 # auto: require unless fcu_url is loopback (simulator: available) | require | available | none
    prearm_pos_tolerance_m: 0.05          # PX4's LOCAL_POSITION_NED vs the mocap sent to EKF2
    prearm_yaw_tolerance_deg: 5.0         # PX4's yaw (FC frame, body yawed alpha/2) vs the mocap's
    prearm_max_age_s: 1.0                 # telemetry / mocap older than this does not count
    prearm_telemetry_rate_hz: 5.0         # ESTIMATOR_STATUS, LOCAL_POSITION_NED requested for the checks
    # telemetry requested from PX4 (MAV_CMD_SET_MESSAGE_INTERVAL)
    attitude_rate_hz: 250.0               # ATTITUDE_QUATERNION
    imu_rate_hz: 250.0                    # HIGHRES_IMU
    battery_rate_hz: 1.0                  # BATTERY_STATUS
    attitude_max_age_s: 0.1               # older FC attitude is not used
    status_rate_hz: 2.0                   # /morpho/px4/status
    # mocap -> EKF2
    odometry_rate_hz: 50.0                # ODOMETRY (estimator_type VISION); PX4 wants 30-50 Hz
    odometry_frame: "local_ned"           # local_ned (mocap world aligned with north) | local_frd
    odometry_max_age_s: 0.1
    # fold servo
    fold_output: "actuator_set"           # actuator_set: DO_SET_ACTUATOR | servo_pwm: DO_SET_SERVO
    fold_actuator_set: 1                  # servo output function 'Peripheral via Actuator Set 1' (301)
    fold_servo_output: 9                  # the servo's output: DO_SET_SERVO's number, and SERVO_OUTPUT_RAW servoN_raw
    fold_output_port: 0                   # SERVO_OUTPUT_RAW port of that output (0 = PX4's first output driver)
    fold_output_rate_hz: 20.0             # requested SERVO_OUTPUT_RAW / ACTUATOR_OUTPUT_STATUS: PX4's servo output
    fold_output_timeout_s: 0.5            # no output report this long: fold estimate from the command model
    fold_output_mismatch_rad: 0.1         # PX4's output vs the bridge's command (alpha) ...
    fold_output_mismatch_s: 0.5           # ... for this long: status ERROR
    fold_value_at_alpha_min: -1.0         # actuator value with the horn at the alpha = 0 toggle
    fold_value_at_alpha_max: 1.0          # ... at the other end of the linkage's servo range
    fold_pwm_at_alpha_min_us: 1000.0
    fold_pwm_at_alpha_max_us: 2000.0
    fold_rate_limit_rad_s: 0.0            # 0 = the vehicle's fold rate (full fold in full_fold_time_s)
    fold_refresh_s: 1.0                   # resend an unchanged fold command after this long
    fold_initial_alpha_rad: 0.0           # no encoder: the fold angle assumed at start
    fold_rate_hz: 50.0                    # fold commands and /morpho/fold/state
