"""One boat of a fleet on a real radio: ``ros2 launch asv_sampling boat.launch.py fleet:=FLEET.yaml boat:=N``.

The same processes as ``fleet_mission --config FLEET.yaml --boat N`` (docs/DEPLOY.md): the boat's map from the
fleet file, its planner, simulator or MAVLink bridge, its radio node (the computer's one fleet participant) and its
boat_recorder, which starts the boat at ``start_at`` or at the shore's start and whose exit ends the launch. Thin on
purpose: what is started comes from ``asv_sampling.fleet.launch_plan.boat_launch_entries`` (plain data, tested
without ``launch``); ``launch_actions`` maps it.
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from launch import LaunchDescription


def _actions(context, *args, **kwargs):
    from asv_sampling.fleet.launch_plan import BOAT_LAUNCH_ARGUMENTS, boat_launch_entries, launch_actions

    values = {name: LaunchConfiguration(name).perform(context) for name in BOAT_LAUNCH_ARGUMENTS}
    return launch_actions(boat_launch_entries(values), "the boat's mission is over: boat_recorder wrote its records")


def generate_launch_description() -> LaunchDescription:
    from asv_sampling.fleet.launch_plan import BOAT_LAUNCH_ARGUMENTS

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in BOAT_LAUNCH_ARGUMENTS.items()),
        OpaqueFunction(function=_actions),
    ])
