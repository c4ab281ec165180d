# scoremap_publisher defaults (ros2 run asv_sampling scoremap_publisher --ros-args --params-file this.yaml).
# Publishes /scoremap (std_msgs/Float64MultiArray, exact float64, latched) and /scoremap/occupancy (RViz).
scoremap_publisher:
  ros__parameters:
    scoremap_file: ""          # .npy/.npz/image/nav2 yaml/bathymetry; "" = config/fields/demo_bay.npz
    expression: ""             # band expression for images, e.g. "g - r"; "" = the loader's default
    loader_options: ""         # YAML mapping for load_scoremap, e.g. "{normalize: true, alpha_navigable: true}"
    resolution: 0.0            # metres per cell overriding the file's; 0 = keep the file's
    origin: ""                 # "x, y" of cell (0,0)'s outer corner in map (ENU m); "" = keep the file's
    geo_origin: ""             # "lat, lon" (degrees) of map x=y=0; "" = keep the file's
    frame_id: "map"
    poll_period: 1.0           # seconds between checks of the file's modification time
