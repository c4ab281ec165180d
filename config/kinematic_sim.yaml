# Defaults of the kinematic_sim node (one per boat, namespace /boatN).
/**:
  ros__parameters:
    start_x: 2.5             # map metres (used when start_row/start_col are -1)
    start_y: 2.5
    start_row: -1            # >= 0: start at this /scoremap cell's centre
    start_col: -1
    initial_heading: 0.0     # rad, counter-clockwise from east
    max_speed: 2.0           # m/s
    max_turn_rate: 1.0       # rad/s
    rate: 2.0                # pose messages per second of the node clock
    time_scale: 1.0          # speed-up without /clock (ignored under use_sim_time)
    fail_at: 0.0             # mission s at which the boat stops and goes silent; 0 = never
    arrival_tolerance: 0.01  # m
