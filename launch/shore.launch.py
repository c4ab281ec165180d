"""The optional shore station of a fleet on a real radio: ``ros2 launch asv_sampling shore.launch.py fleet:=FLEET.yaml``.

The same as ``fleet_mission --config FLEET.yaml --shore`` (docs/DEPLOY.md): the shore_station node (signed start,
``/fleet/abort``, ``/<boat>/pause`` and ``/<boat>/resume``, what it hears on ``/diagnostics``, ``/fleet/markers``
and ``/<boat>/fleet_status``, a bag), whose exit ends the launch once every boat said its mission ended. What is
started comes from ``asv_sampling.fleet.launch_plan.shore_launch_entries`` (plain data, tested without ``launch``).
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration

from launch import LaunchDescription


def _actions(context, *args, **kwargs):
    from asv_sampling.fleet.launch_plan import SHORE_LAUNCH_ARGUMENTS, launch_actions, shore_launch_entries

    values = {name: LaunchConfiguration(name).perform(context) for name in SHORE_LAUNCH_ARGUMENTS}
    return launch_actions(shore_launch_entries(values), "every boat's mission ended: the shore station stopped")


def generate_launch_description() -> LaunchDescription:
    from asv_sampling.fleet.launch_plan import SHORE_LAUNCH_ARGUMENTS

    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in SHORE_LAUNCH_ARGUMENTS.items()),
        OpaqueFunction(function=_actions),
    ])
