# sensor_sim defaults shared by every boat, one node per boat in namespace /boatN: simulated measurements of a truth
# field. No boat_index here: it is the per-boat value, given after this file so it wins:
#   ros2 run asv_sampling sensor_sim --ros-args -r __ns:=/boat1 --params-file this.yaml -p boat_index:=1 -p truth:=shifted:10,0
/**/sensor_sim:
  ros__parameters:
    seed: 0               # noise and generated-truth seed
    truth: prior          # scoremap file, prior, shifted:DX,DY, perturbed:S or a paper distribution
    noise_std: 0.0        # Gaussian measurement noise, truth units
