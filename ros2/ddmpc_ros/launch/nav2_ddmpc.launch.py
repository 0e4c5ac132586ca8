"""Nav2 with ddmpc in place of its controller server (ROS 2 Kilted).

    ros2 launch ddmpc_ros nav2_ddmpc.launch.py map:=/path/map.yaml robot:=burger \
        params_file:=/opt/ros/kilted/share/nav2_bringup/params/nav2_params.yaml

What Nav2's ``bringup_launch.py`` starts, with two differences: every node is a separate
process (``bringup_launch.py`` defaults to ``use_composition:=True``, which loads Nav2's own
controller server into a container), and the controller server is ddmpc's
``controller_server`` node, given Nav2's params file first (its Nav2 names are read, what ddmpc
does not implement is named in one warning line each) and ddmpc's ``nav2_<robot>.yaml`` on top.
Localisation (map_server and AMCL) is Nav2's ``localization_launch.py``. The lifecycle manager
bonds with every node, ddmpc's included (it sends the bond heartbeat).

Not run here: this machine has no ``ros2 launch`` (PyPI's ROS 2 lacks the launch packages);
the nodes it starts are the ones the tests run.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, IncludeLaunchDescription
from launch.launch_description_sources import PythonLaunchDescriptionSource
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

# the Nav2 servers a navigation bring-up runs beside the controller server (Kilted)
NAV2_NODES = (("nav2_smoother", "smoother_server"), ("nav2_planner", "planner_server"),
              ("nav2_behaviors", "behavior_server"), ("nav2_bt_navigator", "bt_navigator"),
              ("nav2_waypoint_follower", "waypoint_follower"))


def generate_launch_description() -> LaunchDescription:
    nav2 = get_package_share_directory("nav2_bringup")
    ours = get_package_share_directory("ddmpc_ros")
    params = LaunchConfiguration("params_file")
    use_sim_time = LaunchConfiguration("use_sim_time")
    common = {"use_sim_time": use_sim_time}
    args = [
        DeclareLaunchArgument("map", description="map_server YAML of the map"),
        DeclareLaunchArgument("robot", default_value="burger", description="burger or jackal: ddmpc's params"),
        DeclareLaunchArgument("params_file", default_value=os.path.join(nav2, "params", "nav2_params.yaml"),
                              description="Nav2's params file (the other servers, and Nav2's names for ours)"),
        DeclareLaunchArgument("use_sim_time", default_value="false"),
    ]
    ddmpc_params = PathJoinSubstitution([ours, "params", ["nav2_", LaunchConfiguration("robot"), ".yaml"]])
    controller = Node(package="ddmpc_ros", executable="controller_server", name="controller_server",
                      output="screen", parameters=[params, ddmpc_params, common],
                      remappings=[("cmd_vel", "cmd_vel_nav")])
    servers = [Node(package=pkg, executable=exe, name=exe, output="screen", parameters=[params, common])
               for pkg, exe in NAV2_NODES]
    smoother = Node(package="nav2_velocity_smoother", executable="velocity_smoother", name="velocity_smoother",
                    output="screen", parameters=[params, common], remappings=[("cmd_vel", "cmd_vel_nav")])
    monitor = Node(package="nav2_collision_monitor", executable="collision_monitor", name="collision_monitor",
                   output="screen", parameters=[params, common])
    names = ["controller_server", *[exe for _, exe in NAV2_NODES], "velocity_smoother", "collision_monitor"]
    manager = Node(package="nav2_lifecycle_manager", executable="lifecycle_manager",
                   name="lifecycle_manager_navigation", output="screen",
                   parameters=[common, {"autostart": True, "node_names": names}])
    localization = IncludeLaunchDescription(
        PythonLaunchDescriptionSource(os.path.join(nav2, "launch", "localization_launch.py")),
        launch_arguments={"map": LaunchConfiguration("map"), "params_file": params, "use_sim_time": use_sim_time,
                          "use_composition": "False", "autostart": "True"}.items())
    return LaunchDescription([*args, localization, controller, *servers, smoother, monitor, manager])
