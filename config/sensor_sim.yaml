# sensor_sim defaults, one node per boat in namespace /boatN: simulated measurements of a truth field
# (ros2 run asv_sampling sensor_sim --ros-args -r __ns:=/boat0 -p boat_index:=0 -p truth:=shifted:10,0 --params-file this.yaml).
/**/sensor_sim:
  ros__parameters:
    boat_index: 0         # noise stream of this boat
    seed: 0               # noise and generated-truth seed
    truth: prior          # scoremap file, prior, shifted:DX,DY, perturbed:S or a paper distribution
    noise_std: 0.0        # Gaussian measurement noise, truth units
