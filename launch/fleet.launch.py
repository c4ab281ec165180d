"""Launch a fleet from a fleet YAML: ``ros2 launch asv_sampling fleet.launch.py fleet:=FILE [boats:=K]``.

Thin on purpose: the processes and their parameters come from
``asv_sampling.fleet.processes.build_processes`` (the same list fleet_mission runs, tested there), and
``launch_entries`` turns them into plain Node / ExecuteProcess arguments. sim_clock is included, so every node
runs on simulated time as in fleet_mission; the launch file does not write a report (use fleet_mission).
"""

from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def _actions(context, *args, **kwargs):
    from asv_sampling.fleet.config import load_fleet
    from asv_sampling.fleet.processes import build_processes, launch_entries

    fleet_file = LaunchConfiguration("fleet").perform(context) or None
    boats = LaunchConfiguration("boats").perform(context)
    fleet = load_fleet(fleet_file, {"boats": int(boats) if boats else None})
    actions = []
    for entry in launch_entries(build_processes(fleet)):
        if entry["kind"] == "node":
            actions.append(Node(**entry["node"]))
        else:
            actions.append(ExecuteProcess(cmd=entry["cmd"], name=entry["name"], output="screen"))
    return actions


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription([
        DeclareLaunchArgument("fleet", default_value="", description="fleet YAML ('' = config/fleet_default.yaml)"),
        DeclareLaunchArgument("boats", default_value="", description="number of boats overriding the YAML"),
        OpaqueFunction(function=_actions),
    ])
