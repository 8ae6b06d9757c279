"""
A fleet of simulated bases in one mecanum_sim, and one mecanum_driver per base.

    ros2 launch mecanum_base fleet.launch.py count:=5
    ros2 launch mecanum_base fleet.launch.py robots:='[alpha, beta]' real_time_factor:=2.0
    ros2 launch mecanum_base fleet.launch.py count:=2 calibration_file:=calib.yaml

Base robot1's topics are /robot1/cmd_vel, /robot1/odom, /robot1/ground_truth, its frames
robot1/odom and robot1/base_link; one /clock for all (use_sim_time:=true, the default).
What it starts is mecanum_base.tools.launch_plan.fleet_plan; needs a ROS 2 install (the launch
and launch_ros packages); see docs/launch.md.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from mecanum_base.tools.launch_plan import fleet_plan, parameter_files

ARGUMENTS = (
    ('count', '2', 'number of bases, named robot1 ... robot<count> (unless robots is given)'),
    ('robots', '', "names of the bases, e.g. '[alpha, beta]'; replaces count"),
    ('use_sim_time', 'true',
     'true: the sim publishes /clock and the drivers follow it; false: wall clock'),
    ('real_time_factor', '1.0',
     'simulated seconds per wall second with use_sim_time; 0: as fast as it can'),
    ('params_file', os.path.join(get_package_share_directory('mecanum_base'), 'config',
                                 'mecanum_base.yaml'),
     'parameter file of every node (one file serves both; <name>.<parameter> for one base)'),
    ('calibration_file', '',
     "the drivers' calibration (the file mecanum_calibrate writes), loaded after params_file; "
     'a section /<name>/mecanum_driver for one base; empty: none'),
)


def _nodes(context):
    """Turn the plan for the arguments given into Node actions, one per Start."""
    value = {name: LaunchConfiguration(name).perform(context) for name, _, _ in ARGUMENTS}
    plan = fleet_plan(value['count'], value['robots'], value['use_sim_time'],
                      value['real_time_factor'])
    return [Node(package='mecanum_base', executable=start.executable,
                 name=start.executable, namespace=start.namespace, output='screen',
                 parameters=parameter_files(start, value['params_file'],
                                            value['calibration_file']) + [start.params])
            for start in plan]


def generate_launch_description():
    """Declare the arguments; the nodes come from them when launched."""
    return LaunchDescription(
        [DeclareLaunchArgument(name, default_value=default, description=description)
         for name, default, description in ARGUMENTS]
        + [OpaqueFunction(function=_nodes)])
