# ddmpc in place of Nav2's controller server, TurtleBot3 burger (Kilted bring-up):
#   ddmpc-ros2-controller-server --ros-args --params-file nav2_burger.yaml -r cmd_vel:=cmd_vel_nav
# The node is named controller_server, so the lifecycle manager's node_names need no change.
controller_server:
  ros__parameters:
    robot: burger
    controller: nmpc-rti
    horizon: 20
    dt_s: 0.05                       # 20 Hz, Nav2's controller_frequency
    reference_speed_mps: 0.18
    goal_position_tolerance_m: 0.25  # Nav2's goal checker: xy_goal_tolerance
    goal_heading_tolerance_rad: 0.25 # ... yaw_goal_tolerance
    frame_id: map                    # the planner's paths come in map
    pose_source: tf                  # map -> odom (AMCL) -> base_link (the driver)
    robot_base_frame: base_link
    transform_timeout_s: 0.5
    cmd_vel_stamped: true            # Kilted's velocity smoother takes TwistStamped
    controller_id: FollowPath
    required_movement_radius_m: 0.5  # Nav2's progress checker
    movement_time_allowance_s: 10.0
    failure_tolerance_s: 0.3
    scan_frame_id: base_scan
    map_unknown_occupied: false      # map_server's unknown cells: not obstacles for the MPC
