"""``ddmpc-ros2-interfaces``: generate, build and install the ROS 2 interface packages that
Nav2 speaks and PyPI lacks (``tf2_msgs``, and what FollowPath needs of ``nav2_msgs``), into the
running Python environment.

The ``ros-kilted-*`` wheels lay out an ament prefix at the environment's root (``share/<pkg>``,
``share/ament_index``, ``include``, ``lib``), so a package configured with CMake against that
prefix and installed into it is found by rclpy with no environment variables at run time.
Each package here is written out (``package.xml``, ``CMakeLists.txt`` and the interface files),
configured with Ninja, built and installed. The interface definitions are upstream's field for
field (names, types, order, constants), so that their type hashes, and the wire, match a real
ROS 2 Kilted installation (tested for ``tf2_msgs`` against rosbags' Kilted type store).

It is idempotent: a package that already imports (a real ROS 2 installation, or an earlier run)
is left alone. A missing compiler, CMake, Ninja, Python headers or generator package is named in
a one-line error (exit 2). One defect of the wheels is mended in the generated CMakeLists: the
exported ``<pkg>::<pkg>__rosidl_generator_py`` targets hard-code the wheel builder's Python and
NumPy include directories, which CMake refuses; they are pointed at this interpreter's.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["InterfacePackage", "PACKAGES", "missing_packages", "build_package", "main"]


@dataclass(frozen=True)
class InterfacePackage:
    """A ROS 2 interface package: ``files`` maps ``msg/X.msg`` (or ``srv``, ``action``) to its
    text; ``depends`` are the interface packages it uses; ``probe`` is a module and name whose
    import shows the package is installed."""

    name: str
    version: str
    description: str
    files: dict
    depends: tuple
    probe: tuple


# tf2_msgs (geometry2, Kilted): the two messages of /tf and /tf_static and of tf2's errors.
_TF_MESSAGE = """\
# The transforms of one /tf or /tf_static message.
geometry_msgs/TransformStamped[] transforms
"""

_TF2_ERROR = """\
# What went wrong in a tf2 lookup.
uint8 NO_ERROR = 0
uint8 LOOKUP_ERROR = 1
uint8 CONNECTIVITY_ERROR = 2
uint8 EXTRAPOLATION_ERROR = 3
uint8 INVALID_ARGUMENT_ERROR = 4
uint8 TIMEOUT_ERROR = 5
uint8 TRANSFORM_ERROR = 6

uint8 error
string error_string
"""

# nav2_msgs (Navigation2 for Kilted): the controller server's action and its speed limit.
_FOLLOW_PATH = """\
# Goal: the path to track, and which of the server's plugins to use for it.
nav_msgs/Path path
string controller_id
string goal_checker_id
string progress_checker_id
---
# Result: error codes, in the order of their priority.
uint16 NONE=0
uint16 UNKNOWN=100
uint16 INVALID_CONTROLLER=101
uint16 TF_ERROR=102
uint16 INVALID_PATH=103
uint16 PATIENCE_EXCEEDED=104
uint16 FAILED_TO_MAKE_PROGRESS=105
uint16 NO_VALID_CONTROL=106
uint16 CONTROLLER_TIMED_OUT=107

std_msgs/Empty result
uint16 error_code
string error_msg
---
# Feedback: metres of path left, and the speed (m/s).
float32 distance_to_goal
float32 speed
"""

_SPEED_LIMIT = """\
# A speed limit: a percentage of the robot's top speed when percentage is true, else m/s;
# 0 means no limit.
std_msgs/Header header
bool percentage
float64 speed_limit
"""

# nav2_msgs: the costmap a controller server publishes (costmap_raw), read by Nav2's behaviour
# server and collision monitor.
_COSTMAP = """\
# A 2-D grid of costs (0 free to 254 lethal, 255 unknown), row-major from cell (0, 0).
std_msgs/Header header
CostmapMetaData metadata
uint8[] data
"""

_COSTMAP_META = """\
# The costmap's geometry and times.
builtin_interfaces/Time map_load_time
builtin_interfaces/Time update_time
string layer
float32 resolution
uint32 size_x
uint32 size_y
geometry_msgs/Pose origin
"""

# bond (bond_core, Kilted): the heartbeat Nav2's lifecycle manager exchanges with each node.
_BOND_STATUS = """\
# One side's heartbeat: the bond's id (the node's name), this side's instance, and whether
# it holds the bond.
std_msgs/Header header
string id
string instance_id
bool active
float32 heartbeat_timeout
float32 heartbeat_period
"""

_BOND_CONSTANTS = """\
float32 DEAD_PUBLISH_PERIOD=0.05
float32 DEFAULT_CONNECT_TIMEOUT=10.0
float32 DEFAULT_HEARTBEAT_TIMEOUT=4.0
float32 DEFAULT_DISCONNECT_TIMEOUT=2.0
float32 DEFAULT_HEARTBEAT_PERIOD=1.0
string DISABLE_HEARTBEAT_TIMEOUT_PARAM=/bond_disable_heartbeat_timeout
"""

PACKAGES = (
    InterfacePackage("tf2_msgs", "0.42.0", "tf2 transform messages (TFMessage, TF2Error), as in ROS 2 Kilted",
                     {"msg/TFMessage.msg": _TF_MESSAGE, "msg/TF2Error.msg": _TF2_ERROR},
                     ("geometry_msgs",), ("tf2_msgs.msg", "TFMessage")),
    InterfacePackage("nav2_msgs", "1.4.0", "Nav2's FollowPath action, SpeedLimit and Costmap messages, as in Kilted",
                     {"action/FollowPath.action": _FOLLOW_PATH, "msg/SpeedLimit.msg": _SPEED_LIMIT,
                      "msg/Costmap.msg": _COSTMAP, "msg/CostmapMetaData.msg": _COSTMAP_META},
                     ("nav_msgs", "std_msgs", "builtin_interfaces", "action_msgs", "geometry_msgs"),
                     ("nav2_msgs.msg", "Costmap")),
    InterfacePackage("bond", "4.1.2", "the bond heartbeat (Status, Constants) of bond_core, as in Kilted",
                     {"msg/Status.msg": _BOND_STATUS, "msg/Constants.msg": _BOND_CONSTANTS},
                     ("std_msgs",), ("bond.msg", "Status")),
)

# the generators the wheels need but do not all declare as dependencies
_GENERATORS = ("rosidl_default_generators", "rosidl_core_generators", "ament_cmake", "ament_cmake_ros_core",
               "ament_cmake_include_directories")


class InterfaceError(RuntimeError):
    """A one-line reason the interfaces cannot be built here."""


def _importable(pkg: InterfacePackage) -> bool:
    module, name = pkg.probe
    try:
        return hasattr(importlib.import_module(module), name)
    except ImportError:
        return False


def missing_packages(packages=PACKAGES) -> list[InterfacePackage]:
    """The packages of ``packages`` that do not import in this interpreter."""
    importlib.invalidate_caches()
    return [p for p in packages if not _importable(p)]


def _package_xml(pkg: InterfacePackage) -> str:
    deps = "\n".join(f"  <depend>{d}</depend>" for d in pkg.depends)
    return f"""<?xml version="1.0"?>
<package format="3">
  <name>{pkg.name}</name>
  <version>{pkg.version}</version>
  <description>{pkg.description}; generated by ddmpc-ros2-interfaces</description>
  <maintainer email="ddmpc@example.com">ddmpc</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
{deps}
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
"""


def _cmakelists(pkg: InterfacePackage, python_include: str, numpy_include: str) -> str:
    finds = "\n".join(f"find_package({d} REQUIRED)" for d in pkg.depends)
    files = " ".join(f'"{f}"' for f in pkg.files)
    return f"""cmake_minimum_required(VERSION 3.20)
project({pkg.name})
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
{finds}
rosidl_generate_interfaces(${{PROJECT_NAME}} {files} DEPENDENCIES {" ".join(pkg.depends)})
ament_export_dependencies(rosidl_default_runtime)
ament_package()

# The wheels' exported Python generator targets name the wheel builder's include directories,
# which do not exist here: point every such imported target at this interpreter's.
get_directory_property(_imported IMPORTED_TARGETS)
foreach(_target IN LISTS _imported)
  if(_target MATCHES "__rosidl_generator_py$")
    get_target_property(_dirs ${{_target}} INTERFACE_INCLUDE_DIRECTORIES)
    if(_dirs MATCHES "/opt/python/")
      set_target_properties(${{_target}} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "{python_include};{numpy_include}")
    endif()
  endif()
endforeach()
"""


def _tool(name: str) -> str:
    """A build tool: this environment's (the ``cmake`` and ``ninja`` wheels) or the system's."""
    here = Path(sys.executable).parent / name
    path = str(here) if here.exists() else shutil.which(name)
    if path is None:
        raise InterfaceError(f"{name}: not found (pip install {name}, or install it with the system's packages)")
    return path


def check_toolchain() -> dict:
    """The tools a build needs, or an InterfaceError naming the first that is missing."""
    tools = {"cmake": _tool("cmake"), "ninja": _tool("ninja")}
    for compiler in ("c++", "cc"):
        if shutil.which(compiler) is None:
            raise InterfaceError(f"{compiler}: no C/C++ compiler found (e.g. apt-get install g++)")
    include = sysconfig.get_paths()["include"]
    if not (Path(include) / "Python.h").exists():
        raise InterfaceError(f"Python headers: {include}/Python.h not found (e.g. apt-get install python3-dev)")
    try:
        import numpy
    except ImportError:
        raise InterfaceError("numpy: needed for the Python type support (pip install numpy)") from None
    for name in ("catkin_pkg", "em", "lark"):
        if importlib.util.find_spec(name) is None:
            raise InterfaceError(f"{name}: the generators need it (pip install 'ddmpc[ros2]')")
    prefix = Path(sys.prefix)
    for gen in _GENERATORS:
        if not (prefix / "share" / gen).is_dir():
            raise InterfaceError(f"{gen}: the ROS 2 generator package is missing (pip install 'ddmpc[ros2]')")
    tools.update(python_include=include, numpy_include=numpy.get_include(), prefix=str(prefix))
    return tools


def build_package(pkg: InterfacePackage, tools: dict, work: Path, log=print) -> float:
    """Write ``pkg`` under ``work``, configure, build and install it into the environment's
    prefix; returns the seconds it took. Raises InterfaceError with the failing step's last
    line of output."""
    t0 = time.perf_counter()
    src = work / pkg.name
    for rel, text in pkg.files.items():
        (src / rel).parent.mkdir(parents=True, exist_ok=True)
        (src / rel).write_text(text, encoding="utf-8")
    (src / "package.xml").write_text(_package_xml(pkg), encoding="utf-8")
    (src / "CMakeLists.txt").write_text(_cmakelists(pkg, tools["python_include"], tools["numpy_include"]),
                                        encoding="utf-8")
    build = work / f"build-{pkg.name}"
    prefix = tools["prefix"]
    env = dict(os.environ, AMENT_PREFIX_PATH=prefix, CMAKE_PREFIX_PATH=prefix,
               PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    steps = [
        ("configure", [tools["cmake"], "-S", str(src), "-B", str(build), "-G", "Ninja",
                       f"-DCMAKE_MAKE_PROGRAM={tools['ninja']}", f"-DCMAKE_INSTALL_PREFIX={prefix}",
                       f"-DCMAKE_PREFIX_PATH={prefix}", f"-DPython3_EXECUTABLE={sys.executable}",
                       "-DCMAKE_BUILD_TYPE=Release", "-DBUILD_TESTING=OFF"]),
        ("build", [tools["cmake"], "--build", str(build)]),
        ("install", [tools["cmake"], "--install", str(build)]),
    ]
    for step, cmd in steps:
        proc = subprocess.run(cmd, env=env, capture_output=True, text=True)
        if proc.returncode != 0:
            (build / f"{step}.log").parent.mkdir(parents=True, exist_ok=True)
            (build / f"{step}.log").write_text(proc.stdout + proc.stderr, encoding="utf-8")
            lines = [ln.strip() for ln in (proc.stdout + proc.stderr).splitlines() if ln.strip()]
            first = next((i for i, ln in enumerate(lines) if "error" in ln.lower()), max(len(lines) - 1, 0))
            why = " ".join(lines[first:first + 2]) if lines else f"exit {proc.returncode}"
            raise InterfaceError(f"{pkg.name}: {step} failed: {why[:300]} (log: {build / (step + '.log')})")
    seconds = time.perf_counter() - t0
    log(f"{pkg.name}: built and installed into {prefix} in {seconds:.0f} s")
    return seconds


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="ddmpc-ros2-interfaces", description=__doc__.split("\n\n")[0])
    parser.add_argument("--check", action="store_true", help="only say which packages are missing (exit 1 if any)")
    parser.add_argument("--keep", metavar="DIR", help="build in DIR and keep it (default: a temporary folder)")
    args = parser.parse_args(argv)
    if args.keep and Path(args.keep).exists() and not Path(args.keep).is_dir():
        print(f"ddmpc-ros2-interfaces: error: --keep: {args.keep} is not a folder", file=sys.stderr)
        return 2
    missing = missing_packages()
    present = [p.name for p in PACKAGES if p not in missing]
    if present:
        print(f"already importable: {', '.join(present)}")
    if args.check or not missing:
        if missing:
            print(f"missing: {', '.join(p.name for p in missing)}")
        return 1 if missing and args.check else 0
    try:
        tools = check_toolchain()
        with tempfile.TemporaryDirectory(prefix="ddmpc-interfaces-") as tmp:
            work = Path(args.keep) if args.keep else Path(tmp)
            work.mkdir(parents=True, exist_ok=True)
            for pkg in missing:
                build_package(pkg, tools, work)
    except InterfaceError as exc:
        print(f"ddmpc-ros2-interfaces: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:          # --keep not writable, a full disk
        print(f"ddmpc-ros2-interfaces: error: {exc.filename or '--keep'}: {exc.strerror or exc}", file=sys.stderr)
        return 2
    still = missing_packages()
    if still:
        print(f"ddmpc-ros2-interfaces: error: {', '.join(p.name for p in still)}: installed but not importable "
              f"from {sys.executable}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
