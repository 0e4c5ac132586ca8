"""Nav2's controller-server action, ``follow_path`` (nav2_msgs/action/FollowPath, Kilted), on
ddmpc's controller node.

A goal's path is validated, handed to the node's :class:`~ddmpc.control.PathFollower`, and
tracked by the node's control tick, which calls :meth:`FollowPathServer.tick` with what it
did. The goal ends, with Nav2's result codes:

* succeeded (``NONE``) when the follower reaches the path's end;
* aborted with ``INVALID_PATH`` for an empty or non-finite path, one in another frame, one
  of more than ``MAX_PLAN_POSES`` poses or stamped in the future,
  ``INVALID_CONTROLLER`` for a ``controller_id`` the node does not have,
  ``FAILED_TO_MAKE_PROGRESS`` when the robot has not moved ``required_movement_m`` in
  ``movement_time_allowance_s`` (Nav2's simple progress checker), ``PATIENCE_EXCEEDED`` when the
  controller has had only its safe fallback for longer than ``failure_tolerance_s`` (Nav2's
  ``failure_tolerance``), ``NO_VALID_CONTROL`` at its first fallback where that tolerance is 0
  (Nav2 then aborts at once), ``TF_ERROR`` when the robot's pose (TF or odometry) is stale for
  longer than ``failure_tolerance_s``, ``CONTROLLER_TIMED_OUT`` when the robot's map has had no
  scan for ``scan_expected_period_s`` plus ``costmap_update_timeout_s`` (Nav2's local costmap
  is not current, with an observation source's ``expected_update_rate``, and stays so for
  ``costmap_update_timeout``; a period of 0, Nav2's default, never times out);
* canceled when the client cancels: the robot gets a zero command at once;
* preempted by a new goal: the running goal is aborted (``NONE``, "preempted"), as Nav2's
  simple action server does, and the new path is followed from where the robot is. The
  progress checker runs on across preemption (Nav2's does): a behaviour tree that re-sends
  its path every second to a robot stuck against a wall gets ``FAILED_TO_MAKE_PROGRESS``.

A goal naming a ``goal_checker_id`` or ``progress_checker_id`` the server does not have is
aborted with ``INVALID_CONTROLLER`` (the nearest of Nav2's codes); an empty one means the first.
Times are the node's clock (``use_sim_time``).

An invalid goal stops the robot (a zero command, nothing followed), whether or not it
preempted one: the old path is not driven on with no goal active.

The execute callback is a coroutine that waits on a future the tick completes, so one
single-threaded executor runs the timer and the action together.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["FollowPathServer", "ProgressChecker"]


@dataclass
class ProgressChecker:
    """Nav2's simple progress checker: the robot must move ``required_movement_m`` from where it
    was last checked within ``time_allowance_s``."""

    required_movement_m: float = 0.5
    time_allowance_s: float = 10.0

    def reset(self, xy, t_s: float) -> None:
        self._xy, self._t_s = np.asarray(xy, dtype=float).copy(), t_s

    def check(self, xy, t_s: float) -> bool:
        """False when the robot has stayed within the radius for longer than the allowance."""
        if np.hypot(*(np.asarray(xy) - self._xy)) >= self.required_movement_m:
            self.reset(xy, t_s)
            return True
        return t_s - self._t_s <= self.time_allowance_s


class _Goal:
    def __init__(self, handle, continues: bool = False) -> None:
        from rclpy.task import Future

        self.handle = handle
        self.continues = continues          # it preempted a running goal: progress is checked on
        self.done = Future()
        self.started = False
        self.failing_since_s: float | None = None
        self.waited = False                 # it waited for the node's first pose (a driver started late)
        self.returned = False               # its execute callback has returned: the result has gone out


class FollowPathServer:
    """The ``follow_path`` action of ``node`` (the controller node: its ``follower``,
    ``frame_id``, ``get_logger``, ``zero_command``). ``controller_id``: the one plugin name
    this server answers to (an empty request means it)."""

    def __init__(self, node, controller_id: str, progress: ProgressChecker, failure_tolerance_s: float,
                 name: str = "follow_path", goal_checkers=("goal_checker",),
                 progress_checkers=("progress_checker",), scan_period_s: float = 0.0,
                 map_timeout_s: float = 0.3) -> None:
        from nav2_msgs.action import FollowPath
        from rclpy.action import ActionServer, CancelResponse, GoalResponse

        self.node = node
        self.FollowPath = FollowPath
        self.controller_id = controller_id
        self.goal_checkers, self.progress_checkers = tuple(goal_checkers), tuple(progress_checkers)
        self.progress = progress
        self.failure_tolerance_s = failure_tolerance_s
        self.scan_period_s, self.map_timeout_s = scan_period_s, map_timeout_s
        self._scans: tuple[int, float] | None = None     # (the map's scan count, when it last grew)
        self.enabled = True
        self.goal: _Goal | None = None
        self._GoalResponse = GoalResponse
        self.server = ActionServer(node, FollowPath, name, execute_callback=self._execute,
                                   goal_callback=self._on_goal, handle_accepted_callback=self._on_accepted,
                                   cancel_callback=lambda _handle: CancelResponse.ACCEPT)

    @property
    def active(self) -> bool:
        return self.goal is not None and self.goal.started and not self.goal.done.done()

    def destroy(self) -> None:
        self.finish("abort", self.FollowPath.Result.NONE, "the controller is shutting down")
        self.server.destroy()

    # --- the action's callbacks -----------------------------------------------------------
    def _on_goal(self, _request):
        return self._GoalResponse.ACCEPT if self.enabled else self._GoalResponse.REJECT

    def _on_accepted(self, handle) -> None:
        running = self.goal is not None and not self.goal.done.done() and self.goal.started
        if self.goal is not None and not self.goal.done.done():
            self.finish("abort", self.FollowPath.Result.NONE, "preempted by a new goal")
        self.goal = _Goal(handle, continues=running)
        handle.execute()

    async def _execute(self, handle):
        goal = self.goal if self.goal is not None and self.goal.handle is handle else None
        result = self.FollowPath.Result()
        if goal is None:                       # preempted before it ran
            handle.abort()
            result.error_msg = "preempted by a new goal"
            return result
        try:
            problem = self._start(handle.request)
        except Exception as exc:  # noqa: BLE001 - an unforeseen goal is refused, the node lives
            problem = self.FollowPath.Result.UNKNOWN, f"{type(exc).__name__}: {exc}"
        if problem:
            code, message = problem
            self.node.navigator.cancel()        # nothing is followed with no goal active
            self.node.zero_command()
            goal.done.set_result(("abort", code, message))
        outcome, code, message = await goal.done
        result.error_code, result.error_msg = int(code), message
        if outcome == "succeed":
            handle.succeed()
        elif outcome == "cancel" and handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        self.node.get_logger().info(f"follow_path: {outcome} ({code}{': ' + message if message else ''})")
        goal.returned = True
        return result

    def _start(self, request):
        """Follow the request's path; ``(code, message)`` when it cannot be."""
        codes = self.FollowPath.Result
        if request.controller_id and request.controller_id != self.controller_id:
            return codes.INVALID_CONTROLLER, f"no controller '{request.controller_id}' (this server has " \
                                             f"'{self.controller_id}')"
        for kind, asked, have in (("goal checker", request.goal_checker_id, self.goal_checkers),
                                  ("progress checker", request.progress_checker_id, self.progress_checkers)):
            if asked and asked not in have:
                return codes.INVALID_CONTROLLER, f"no {kind} '{asked}' (this server has {', '.join(have)})"
        from ddmpc.adapters.ros2.messages import MAX_PLAN_POSES, path_to_array

        path = request.path
        frame = path.header.frame_id.lstrip("/")
        if frame and frame != self.node.frame_id.lstrip("/"):
            return codes.INVALID_PATH, f"path in frame '{frame}', expected '{self.node.frame_id}'"
        if len(path.poses) > MAX_PLAN_POSES:
            return codes.INVALID_PATH, f"path.poses: at most {MAX_PLAN_POSES} poses, got {len(path.poses)}"
        problem = self.node._stamp_problem(path.header.stamp, "path", old_ok=True)
        if problem:
            return codes.INVALID_PATH, problem
        try:
            pts = path_to_array(path)
            if len(pts) >= 2:
                pts[np.isnan(pts[:, 2]), 2] = 0.0     # a zero quaternion: along a path the heading is unused
            self.node.follow(pts)
        except ValueError as exc:
            return codes.INVALID_PATH, str(exc)
        self.goal.started = True
        if not self.goal.continues:
            self.progress.reset(self.node.state[:2] if self.node.state is not None else pts[0, :2], self._now_s())
        return None

    def _now_s(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    # --- from the control tick ------------------------------------------------------------
    def _abort(self, code: int, message: str) -> None:
        self.node.navigator.cancel()
        self.node.zero_command()
        self.finish("abort", code, message)

    def _map_age_s(self, t_s: float) -> float:
        """How long the robot's map has had no scan folded in (0 without scans to expect: the
        map is then the truth, as a costmap with no observation sources is always current)."""
        navigator = self.node.navigator
        if not getattr(navigator, "sensing", False):
            return 0.0
        perceiver = navigator.perceiver          # made at the first scan (or map): none yet is no scan
        count = perceiver.scan_count if perceiver is not None else 0
        if self._scans is None or count != self._scans[0]:
            self._scans = (count, t_s)
        return t_s - self._scans[1]

    def finish(self, outcome: str, code: int, message: str = "") -> None:
        """End the running goal: ``outcome`` 'succeed', 'abort' or 'cancel'."""
        if self.goal is not None and not self.goal.done.done():
            self.goal.done.set_result((outcome, code, message))

    def owes_result(self) -> bool:
        """Whether a goal has ended (or been ended) without its result sent yet: its execute
        callback has still to run on (a goal that succeeded on the tick before a shutdown too)."""
        return self.goal is not None and self.goal.done.done() and not self.goal.returned

    def tick(self, pose, v_mps: float, pose_problem: str = "", fallback: bool = False, waiting: bool = False) -> None:
        """After the node's control step: feedback, and the goal's end when it has one.
        ``pose``: the pose the step used (None when stale: ``pose_problem`` says why);
        ``waiting``: no pose has come since activation yet (the goal waits, without failing)."""
        t = self._now_s()
        map_age_s = self._map_age_s(t)          # tracked between goals too: a map stale before one is stale
        if not self.active:
            return
        codes = self.FollowPath.Result
        goal, follower = self.goal, self.node.navigator
        if goal.handle.is_cancel_requested:
            follower.cancel()
            self.node.zero_command()
            self.finish("cancel", codes.NONE, "canceled")
            return
        if waiting:
            goal.waited = True
            return
        if goal.waited and pose is not None:
            # progress is judged from the first pose: while there was none the robot could not move
            # (under load a late driver took the whole 10 s allowance of a 0.4 m path)
            goal.waited = False
            self.progress.reset(pose[:2], t)
        # Nav2 waits for a current costmap before it computes a command, so this comes first
        if self.scan_period_s > 0 and map_age_s > self.scan_period_s + self.map_timeout_s:
            self._abort(codes.CONTROLLER_TIMED_OUT, f"the map has had no scan for {map_age_s:.2f} s (expected "
                                                    f"every {self.scan_period_s:g} s, then waited "
                                                    f"{self.map_timeout_s:g} s)")
            return
        if fallback and not pose_problem and self.failure_tolerance_s <= 0:
            # Nav2 with no failure tolerance aborts at the plugin's first failure
            self._abort(codes.NO_VALID_CONTROL, "the controller has only its safe fallback")
            return
        trouble = pose_problem or ("the controller has only its safe fallback" if fallback else "")
        if trouble:
            if goal.failing_since_s is None:
                goal.failing_since_s = t
            if t - goal.failing_since_s > self.failure_tolerance_s:
                # Nav2: a failing controller within its tolerance is patience, a lost pose is TF
                self._abort(codes.TF_ERROR if pose_problem else codes.PATIENCE_EXCEEDED,
                            trouble if pose_problem else
                            f"{trouble} for longer than {self.failure_tolerance_s:g} s (patience exceeded)")
            return
        goal.failing_since_s = None
        if follower.goal_reached:
            self.finish("succeed", codes.NONE)
            return
        if not self.progress.check(pose[:2], t):
            follower.cancel()
            self.node.zero_command()
            self.finish("abort", codes.FAILED_TO_MAKE_PROGRESS,
                        f"moved less than {self.progress.required_movement_m:g} m in "
                        f"{self.progress.time_allowance_s:g} s")
            return
        feedback = self.FollowPath.Feedback()
        mode = follower.tracking
        if mode is not None and getattr(mode, "path", None) is not None:
            remaining = max(0.0, mode.path.length_m - mode.progress_m)
        else:
            remaining = 0.0
        feedback.distance_to_goal = float(remaining)
        feedback.speed = float(v_mps) if math.isfinite(v_mps) else 0.0
        goal.handle.publish_feedback(feedback)
