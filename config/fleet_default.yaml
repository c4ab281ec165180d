# Built-in fleet_mission default: 3 boats on the demo bay, 20 % communication range, ~1 minute of wall time.
# Timing: demo_bay is 40x40 cells of 5 m; boats at 2 m/s need ~2.5 s per cell (plus turns), so 80 samples take
# ~250 s of mission time, i.e. ~25 s of wall time at time_scale 10, plus ~10-20 s of process start-up.
# Every key is optional (see asv_sampling/fleet/loading.py); command-line options override them.
# With your own field (--scoremap FILE) every default here fits it: boats start on the navigable cells nearest
# its corners, comm_range is a fraction of its diagonal, geo_origin and truth stay off. The dock is the demo
# bay's ramp, used only by start: dock (pass --dock R,C for yours); fleet_mission warns when your field's cell
# size makes 'horizon' samples longer than time_limit.
field: fields/demo_bay.npz        # relative: this file's folder first, then config/
field_options: {}
geo_origin: null                  # [lat, lon] override of the field's geodetic origin
n_boats: 3
horizon: 80
seed: 0
gamma: 0.99
start: corners                    # same | random | corners (fits any field) | dock | "R,C;R,C"
dock: [20, 35]                    # the demo bay's ramp, for start: dock: [row, col] or {lat: L, lon: L}
theta: null                       # null: config/theta_default.yaml
autopilot: sim                    # sim | mavlink-sim | mavlink
signing: on                       # mavlink boats: signed links, keys from <fleet>.keys (fleet_keys); off: warned
time_limit: 300                   # wall seconds after the clock starts
comms:
  comm_range: 0.2                 # fraction of D_max (null with comm_range_m null: unlimited)
  comm_range_m: null              # metres, instead of comm_range
  comm_period: 10                 # broadcast every 10 samples
  loss_probability: 0.0
  latency: 0.0                    # seconds of mission time
  bandwidth: 0.0                  # bytes/s per sender, 0 = unlimited
  queue_limit: 50
  silence_timeout: 30.0           # mission seconds without a pose: the boat is forgotten / failed
  seed: null                      # loss-model seed (null: the mission seed)
sim:
  time_scale: 10.0                # simulated seconds per wall second (/clock from sim_clock)
  max_speed: 2.0                  # m/s
  max_turn_rate: 1.0              # rad/s
  pose_rate: 2.0                  # pose messages per simulated second
  clock_rate: 50.0                # /clock messages per wall second
  arrival_radius: 1.0             # metres (planner)
  fail_at: {}                     # {boat1: 60.0} stops boat1 at 60 s of mission time
mavlink:
  base_port: 5760                 # mavlink-sim boat i listens on base_port + port_step * i
  port_step: 10
planner: {}                       # extra planner parameters, e.g. {method: policy, time_budget: 600.0};
                                  # method: coordinated (fleet default) | policy (the paper's) | lookahead | ...
                                  # adaptive: true (+ adaptive_* of config/planner.yaml; or --adaptive): plan on
                                  # the prior corrected by the measurements (policy|coordinated|lookahead|maxima)
truth:                            # rehearsal: a sensor_sim per boat measures this field on /<boat>/sensor
  field: null                     # null: off | a scoremap file | prior | shifted:DX,DY | perturbed:S | gauss_a ...
  noise_std: 0.0                  # Gaussian measurement noise (truth units), keyed on (seed, boat, cell)
  seed: null                      # null: the mission seed
boats:
  - {name: boat0}
  - {name: boat1}
  - {name: boat2}
