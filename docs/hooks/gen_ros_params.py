"""MkDocs hook: the ROS 2 parameter tables are generated from what the nodes declare.

The controller's ``ControllerCore._declare`` (shared by ``ddmpc-ros2-controller`` and the lifecycle
``ddmpc-ros2-controller-server``) runs against a stand-in node that records every
``declare_parameter`` call (name, default, descriptor), so no ROS graph, DDS or ``rclpy.init`` is
needed; only the ``ros2`` extra's Python packages must be importable. A page that contains
``<!-- ddmpc-ros-params: controller -->`` gets the table there. (The sim node declares its
parameters inside ``__init__`` after ``Node.__init__``, so it is not generated.)"""

from __future__ import annotations

import logging
import re

MARKER = re.compile(r"<!-- ddmpc-ros-params: (controller) -->")
log = logging.getLogger("mkdocs.hooks.gen_ros_params")


class _Value:
    def __init__(self, value):
        self.value = value


class _Logger:
    def warning(self, *_a, **_k):
        pass

    info = error = debug = warn = warning


class _Recorder:
    """What a Node offers ``declare``: records each parameter and returns its default."""

    def __init__(self):
        self._parameters = {}
        self._parameter_overrides = {}
        self.rows = []

    def declare_parameter(self, name, default, descriptor):
        self._parameters[name] = default
        self.rows.append((name, default, descriptor))
        return _Value(default)

    def get_logger(self):
        return _Logger()

    def __getattr__(self, name):        # anything else the node's set-up touches: a no-op
        if name.startswith("__"):
            raise AttributeError(name)
        return lambda *a, **k: None


def _fmt(value) -> str:
    if isinstance(value, str):
        return f'"{value}"' if value == "" else value
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, list):
        return "[" + ", ".join(_fmt(v) for v in value) + "]"
    return str(value).lower() if isinstance(value, bool) else str(value)


def _type(value) -> str:
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, list):
        return f"{_type(value[0])}[]" if value else "list"
    return {int: "int", float: "double", str: "string"}.get(type(value), type(value).__name__)


def _range(desc) -> str:
    for r in list(desc.integer_range) + list(desc.floating_point_range):
        return f"[{_fmt(r.from_value)}, {_fmt(r.to_value)}]"
    return ""


def _rows(node: str):
    recorder = _Recorder()
    from ddmpc.adapters.ros2.controller_node import ControllerCore

    ControllerCore._declare(recorder)
    return recorder.rows


def table(node: str) -> str:
    try:
        rows = _rows(node)
    except ImportError as exc:          # the ros2 extra is not installed: say so on the page
        log.info("ROS 2 parameter table for %s not generated: %s", node, exc)
        return (f"*(Not generated in this build: `{exc.name}` is not importable; install the `ros2` extra.)*")
    lines = ["| parameter | type | default | range | read-only | description |", "| --- | --- | --- | --- | --- | --- |"]
    for name, default, desc in rows:
        text = desc.description.replace("|", "\\|")
        lines.append(f"| `{name}` | {_type(default)} | `{_fmt(default)}` | {_range(desc)} | "
                     f"{'yes' if desc.read_only else ''} | {text} |")
    return "\n".join(lines)


def on_page_markdown(markdown: str, page, config, files) -> str:
    return MARKER.sub(lambda m: table(m.group(1)), markdown)
