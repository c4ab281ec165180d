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
                               # | gp_ucb (no prior: GP-UCB targets of the measurements alone, the usual IPP baseline)
    fleet_starts: ""           # every boat's start "R,C;R,C;..." in boat order: the roster coordinated boats model
    comm_range: -1.0           # the fleet radio's range, fraction of D_max (-1: unset)
    comm_range_m: -1.0         # ... or metres, which win when set (both -1: unlimited)
    decision_budget_ms: 40.0   # wall-clock budget of one lookahead decision (0 = the full rollout count)
    cumulative: false          # broadcasts carry the boat's whole visited set (a fleet on a real radio: docs/DEPLOY.md)
    fleet_id: ""               # the fleet file's identity, written in the journal header (fleet_mission --boat)
    time_scale: 1.0            # mission seconds per wall second of this boat's clock, for the journal header
    wall_clock_offset: 0.0     # rehearsals: seconds added to this computer's UTC clock (journal wall stamps)
    # adaptive boats plan on the posterior: the prior corrected by the measurements on 'sensor' (their own and
    # those their teammates broadcast); methods policy | coordinated | lookahead | maxima (core/adaptive.py).
    # Every boat of a fleet needs the same values here. A sample waits for its own reading (sensor_timeout), a
    # team model's boat for its teammates' messages at each broadcast instant (adaptive_sync_wait):
    # core/adaptive_boat.py, docs/ARCHITECTURE.md
    adaptive: false
    adaptive_beta: 0.0         # weight of the posterior's std (optimism in unexplored water); 0 = the mean
    adaptive_sync: "auto"      # auto | instant | sample: when measurements enter the posterior
    adaptive_every: 1          # own samples between syncs of a boat that syncs per sample
    adaptive_tol: 0.001        # belief refresh tolerance, fraction of the prior's peak
    adaptive_value_step: 0.0   # quantum of shared values, a power of two (field units); 0 = 1/1024 of the peak
    adaptive_register: "full"  # full (shift, gain, offset) | affine | offset | none: re-registration of the prior
    adaptive_max_shift_m: -1.0 # largest shift tried, metres; -1 = a third of the map's shorter side
    adaptive_first_fit: 12     # measurements before the first hyperparameter fit
    adaptive_growth: 1.4       # the next refit at this many times the data of the last
    adaptive_sync_wait: 30.0   # longest wait at a broadcast instant for the teammates' messages, s of ROS time
    gp_ucb_beta: 2.0           # gp_ucb only: weight of the GP's std
    gp_ucb_gamma: 0.9          # gp_ucb only: per-step discount of a target's distance
