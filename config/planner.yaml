# planner defaults, one node per boat in namespace /boatN
# (ros2 run asv_sampling planner --ros-args -r __ns:=/boat0 -p boat_index:=0 --params-file this.yaml).
/**/planner:
  ros__parameters:
    boat_index: 0              # RNG stream default_rng([seed, boat_index]) and tie-breaking; set per boat
    theta_file: ""             # θ YAML; "" = config/theta_default.yaml
    horizon: 100               # samples after the start cell
    comm_period: 10            # broadcast own visits every k samples (0 = never)
    arrival_radius: 1.0        # metres from the target cell centre that count as arrived
    time_budget: 0.0           # seconds of mission (ROS) time; 0 = none
    journal_path: ""           # crash-safe journal; "" = none (a killed planner cannot resume)
    seed: 0
    greedy: false
    gamma: 0.99
    initial_heading: 0         # heading3 action set only
    n_boats: 0                 # visits from boat indices >= n_boats are ignored; 0 = accept any
    sensor_timeout: 5.0        # a sample records the first 'sensor' reading within this many seconds after it
