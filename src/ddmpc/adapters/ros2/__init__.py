"""ROS 2 adapters: a controller node and a simulated robot node (need the ``ros2`` extra).

These are the only modules of ddmpc that import ``rclpy``."""
