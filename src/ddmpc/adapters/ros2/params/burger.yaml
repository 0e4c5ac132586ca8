# TurtleBot3 burger: ros2 run ... --ros-args --params-file burger.yaml
ddmpc_controller:
  ros__parameters:
    robot: burger
    controller: nmpc-rti
    horizon: 20
    dt_s: 0.1
    weights.q: [10.0, 10.0, 1.0]
    weights.r: [0.1, 0.1]
    weights.r_delta: [0.05, 0.05]
    reference_speed_mps: 0.15
    goal_position_tolerance_m: 0.02
    goal_heading_tolerance_rad: 0.0524
    odom_timeout_s: 0.5
    frame_id: odom
    cmd_vel_stamped: false
ddmpc_sim:
  ros__parameters:
    robot: burger
    rate_hz: 50.0
