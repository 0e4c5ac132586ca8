from ddmpc.adapters.ros2.controller_server import main

if __name__ == "__main__":
    raise SystemExit(main())
