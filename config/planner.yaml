# planner defaults shared by every boat, one node per boat in namespace /boatN. No boat_index here: it is the
# per-boat value (RNG stream default_rng([seed, boat_index]) and tie-breaking), given after this file so it wins:
#   ros2 run asv_sampling planner --ros-args -r __ns:=/boat1 \
#     --params-file $(ros2 pkg prefix asv_sampling)/share/asv_sampling/config/planner.yaml -p boat_index:=1
# (a later --params-file beats an earlier -p, so a shared file holding boat_index would win over -p given first.)
/**/planner:
  ros__parameters:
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
    method: "policy"           # policy (the paper's) | coordinated | lookahead | maxima | maxima_paper | random | shaping
    fleet_starts: ""           # every boat's start "R,C;R,C;..." in boat order: the roster coordinated boats model
    comm_range: -1.0           # the fleet radio's range, fraction of D_max (-1: unset)
    comm_range_m: -1.0         # ... or metres, which win when set (both -1: unlimited)
    decision_budget_ms: 40.0   # wall-clock budget of one lookahead decision (0 = the full rollout count)
    cumulative: false          # broadcasts carry the boat's whole visited set (a fleet on a real radio: docs/DEPLOY.md)
    fleet_id: ""               # the fleet file's identity, written in the journal header (fleet_mission --boat)
    time_scale: 1.0            # mission seconds per wall second of this boat's clock, for the journal header
    wall_clock_offset: 0.0     # rehearsals: seconds added to this computer's UTC clock (journal wall stamps)
