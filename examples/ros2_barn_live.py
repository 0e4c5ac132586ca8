"""BARN on a live ROS 2 graph: the sim node on a BARN world with the Jackal's laser, the
controller node with ``task:=barn`` and no map, a goal on ``goal_pose``; against ``ddmpc
navigate --sensing lidar`` on the same worlds, in the same run.

    python examples/ros2_barn_live.py [WORLD ...]      (default: 0 1 2; needs the ros2 extra)

Prints per world: reached (within 1 m), time from the goal to arrival, contact steps and the
least clearance the sim node saw, and the simulator's time; exit 1 if any world fails. Every
process runs on a private ROS domain on loopback and is ended by its own handle.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def live_run(barn_file: Path, world: int, timeout_s: float = 60.0) -> dict:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from geometry_msgs.msg import PoseStamped
    from nav_msgs.msg import Odometry

    from ddmpc.adapters.ros2.runtime import end_processes
    from ddmpc.planning import load_barn

    b = load_barn(barn_file, world)
    domain = 20 + (os.getpid() + world) % 70
    env = {**os.environ, "ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
           "RMW_IMPLEMENTATION": "rmw_fastrtps_cpp"}
    x, y, th = map(float, b.start_pose)
    logs = Path(tempfile.mkdtemp(prefix=f"barn{world}-"))
    cmds = [[sys.executable, "-m", "ddmpc.adapters.ros2.sim_node", "--ros-args", "-p", "robot:=jackal",
             "-p", f"world_file:={barn_file}", "-p", f"world_index:={world}", "-p", "laser:=jackal",
             "-p", f"initial_pose:=[{x}, {y}, {th}]"],
            [sys.executable, "-m", "ddmpc.adapters.ros2.controller_node", "--ros-args", "-p", "robot:=jackal",
             "-p", "task:=barn"]]
    procs = [subprocess.Popen(c, stdout=open(logs / f"{i}.log", "w"), stderr=subprocess.STDOUT, env=env)
             for i, c in enumerate(cmds)]
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("barn_probe", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    odom, sim_status, ctl_status = [], [], []
    node.create_subscription(Odometry, "odom", lambda m: odom.append(
        (time.monotonic(), m.pose.pose.position.x, m.pose.pose.position.y)), 50)
    node.create_subscription(DiagnosticStatus, "/ddmpc_sim/status", lambda m: sim_status.append(
        {kv.key: kv.value for kv in m.values}), 10)
    node.create_subscription(DiagnosticStatus, "/ddmpc_controller/status", lambda m: ctl_status.append(m.message), 10)
    goal_pub = node.create_publisher(PoseStamped, "goal_pose", 10)
    out = {"world": world, "reached": False, "time_s": None}
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (len(odom) > 5 and ctl_status and goal_pub.get_subscription_count()):
            executor.spin_once(timeout_sec=0.05)
        time.sleep(1.0)     # a few scans into the map before the goal, as a robot standing would have
        for _ in range(20):
            executor.spin_once(timeout_sec=0.05)
        g = PoseStamped()
        g.header.frame_id = "odom"
        g.pose.position.x, g.pose.position.y = float(b.goal_xy[0]), float(b.goal_xy[1])
        g.pose.orientation.w = 1.0
        t0 = time.monotonic()
        goal_pub.publish(g)
        while time.monotonic() - t0 < timeout_s:
            executor.spin_once(timeout_sec=0.02)
            if odom and math.hypot(odom[-1][1] - b.goal_xy[0], odom[-1][2] - b.goal_xy[1]) < b.goal_tolerance_m:
                out.update(reached=True, time_s=odom[-1][0] - t0)
                break
        for _ in range(30):         # the sim's next status
            executor.spin_once(timeout_sec=0.05)
        last = sim_status[-1] if sim_status else {}
        out["contact_steps"] = int(last.get("contact_steps", -1))
        out["min_clearance_m"] = float(last.get("min_clearance_m", "nan"))
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        end_processes(procs)
    return out


def sim_run(barn_file: Path, world: int) -> dict:
    from ddmpc.navigation import navigate
    from ddmpc.navigation.tasks import barn_run
    from ddmpc.planning import load_barn

    b = load_barn(barn_file, world)
    run = barn_run(b, "lidar")
    m = navigate(b.grid, b.start_pose, b.goal_xy, run.robot, run.cfg).metrics
    return {"success": m["success"], "time_s": m["time_to_goal_s"], "min_clearance_m": m["min_clearance_m"]}


def main(argv=None) -> int:
    from ddmpc.navigation.tasks import default_barn_file

    worlds = [int(w) for w in (argv if argv is not None else sys.argv[1:])] or [0, 1, 2]
    barn_file = default_barn_file()
    if barn_file is None:
        print("ros2_barn_live: error: ../shared/datasets/barn/barn_0-149.json not found", file=sys.stderr)
        return 2
    print("| world | live: reached | live time (s) | contact steps | live min clearance (m) | navigate time (s) | "
          "live / navigate |\n|---|---|---|---|---|---|---|")
    ok = True
    for w in worlds:
        live, sim = live_run(barn_file, w), sim_run(barn_file, w)
        ratio = live["time_s"] / sim["time_s"] if live["time_s"] and sim["time_s"] else float("nan")
        good = live["reached"] and live["contact_steps"] == 0 and ratio <= 1.3
        ok &= good
        print(f"| {w} | {live['reached']} | {live['time_s'] or float('nan'):.2f} | {live['contact_steps']} | "
              f"{live['min_clearance_m']:.3f} | {sim['time_s'] or float('nan'):.2f} | {ratio:.2f} |", flush=True)
    return 0 if ok else 1


if __name__ == "__main__":
    np.seterr(all="ignore")
    raise SystemExit(main())
