# trajectory_generator (morpho_trajectory): mission or planned world -> setpoints.
/**:
  ros__parameters:
    vehicle_file: ""
    mission_file: ""               # set exactly one of mission_file and world_file
    world_file: ""
    margin_m: 0.03
    alpha_rad: -1.0                # -1 = the mission's own fold angle
    rate_hz: 50.0                  # setpoint rate (the position loop holds them to second order)
    auto_start: true               # start once PX4 reports armed + OFFBOARD
    takeoff_speed_mps: 0.5
    takeoff_min_time_s: 3.0
    max_clock_step_s: 0.1          # a longer clock advance between ticks (a stall) pauses the trajectory: flown late, never skipped
