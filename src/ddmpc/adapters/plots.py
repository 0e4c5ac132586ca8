"""Figures of a run. Takes a :class:`~ddmpc.sim.RunResult`, returns matplotlib Figures."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # files only: this module never opens a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402

from ddmpc.metrics import cross_track_errors_m  # noqa: E402
from ddmpc.model import wrap_angle  # noqa: E402

__all__ = ["plot_run", "animate_run", "plot_navigation", "plot_sweep"]


def plot_run(run, title: str = ""):
    """Four panels: paths, errors over time, wheel speeds against bounds, solve time."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5), constrained_layout=True)
    ax = axes[0, 0]
    if run.path is not None:
        ax.plot(run.path.xy_m[:, 0], run.path.xy_m[:, 1], "k--", lw=1.2, label="reference path")
    if run.goal is not None:
        ax.plot(*run.goal[:2], "k*", ms=14, label="goal")
    ax.plot(run.states[:, 0], run.states[:, 1], "C0", lw=1.8, label="driven")
    ax.plot(*run.states[0, :2], "C0o", label="start")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Path")
    ax.legend(loc="best", fontsize=8)

    ax = axes[0, 1]
    t = run.t_s + run.dt_s
    if run.reference_time is not None:
        err = np.hypot(*(run.states[:-1, :2] - run.reference_time[:, :2]).T)
        ax.plot(run.t_s, err * 100, "C1", label="position error to time-indexed reference")
    if run.path is not None:
        ax.plot(t, cross_track_errors_m(run.states[1:, :2], run.path.xy_m) * 100, "C0", label="cross-track error")
    ax.set_ylabel("error (cm)")
    ax.set_xlabel("t (s)")
    ax2 = ax.twinx()
    ax2.plot(run.t_s, np.degrees(wrap_angle(run.states[:-1, 2] - run.reference[:, 2])), "C2", lw=0.8,
             label="heading error")
    ax2.set_ylabel("heading error (deg)", color="C2")
    ax.set_title("Tracking error")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[1, 0]
    vmax = run.robot.max_wheel_speed_mps
    ax.plot(run.t_s, run.commands[:, 0], "C0", label="v_left command")
    ax.plot(run.t_s, run.commands[:, 1], "C3", label="v_right command")
    ax.axhline(vmax, color="k", ls=":", lw=1, label=f"bound +-{vmax:g} m/s")
    ax.axhline(-vmax, color="k", ls=":", lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wheel speed (m/s)")
    ax.set_title("Wheel speeds")
    ax.legend(loc="best", fontsize=8)

    ax = axes[1, 1]
    ax.plot(run.t_s, run.solve_time_s * 1e3, "C4", lw=0.8)
    med = float(np.median(run.solve_time_s) * 1e3) if run.steps else 0.0
    ax.axhline(med, color="k", ls="--", lw=1, label=f"median {med:.3f} ms")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("controller step (ms)")
    ax.set_yscale("log")
    ax.set_title("Solve time per step")
    ax.legend(loc="best", fontsize=8)
    fig.suptitle(title or f"{run.controller} on {run.robot.name}")
    return fig


def _robot_outline(pose, radius_m: float) -> np.ndarray:
    ang = np.linspace(0, 2 * math.pi, 40)
    circle = np.column_stack([np.cos(ang), np.sin(ang)]) * radius_m + pose[:2]
    nose = pose[:2] + radius_m * np.array([math.cos(pose[2]), math.sin(pose[2])])
    return np.vstack([circle, pose[:2], nose])


def _draw_map(ax, grid) -> None:
    from matplotlib.patches import Circle, Rectangle

    x0, x1, y0, y1 = grid.extent_m
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=1))
    if grid.circles is not None:
        for cx, cy, r in grid.circles:
            ax.add_patch(Circle((cx, cy), r, color="0.3"))
    else:
        for i, j in np.argwhere(grid.occupied):
            ax.add_patch(Rectangle(grid.origin_m + np.array([i, j]) * grid.cell_size_m, grid.cell_size_m,
                                   grid.cell_size_m, color="0.3"))


def animate_run(run, path: str, fps: int = 20, max_frames: int = 300, grid=None) -> None:
    """Write an animated GIF of the robot, its trail and its predicted horizon to ``path``
    (over the map ``grid`` when given)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    if grid is not None:
        _draw_map(ax, grid)
    if run.path is not None:
        ax.plot(run.path.xy_m[:, 0], run.path.xy_m[:, 1], "k--", lw=1)
    if run.goal is not None:
        ax.plot(*run.goal[:2], "k*", ms=12)
    pad = 0.3
    ax.set_xlim(run.states[:, 0].min() - pad, run.states[:, 0].max() + pad)
    ax.set_ylim(run.states[:, 1].min() - pad, run.states[:, 1].max() + pad)
    ax.set_aspect("equal")
    trail, = ax.plot([], [], "C0", lw=1.5)
    body, = ax.plot([], [], "C0", lw=2)
    pred, = ax.plot([], [], "C3.-", lw=1, ms=3, label="predicted horizon")
    ax.legend(loc="upper right", fontsize=8)
    stride = max(1, math.ceil(run.steps / max_frames))
    frames = list(range(0, run.steps, stride))
    r = run.robot.footprint_radius_m

    def draw(k):
        trail.set_data(run.states[: k + 1, 0], run.states[: k + 1, 1])
        outline = _robot_outline(run.states[k], r)
        body.set_data(outline[:, 0], outline[:, 1])
        p = run.predicted[k]
        pred.set_data(p[:, 0], p[:, 1])
        ax.set_title(f"t = {run.t_s[k]:.1f} s")
        return trail, body, pred

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    anim.save(path, writer=animation.PillowWriter(fps=fps))
    plt.close(fig)


def plot_navigation(result, grid, title: str = ""):
    """The map, the planned path, the waypoints kept, the reference and the driven path."""
    fig, ax = plt.subplots(figsize=(8, 8), constrained_layout=True)
    x0, x1, y0, y1 = grid.extent_m
    _draw_map(ax, grid)
    plan, run = result.plan, result.run
    ax.plot(plan.vertices[:, 0], plan.vertices[:, 1], "k--", lw=1, label="planned path (A*)")
    ax.plot(plan.waypoints[:, 0], plan.waypoints[:, 1], "o", color="C2", ms=3, label="waypoints kept")
    ax.plot(plan.path.xy_m[:, 0], plan.path.xy_m[:, 1], color="C1", lw=1, label="reference")
    colour = "C3" if run.collided else "C0"
    ax.plot(run.states[:, 0], run.states[:, 1], color=colour, lw=2,
            label="driven" + (" (collided)" if run.collided else ""))
    ax.plot(*run.states[0, :2], "o", color="C0", ms=8, label="start")
    ax.plot(*plan.vertices[-1], "*", color="k", ms=14, label="goal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    m = result.metrics
    status = "success" if m["success"] else ("collision" if m["collided"] else "timeout")
    ax.set_title(title or f"{m['controller']}, hacks: {'+'.join(m['hacks']) or 'none'} - {status}, "
                          f"{m['steps'] * run.dt_s:.1f} s")
    ax.legend(loc="upper left", fontsize=8)
    return fig


def plot_sweep(rows):
    """Box plots of the RMS cross-track error per scenario and controller."""
    groups: dict = {}
    for r in rows:
        groups.setdefault(f"{r['scenario']}\n{r['controller']}", []).append(100 * r.get("rms_cross_track_error_m", np.nan))
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(groups)), 4.5), constrained_layout=True)
    ax.boxplot(list(groups.values()), tick_labels=list(groups.keys()))
    ax.set_ylabel("RMS cross-track error (cm)")
    ax.set_title(f"Monte Carlo sweep ({len(rows)} runs)")
    return fig
