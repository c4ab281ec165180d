"""Run a whole fleet mission: ``ros2 launch asv_sampling fleet.launch.py [fleet:=FILE] [boats:=K] [out_dir:=DIR]``.

Thin on purpose: what is started, with which parameters, and how the launch ends come from
``asv_sampling.fleet.launch_plan.fleet_launch_entries`` (plain data, tested without ``launch``); this file only
maps them. The ``mission_recorder`` node records the bag, starts the mission clock when the graph is ready and,
when every planner is done or failed, writes report.json + plots and exits; its exit shuts the launch down.
"""

from launch.actions import (
    DeclareLaunchArgument,
    EmitEvent,
    ExecuteProcess,
    OpaqueFunction,
    RegisterEventHandler,
)
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from launch_ros.substitutions import ExecutableInPackage

from launch import LaunchDescription


def _actions(context, *args, **kwargs):
    from asv_sampling.fleet.launch_plan import LAUNCH_ARGUMENTS, ON_EXIT_SHUTDOWN, PKG, fleet_launch_entries

    values = {name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS}
    actions = []
    for entry in fleet_launch_entries(values):
        if entry["kind"] == "node":
            action = Node(**entry["node"])
        else:
            action = ExecuteProcess(cmd=[ExecutableInPackage(entry["executable"], PKG), *entry["args"]],
                                    name=entry["name"], output="screen", sigterm_timeout=entry["sigterm_timeout"],
                                    sigkill_timeout=entry["sigkill_timeout"])
        actions.append(action)
        if entry["on_exit"] == ON_EXIT_SHUTDOWN:
            actions.append(RegisterEventHandler(OnProcessExit(
                target_action=action,
                on_exit=[EmitEvent(event=Shutdown(reason="mission over: the mission_recorder wrote the report"))],
            )))
    return actions


def generate_launch_description() -> LaunchDescription:
    from asv_sampling.fleet.launch_plan import LAUNCH_ARGUMENTS

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in LAUNCH_ARGUMENTS.items()),
        OpaqueFunction(function=_actions),
    ])
