# visualizer (morpho_bringup): the folding vehicle, the world, the planned path and the flown
# trail as visualization_msgs/MarkerArray in the fixed frame `map` (ENU), for RViz2 and Foxglove.
# world_file / mission_file: the files the trajectory generator flies (`morpho run` sets them).
/**:
  ros__parameters:
    vehicle_file: ""               # '' = the shipped MorphoCopter 4-2
    world_file: ""                 # walls and bounds on /morpho/viz/world
    mission_file: ""               # its trajectory on /morpho/viz/path ('' with a world: the plan of it)
    margin_m: 0.06                 # planner margin when the path is planned from world_file
    rate_hz: 10.0                  # /morpho/viz/vehicle, from the newest odometry and fold state
    trail_rate_hz: 1.0             # /morpho/viz/trail
    trail_step_m: 0.02             # a trail point every 2 cm flown
    trail_max_points: 5000
    path_footprint_spacing_m: 0.4  # footprint outlines along the planned path (0 = none)
    show_setpoint: true            # mark /morpho/trajectory/setpoint
    odometry_stale_s: 1.0          # older odometry: status WARN (the picture is frozen) [s]
