# Defaults of the comms_emulator node (ros2 run asv_sampling comms_emulator --ros-args --params-file THIS).
/**:
  ros__parameters:
    roster: [boat0, boat1, boat2]
    comm_range: 0.2          # fraction of D_max (from /scoremap), used when comm_range_m is -1
    comm_range_m: -1.0       # metres; -1 = use comm_range
    loss_probability: 0.0
    seed: 0
    latency: 0.0             # s (node clock: simulated under use_sim_time)
    bandwidth: 0.0           # bytes/s per sender, 0 = unlimited; excess waits, oldest dropped past queue_limit
    queue_limit: 50
    silence_timeout: 30.0    # s without pose/visits -> forgotten
    marker_rate: 1.0         # /fleet/markers per wall second, 0 = off
    stats_period: 1.0        # min wall seconds between /comms/stats
    trail_length: 500
