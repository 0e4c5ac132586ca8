"""``ddmpc-ros2-controller-server``: the ddmpc controller as a lifecycle node named
``controller_server``, to stand in for Nav2's controller server (see
:class:`~ddmpc.adapters.ros2.controller_node.LifecycleControllerNode`)."""

from ddmpc.adapters.ros2.controller_node import main_lifecycle as main

__all__ = ["main"]

if __name__ == "__main__":
    raise SystemExit(main())
