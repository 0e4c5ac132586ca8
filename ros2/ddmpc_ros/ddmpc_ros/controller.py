from ddmpc.adapters.ros2.controller_node import main

if __name__ == "__main__":
    raise SystemExit(main())
