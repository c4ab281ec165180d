# Defaults of the mavlink_bridge node (one per boat, namespace /boatN); boat_index is per boat: pass it with -p.
/**:
  ros__parameters:
    connection: "tcp:127.0.0.1:5760"   # SITL instance I: tcp:127.0.0.1:<5760+10*I>; radio: "/dev/ttyUSB0,57600"
    source_system: 255                 # our sysid as a GCS: must equal the vehicle's SYSID_MYGCS
    source_component: 190              # MAV_COMP_ID_MISSIONPLANNER
    target_system: 0                   # 0: the first autopilot heard
    target_component: 1
    geo_origin: ""                     # "lat, lon" of map x=y=0; "" = from /scoremap
    arrival_radius: 3.0                # m, reported in vehicle_state (keep >= the vehicle's WP_RADIUS)
    fence_margin: 0.0                  # m the grid bounds are shrunk by (keep < resolution / 2)
    auto_arm: true                     # wait ready -> GUIDED -> arm once per link session
    connect_timeout: 60.0              # s
    ready_timeout: 120.0               # s (SITL needs ~40 s of autopilot time after boot)
    boot_timeout: 60.0                 # s the geofence upload (upload_fence) waits for a vehicle still initialising
    command_timeout: 5.0               # s per mode/arm attempt
    command_retries: 5
    link_timeout: 3.0                  # s without a vehicle heartbeat = link lost
    heartbeat_rate: 1.0                # GCS heartbeats per autopilot second
    telemetry_rate: 5.0                # GLOBAL_POSITION_INT per autopilot second
    progress_timeout: 30.0             # autopilot s without progress to the target: re-issue once, then "stuck"
    end_action: loiter                 # when planner/status is done/failed: loiter (GUIDED at the last target) | rtl | hold
    signing_key_file: ""               # MAVLink 2 signing key ('' = none)
    require_signing: true              # never arm over an unsigned link; false = the fleet file's signing: off (warned)
    hold_on_exit: true                 # HOLD when the node stops before the mission is over
