"""Figures of a run. Takes a :class:`~ddmpc.sim.RunResult`, returns matplotlib Figures."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # files only: this module never opens a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ddmpc.metrics import cross_track_errors_m  # noqa: E402
from ddmpc.model import wrap_angle  # noqa: E402

__all__ = ["plot_run", "animate_run", "plot_navigation", "plot_sweep"]


def _align_zero(ax_left, ax_right, right_data) -> None:
    """Put the zero of ``ax_right`` at the height of ``ax_left``'s zero (both axes share one
    horizontal zero line), with ``right_data`` inside its limits: the zero sits high enough
    for the right axis's negative values, at least 10 % up."""
    hi_l = max(ax_left.get_ylim()[1], 1e-9)
    data = np.asarray(right_data, dtype=float)
    lo_r = min(float(np.min(data)), 0.0) if data.size else -1.0
    hi_r = max(float(np.max(data)), 1e-9) if data.size else 1.0
    z = min(max(0.1, -lo_r / (hi_r - lo_r) * 1.05), 0.5)     # zero's height, a fraction of the axis
    ax_left.set_ylim(-hi_l * z / (1 - z), hi_l)
    top = max(hi_r, -lo_r * (1 - z) / z) * 1.05
    ax_right.set_ylim(-top * z / (1 - z), top)


def plot_run(run, title: str = ""):
    """Four panels: paths, errors over time, wheel speeds against bounds, step times (the same
    quantities, with the same names, as the ``ddmpc run`` table)."""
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
        ax.plot(run.t_s, err * 100, "C1", label="tracking error (to the time-indexed reference)")
    if run.path is not None:
        ax.plot(t, cross_track_errors_m(run.states[1:, :2], run.path.xy_m) * 100, "C0", label="cross-track error")
    ax.axhline(0.0, color="0.6", lw=0.6)
    ax.set_ylabel("position error (cm)")
    ax.set_xlabel("t (s)")
    ax2 = ax.twinx()
    heading = np.degrees(wrap_angle(run.states[:-1, 2] - run.reference[:, 2]))
    ax2.plot(run.t_s, heading, "C2", lw=0.8, label="heading error (right axis)")
    ax2.set_ylabel("heading error (deg)", color="C2")
    _align_zero(ax, ax2, heading)
    handles = ax.get_legend_handles_labels()[0] + ax2.get_legend_handles_labels()[0]
    ax.legend(handles, [h.get_label() for h in handles], loc="upper right", fontsize=8)
    ax.set_title("Tracking error")

    ax = axes[1, 0]
    vmax = run.robot.max_wheel_speed_mps
    ax.plot(run.t_s, run.commands[:, 0], "C0", label="v_left command")
    ax.plot(run.t_s, run.commands[:, 1], "C3", label="v_right command")
    ax.axhline(vmax, color="k", ls=":", lw=1, label=f"bound +-{vmax:g} m/s")
    ax.axhline(-vmax, color="k", ls=":", lw=1)
    clipped = np.flatnonzero(run.clipped)
    if len(clipped):
        ax.plot(run.t_s[clipped], run.commands[clipped, 0], "kx", ms=5, label="safety clip acted")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("wheel speed (m/s)")
    ax.set_title("Wheel speeds")
    ax.legend(loc="best", fontsize=8)

    ax = axes[1, 1]
    step_ms, solve_ms = run.step_time_s * 1e3, run.solve_time_s * 1e3
    ax.plot(run.t_s, step_ms, "C4", lw=0.8, label="step time (whole tick)")
    ax.plot(run.t_s, solve_ms, "C9", lw=0.8, label="solve time (controller)")
    if run.steps:
        med, p95 = float(np.median(step_ms)), float(np.percentile(step_ms, 95))
        ax.axhline(med, color="k", ls="--", lw=1, label=f"step time median {med:.3f} ms")
        ax.axhline(p95, color="k", ls=":", lw=1, label=f"step time p95 {p95:.3f} ms")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("time per control step (ms)")
    ax.set_yscale("log")
    ax.set_title("Step time")
    ax.legend(loc="upper right", fontsize=8)
    fig.suptitle(title or f"{run.controller} on {run.robot.name}")
    return fig


def _robot_outline(pose, radius_m: float) -> np.ndarray:
    """A circle of the body with a line from its centre to the front: heading is visible."""
    ang = np.linspace(0, 2 * math.pi, 40)
    circle = np.column_stack([np.cos(ang), np.sin(ang)]) * radius_m + pose[:2]
    nose = pose[:2] + 1.6 * radius_m * np.array([math.cos(pose[2]), math.sin(pose[2])])
    return np.vstack([circle, pose[:2], nose])


def _figure_for_extent(x0, x1, y0, y1, width_in: float = 8.0, extra_h_in: float = 1.2):
    """A figure whose axes fit the extent's aspect ratio (no wide white margins)."""
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    height = min(max(width_in * aspect, 3.0), 11.0)
    width = width_in if width_in * aspect <= 11.0 else max(11.0 / aspect, 3.5)
    return plt.subplots(figsize=(width, height + extra_h_in), constrained_layout=True)


def _draw_map(ax, grid) -> None:
    from matplotlib.patches import Circle, Rectangle

    x0, x1, y0, y1 = grid.extent_m
    ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ec="k", lw=1))
    if grid.circles is not None:
        for cx, cy, r in grid.circles:
            ax.add_patch(Circle((cx, cy), r, color="0.3"))
    else:
        # one image, not a patch per cell: a 5 cm DynaBARN map has 12 000 wall cells, and a patch
        # each took seconds per frame of an animation
        rgba = np.zeros(grid.occupied.T.shape + (4,))
        rgba[grid.occupied.T] = (0.3, 0.3, 0.3, 1.0)
        ax.imshow(rgba, origin="lower", interpolation="nearest", extent=(x0, x1, y0, y1), zorder=1)


def animate_run(run, path: str, fps: int = 20, max_frames: int = 300, grid=None, perceiver=None,
                movers=None) -> None:
    """Write an animated GIF of the robot (body and heading), its trail and its predicted
    horizon to ``path`` (over the map ``grid`` when given). With a ``perceiver`` (a run with the
    laser) the robot's own map is drawn as it grew (black: seen obstacles, white: seen free,
    grey: unknown), the true world faint beneath it. With ``movers`` (a
    :class:`~ddmpc.planning.Movers`) the true movers are drawn where they are (red), and with a
    tracker the robot's tracks (blue circles) and where it predicts them at the horizon's end
    (an arrow). The title gives the simulated time and the playback speed; the view holds the
    whole run, its reference and every prediction."""
    pts = [run.states[:, :2], run.predicted[np.isfinite(run.predicted[:, 0, 0])][:, :, :2].reshape(-1, 2)]
    if run.path is not None:
        pts.append(run.path.xy_m)
    pts = np.vstack([p for p in pts if len(p)])
    r = run.robot.footprint_radius_m
    pad = 2 * r + 0.05 * float(np.max(np.ptp(pts, axis=0)))
    x0, y0 = pts.min(axis=0) - pad
    x1, y1 = pts.max(axis=0) + pad
    if grid is not None:
        gx0, gx1, gy0, gy1 = grid.extent_m
        x0, x1, y0, y1 = max(x0, gx0), min(x1, gx1), max(y0, gy0), min(y1, gy1)
        if movers is not None:      # what moves comes from anywhere in the world: show all of it
            x0, x1, y0, y1 = gx0, gx1, gy0, gy1
    fig, ax = _figure_for_extent(x0, x1, y0, y1, width_in=7.0, extra_h_in=0.8)
    if grid is not None:
        _draw_map(ax, grid)
    live_image = None
    if perceiver is not None and perceiver.map_snapshots:
        live = perceiver.live
        lx0, ly0 = live.origin_m
        nx, ny = live.log_odds.shape
        live_image = ax.imshow(np.full((ny, nx), 0.8), origin="lower", cmap="gray", vmin=0, vmax=1, alpha=0.85,
                               interpolation="nearest", zorder=2,
                               extent=(lx0, lx0 + nx * live.cell_size_m, ly0, ly0 + ny * live.cell_size_m))
        snapshot_times = np.array([snap[0] for snap in perceiver.map_snapshots])
    if run.path is not None:
        ax.plot(run.path.xy_m[:, 0], run.path.xy_m[:, 1], "k--", lw=1, label="reference path")
    if run.goal is not None:
        ax.plot(*run.goal[:2], "k*", ms=12, label="goal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    mover_patches, track_artists = [], []
    if movers is not None:
        from matplotlib.patches import Circle

        for j, (cx, cy, rad) in enumerate(movers.circles_at(0.0)):
            mover_patches.append(ax.add_patch(Circle((cx, cy), rad, color="C3", alpha=0.5, zorder=4,
                                                     label="movers (true)" if j == 0 else None)))
        track_times = (np.array([snap[0] for snap in perceiver.map_snapshots])
                       if perceiver is not None and perceiver.track_snapshots else None)
        horizon_s = run.dt_s * (run.predicted.shape[1] - 1)
    trail, = ax.plot([], [], "C0", lw=1.5, label="driven", zorder=3)
    body, = ax.plot([], [], "C0", lw=2, zorder=3)
    pred, = ax.plot([], [], "C3.-", lw=1, ms=3, label="predicted horizon", zorder=3)
    # below the axes, not over the map: there it is drawn once, not redrawn with every frame
    fig.legend(loc="outside lower center", ncols=4, fontsize=8)
    stride = max(1, math.ceil(run.steps / max_frames))
    frames = list(range(0, run.steps, stride))
    speed = stride * run.dt_s * fps             # simulated seconds per second of playback

    def draw(k):
        trail.set_data(run.states[: k + 1, 0], run.states[: k + 1, 1])
        outline = _robot_outline(run.states[k], r)
        body.set_data(outline[:, 0], outline[:, 1])
        p = run.predicted[k]
        pred.set_data(p[:, 0], p[:, 1])
        ax.set_title(f"{run.controller}: t = {run.t_s[k]:5.1f} s  (playback x{speed:g})")
        if live_image is not None:
            i = max(0, int(np.searchsorted(snapshot_times, run.t_s[k], side="right")) - 1)
            _, occupied, known = perceiver.map_at(i)
            live_image.set_data(np.where(occupied, 0.0, np.where(known, 1.0, 0.8)).T)
        if mover_patches:
            for patch, (cx, cy, _) in zip(mover_patches, movers.circles_at(run.t_s[k])):
                patch.center = (cx, cy)
            for a in track_artists:
                a.remove()
            track_artists.clear()
            if track_times is not None:
                i = max(0, int(np.searchsorted(track_times, run.t_s[k], side="right")) - 1)
                for x, y, rad, vx, vy, _ in perceiver.track_snapshots[i]:
                    track_artists.append(ax.add_patch(Circle((x, y), rad, fill=False, ec="C0", lw=1.2, zorder=5)))
                    if vx or vy:
                        track_artists.append(ax.arrow(x, y, vx * horizon_s, vy * horizon_s, color="C0", lw=0.8,
                                                      head_width=0.15, length_includes_head=True, zorder=5))
        return trail, body, pred

    _save_gif(fig, ax, draw, frames, [trail, body, pred, *mover_patches, *([live_image] if live_image else [])],
              track_artists, path, fps)
    plt.close(fig)


def _save_gif(fig, ax, draw, frames, moving, added, path: str, fps: int) -> None:
    """Write the frames ``draw(k)`` makes to the GIF ``path``, blitting: the figure is laid out
    and drawn once without what moves, and each frame redraws only the artists at or above the
    lowest moving one (so the layering is the full draw's), and ``added`` (artists ``draw`` makes
    anew). A full draw per frame, as matplotlib's animation writers do (three, with its layout
    engine), took 55 s for a 17 s navigation's 167 frames here."""
    from PIL import Image

    floor = min(a.get_zorder() for a in moving)
    layered = sorted((a for a in ax.get_children() if a.get_zorder() >= floor and a is not ax.patch),
                     key=lambda a: a.get_zorder())
    for a in layered:
        a.set_animated(True)
    fig.canvas.draw()
    fig.set_layout_engine("none")            # the layout of the first draw holds for every frame
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for k in frames:
        draw(k)
        fig.canvas.restore_region(background)
        for a in sorted([*layered, *added], key=lambda a: a.get_zorder()):
            ax.draw_artist(a)
        # fast octree, undithered: a plot's few flat colours (the default median cut took 54 ms
        # a frame, more than the drawing)
        images.append(Image.fromarray(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
                      .quantize(colors=255, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE))
    images[0].save(path, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)


def plot_navigation(result, grid, title: str = ""):
    """The map, the driven path (with the footprint every second), the reference and the A*
    path drawn over it, the waypoints kept; the legend below the map, clear of the start."""
    from matplotlib.patches import Circle

    x0, x1, y0, y1 = grid.extent_m
    fig, ax = _figure_for_extent(x0, x1, y0, y1, width_in=7.0, extra_h_in=1.8)
    _draw_map(ax, grid)
    plan, run = result.plan, result.run
    colour = "C3" if run.collided else "C0"
    every = max(1, int(round(1.0 / run.dt_s)))
    r = run.robot.footprint_radius_m
    for k in range(0, len(run.states), every):
        ax.add_patch(Circle(run.states[k, :2], r, fill=False, ec=colour, lw=0.5, alpha=0.35, zorder=2))
    ax.plot(run.states[:, 0], run.states[:, 1], color=colour, lw=3, alpha=0.45, zorder=2,
            label="driven" + (" (collided)" if run.collided else "") + f", footprint every {every * run.dt_s:g} s")
    ax.plot(plan.path.xy_m[:, 0], plan.path.xy_m[:, 1], color="C1", lw=1.2, zorder=3, label="reference")
    ax.plot(plan.vertices[:, 0], plan.vertices[:, 1], "k--", lw=0.9, zorder=4, label="planned path (A*)")
    ax.plot(plan.waypoints[:, 0], plan.waypoints[:, 1], "o", color="C2", ms=3, zorder=5, label="waypoints kept")
    ax.plot(*run.states[0, :2], "o", color="C0", ms=8, zorder=6, label="start")
    ax.plot(*plan.vertices[-1], "*", color="k", ms=14, zorder=6, label="goal")
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    m = result.metrics
    status = "success" if m["success"] else ("collision" if m["collided"] else "timeout")
    ax.set_title(title or f"{m['controller']}, hacks: {'+'.join(m['hacks']) or 'none'} - {status}, "
                          f"{m['steps'] * run.dt_s:.1f} s")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize=8)
    return fig


def plot_sensing(result, grid, title: str = ""):
    """Navigation from the laser: the true world (with the obstacles no map showed) and the
    driven path on the left; the robot's map at the end (obstacles black, unknown grey), every
    route it planned, and the scan at a few instants on the right."""
    from matplotlib.patches import Circle

    x0, x1, y0, y1 = grid.extent_m
    aspect = (x1 - x0) / max(y1 - y0, 1e-9)
    fig, axes = plt.subplots(1, 2, figsize=(11.0, max(3.5, 5.5 / max(aspect, 0.4)) + 1.0),
                             constrained_layout=True, sharex=True, sharey=True)
    run, live = result.run, result.perceiver.live
    colour = "C3" if run.collided else "C0"
    ax = axes[0]
    _draw_map(ax, grid)
    for cx, cy, r in result.extra_obstacles:
        ax.add_patch(Circle((cx, cy), r, color="C3", alpha=0.8, label="not in any map"))
    ax.plot(run.states[:, 0], run.states[:, 1], color=colour, lw=2.5, alpha=0.6, label="driven")
    ax.set_title("the true world")
    ax = axes[1]
    lx0, ly0 = live.origin_m
    shown = np.where(live.occupied, 0.0, np.where(live.known, 1.0, 0.8))
    ax.imshow(shown.T, origin="lower", cmap="gray", vmin=0, vmax=1, interpolation="nearest",
              extent=(lx0, lx0 + shown.shape[0] * live.cell_size_m, ly0, ly0 + shown.shape[1] * live.cell_size_m))
    for k, plan in enumerate(result.plans):
        ax.plot(plan.path.xy_m[:, 0], plan.path.xy_m[:, 1], color="C1", lw=0.8, alpha=0.3 + 0.7 * (k == 0),
                label="routes planned" if k == 1 else ("first route" if k == 0 else None))
    scans = result.perceiver.scans
    for n, k in enumerate(np.linspace(0, len(scans) - 1, min(4, len(scans))).astype(int)):
        pts = scans[k].points()
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color=f"C{n + 4}", label=f"scan at {scans[k].time_s:.1f} s")
        ax.plot(*scans[k].pose[:2], "o", color=f"C{n + 4}", ms=5)
    ax.plot(run.states[:, 0], run.states[:, 1], color=colour, lw=1.5, alpha=0.8)
    m = result.metrics
    ax.set_title(f"the robot's map at the end ({m['replans']} re-plans)")
    for a in axes:
        a.set_xlim(x0, x1)
        a.set_ylim(y0, y1)
        a.set_aspect("equal")
        a.set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    status = "success" if m["success"] else ("collision" if m["collided"] else "timeout")
    fig.suptitle(title or f"{m['controller']} with the {m['sensing']['laser']} laser - {status}, "
                          f"{m['steps'] * run.dt_s:.1f} s")
    handles, labels = [], []
    for a in axes:
        for h, lab in zip(*a.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=4, fontsize=8)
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


def plot_study(summary: list[dict], params: list[str], title: str = ""):
    """A study's measures: one panel per measure against the varied value (log axis for the
    weight scales), or a heat map per measure for two settings."""
    from ddmpc.evaluation.study import MEASURES

    cols = list(MEASURES)
    ncols = 3
    nrows = math.ceil(len(cols) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.2 * ncols, 3.2 * nrows), constrained_layout=True)
    axes = np.atleast_1d(axes).ravel()
    if len(params) == 1:
        p = params[0]
        x = np.array([r[p] for r in summary], dtype=float)
        for ax, col in zip(axes, cols):
            ax.plot(x, [r[col] for r in summary], "o-")
            if p in ("w4", "w3", "r"):
                ax.set_xscale("log")
            ax.set_xlabel(p)
            ax.ticklabel_format(axis="y", useOffset=False)      # a flat measure reads as its value
            ax.set_title(MEASURES[col], fontsize=9)
            ax.grid(alpha=0.3)
    else:
        a, b = params
        xs = sorted({r[a] for r in summary})
        ys = sorted({r[b] for r in summary})
        for ax, col in zip(axes, cols):
            grid = np.full((len(ys), len(xs)), np.nan)
            for r in summary:
                grid[ys.index(r[b]), xs.index(r[a])] = r[col]
            im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
            ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs], fontsize=7)
            ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys], fontsize=7)
            ax.set_xlabel(a)
            ax.set_ylabel(b)
            ax.set_title(MEASURES[col], fontsize=9)
            fig.colorbar(im, ax=ax, shrink=0.8)
    for ax in axes[len(cols):]:
        ax.set_visible(False)
    fig.suptitle(title)
    return fig
