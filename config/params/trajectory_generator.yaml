# trajectory_generator (morpho_trajectory): mission or planned world -> setpoints.
/**:
  ros__parameters:
    vehicle_file: ""
    mission_file: ""               # set exactly one of mission_file and world_file
    world_file: ""
    margin_m: 0.06
    alpha_rad: -1.0                # -1 = the mission's own fold angle
    rate_hz: 50.0                  # setpoint rate (the position loop holds them to second order)
    auto_start: true               # start once PX4 reports armed + OFFBOARD
    setpoint_consumer: position_controller   # the start waits until it subscribes ('' = do not)
    takeoff_speed_mps: 0.5
    takeoff_min_time_s: 3.0
    max_clock_step_s: 0.1          # a longer clock advance between ticks (a stall) pauses the trajectory: flown late, never skipped
    # mission-level failsafe (morpho_trajectory/supervisor.py)
    odometry_timeout_s: 0.3        # odometry older than this freezes the mission
    max_outage_s: 3.0              # odometry back after a longer outage: land, not return
    return_speed_mps: 0.3          # peak speed of the return to the frozen point
    resume_s: 1.5                  # the mission's clock ramps back to full rate over this long
    land_speed_mps: 0.5            # a mission-level landing descends at this speed
    fold_fault_threshold_rad: 0.2  # observed fold this far from the command ...
    fold_fault_time_s: 0.5         # ... for this long: no further folding, hold, land
    fold_hold_s: 2.0
