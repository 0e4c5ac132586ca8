# ddmpc in place of Nav2's controller server, TurtleBot3 burger (Kilted bring-up). Nav2's own
# names where Nav2 has one (ddmpc reads them), ddmpc's for the rest:
#   ddmpc-ros2-controller-server --ros-args --params-file nav2_burger.yaml -r cmd_vel:=cmd_vel_nav
# The node is named controller_server, so the lifecycle manager's node_names need no change.
controller_server:
  ros__parameters:
    # --- Nav2's names
    controller_frequency: 20.0
    failure_tolerance: 0.3
    enable_stamped_cmd_vel: true     # Kilted's velocity smoother takes TwistStamped
    transform_tolerance: 0.5
    odom_topic: odom
    robot_base_frame: base_link
    controller_plugins: ["FollowPath"]
    progress_checker_plugins: ["progress_checker"]
    progress_checker:
      plugin: nav2_controller::SimpleProgressChecker
      required_movement_radius: 0.5
      movement_time_allowance: 10.0
    goal_checker_plugins: ["general_goal_checker"]
    general_goal_checker:
      plugin: nav2_controller::SimpleGoalChecker
      xy_goal_tolerance: 0.25
      yaw_goal_tolerance: 0.25
    # --- ddmpc's own
    robot: burger
    controller: nmpc-rti
    horizon: 20
    reference_speed_mps: 0.18
    frame_id: map                    # the planner's paths come in map
    pose_source: tf                  # map -> odom (AMCL) -> base_link (the driver)
    scan_frame_id: base_scan
    map_unknown_occupied: false      # map_server's unknown cells: not obstacles for the MPC
