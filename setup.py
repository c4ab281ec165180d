"""ament_python package setup: `colcon build` installs executables under lib/asv_sampling."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "asv_sampling"

EXECUTABLES = {
    "train_policy": "asv_sampling.cli.train_policy:main",
    "run_experiments": "asv_sampling.cli.run_experiments:main",
    "fleet_mission": "asv_sampling.cli.fleet_mission:main",
    "fleet_report": "asv_sampling.cli.fleet_report:main",
    "mavlink_boat_sim": "asv_sampling.cli.mavlink_boat_sim:main",
    "plan_survey": "asv_sampling.cli.plan_survey:main",
    "upload_mission": "asv_sampling.cli.upload_mission:main",
    "fleet_keys": "asv_sampling.cli.fleet_keys:main",
    "warm_cache": "asv_sampling.cli.warm_cache:main",
    "scoremap_publisher": "asv_sampling.nodes.scoremap_publisher:main",
    "planner": "asv_sampling.nodes.planner:main",
    "comms_emulator": "asv_sampling.nodes.comms_emulator:main",
    "kinematic_sim": "asv_sampling.nodes.kinematic_sim:main",
    "sim_clock": "asv_sampling.nodes.sim_clock:main",
    "mavlink_bridge": "asv_sampling.nodes.mavlink_bridge:main",
    "mission_recorder": "asv_sampling.nodes.mission_recorder:main",
    "sensor_sim": "asv_sampling.nodes.sensor_sim:main",
}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "benchmarks"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(f for f in glob("config/*") if os.path.isfile(f))),
        (f"share/{PACKAGE}/config/fields", sorted(f for f in glob("config/fields/*") if os.path.isfile(f))),
        (f"share/{PACKAGE}/launch", sorted(glob("launch/*.py"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="asv_sampling maintainers",
    maintainer_email="maintainers@asv-sampling.org",
    description="Informed multi-robot sampling surveys for robotic boats (ROS 2 Jazzy, ArduPilot Rover).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},  # what colcon test looks for; tests_require is gone from setuptools
    entry_points={"console_scripts": [f"{name} = {target}" for name, target in EXECUTABLES.items()]},
)
