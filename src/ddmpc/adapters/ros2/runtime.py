"""Running a node as a program: init, spin, a clean shutdown, bad parameters as exit code 2."""

from __future__ import annotations

import sys

import rclpy
from rclpy.executors import ExternalShutdownException

__all__ = ["run_node"]


def run_node(factory, program: str, argv=None) -> int:
    """Build the node with ``factory()``, spin it until Ctrl-C or shutdown, then call its
    ``stop()`` (if any) before destroying it. A ``ValueError`` while building (a bad parameter)
    is one line on stderr and exit code 2."""
    rclpy.init(args=argv if argv is not None else sys.argv)
    node = None
    try:
        node = factory()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        sys.stderr.write(f"{program}: error: {exc}\n")
        return 2
    finally:
        if node is not None:
            stop = getattr(node, "stop", None)
            if stop is not None:
                stop()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0
