# What the code imports -> the rosdep key package.xml declares for it, and its PyPI pin in requirements.txt.
# Read by test/test_dependencies.py (no network).
#
# Every rosdep key below was checked by hand against ros/rosdistro at commit
# 8468e88ccd523427f9131e39d2af0938f1c298b2 (2026-08-22): python3-* keys in rosdep/python.yaml (none of them is in
# rosdep/base.yaml), ROS package names in jazzy/distribution.yaml. rosdistro has no python3-pymavlink (its key is
# python3-pymavlink-pip), no python3-rosbags (python3-rosbags-pip) and no key for affine.
# pypi: null = no PyPI wheel: the ROS launch packages (launch, launch_ros, ros2launch) come with a ROS install;
# the venv's wheels lack them, which is why launch/fleet.launch.py is tested as data (fleet/launch_plan.py).

imports:  # top-level import name -> {rosdep, pypi}
  rclpy: {rosdep: rclpy, pypi: ros-rclpy}
  std_msgs: {rosdep: std_msgs, pypi: ros-std-msgs}
  geometry_msgs: {rosdep: geometry_msgs, pypi: ros-geometry-msgs}
  nav_msgs: {rosdep: nav_msgs, pypi: ros-nav-msgs}
  sensor_msgs: {rosdep: sensor_msgs, pypi: ros-sensor-msgs}
  visualization_msgs: {rosdep: visualization_msgs, pypi: ros-visualization-msgs}
  std_srvs: {rosdep: std_srvs, pypi: ros-std-srvs}
  diagnostic_msgs: {rosdep: diagnostic_msgs, pypi: ros-diagnostic-msgs}
  rosgraph_msgs: {rosdep: rosgraph_msgs, pypi: ros-rosgraph-msgs}
  builtin_interfaces: {rosdep: builtin_interfaces, pypi: ros-builtin-interfaces}
  rcl_interfaces: {rosdep: rcl_interfaces, pypi: ros-rcl-interfaces}
  lifecycle_msgs: {rosdep: lifecycle_msgs, pypi: ros-lifecycle-msgs}
  ament_index_python: {rosdep: ament_index_python, pypi: ros-ament-index-python}
  launch: {rosdep: launch, pypi: null}
  launch_ros: {rosdep: launch_ros, pypi: null}
  numpy: {rosdep: python3-numpy, pypi: numpy}
  scipy: {rosdep: python3-scipy, pypi: scipy}
  numba: {rosdep: python3-numba, pypi: numba}
  yaml: {rosdep: python3-yaml, pypi: PyYAML}
  cv2: {rosdep: python3-opencv, pypi: opencv-python-headless}
  matplotlib: {rosdep: python3-matplotlib, pypi: matplotlib}
  mpl_toolkits: {rosdep: python3-matplotlib, pypi: matplotlib}  # ships inside matplotlib
  tqdm: {rosdep: python3-tqdm, pypi: tqdm}
  rasterio: {rosdep: python3-rasterio, pypi: rasterio}
  affine: {rosdep: python3-rasterio, pypi: affine}  # no key of its own: rasterio's dependency (apt and pip)
  shapely: {rosdep: python3-shapely, pypi: shapely}
  pyproj: {rosdep: python3-pyproj, pypi: pyproj}
  pymavlink: {rosdep: python3-pymavlink-pip, pypi: pymavlink}
  rosbags: {rosdep: python3-rosbags-pip, pypi: rosbags}
  cryptography: {rosdep: python3-cryptography, pypi: cryptography}  # core/auth: Ed25519 shore commands
  # core/posterior: BLAS held to one thread. rosdistro has no key of its own for it; Debian's and Ubuntu's
  # python3-sklearn depends on python3-threadpoolctl (checked: apt-cache show python3-sklearn, Debian 12)
  threadpoolctl: {rosdep: python3-sklearn, pypi: threadpoolctl}

not_imported:  # declared for what runs without an import by this name
  ros2launch: {rosdep: ros2launch, pypi: null, why: "`ros2 launch asv_sampling fleet.launch.py`"}

test:  # test_depend: what the tests import or load as plugins
  pytest: {rosdep: python3-pytest, pypi: pytest}
  pytest_timeout: {rosdep: python3-pytest-timeout, pypi: pytest-timeout}  # every test's @pytest.mark.timeout
  hypothesis: {rosdep: python3-hypothesis, pypi: hypothesis}  # test/test_fuzz*.py

optional:  # imported only when present or asked for: a benchmark's comparison, or an extra pinned in its own file
  sklearn: {rosdep: python3-sklearn, pypi: scikit-learn, why: "benchmarks/bench_posterior.py: GaussianProcessRegressor"}
  ray: {pypi: ray, requirements: requirements-ray.txt, why: "run_experiments --ray ADDRESS (experiments/runner.py)"}
