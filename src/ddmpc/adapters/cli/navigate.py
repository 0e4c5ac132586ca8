"""``ddmpc navigate``: plan and drive through a map, known or seen with a laser, and report it."""

from __future__ import annotations

import argparse
import json

from ddmpc.adapters.cli.options import (
    ROBOT_NAMES,
    _ensure_parent,
    _flag_error,
    _float_in,
    _floats,
    _int_in,
    _json_ready,
    _latency_config,
    _latency_options,
    _live_options,
    _live_view,
    _positive_float,
    _positive_int,
    _seconds_in,
    _seed,
    _write,
)
from ddmpc.config import ConfigError


def add_parser(sub) -> None:
    nav = sub.add_parser("navigate", help="plan and drive through a map (ASCII, PNG, .npy, BARN or DynaBARN JSON)")
    nav.add_argument("--map", required=True, metavar="FILE", help="map file")
    nav.add_argument("--world", type=_seed, help="world index of a BARN-format or DynaBARN file")
    nav.add_argument("--cell-size", type=_float_in(0.01, 100.0), default=1.0, metavar="M",
                     help="cell size of ASCII/PNG/.npy maps (m, default 1)")
    nav.add_argument("--start", type=_floats(3), metavar="X,Y,THETA", help="start pose (default: the map's)")
    nav.add_argument("--goal", type=_floats(2), metavar="X,Y", help="goal position (default: the map's)")
    nav.add_argument("--robot", choices=list(ROBOT_NAMES),
                     help="robot preset (default: the world file's, else jackal for BARN, burger for the rest)")
    nav.add_argument("--controller", default="nmpc-rti", choices=["nmpc-rti", "nmpc-ms", "lmpc", "pure-pursuit"])
    nav.add_argument("--hacks", default="all", metavar="LIST|all|none",
                     help="comma list of resolution, corrective, adaptive (default all)")
    nav.add_argument("--no-obstacle-avoidance", action="store_true", help="drop the MPC's obstacle constraints")
    nav.add_argument("--sensing", default="none", choices=["none", "lidar"],
                     help="none: the map is known (default); lidar: the robot sees with a laser and maps online")
    nav.add_argument("--lidar", default=None, choices=["jackal", "burger", "waffle"],
                     help="laser preset (default: the robot's own; naming another robot's is a deliberate mismatch)")
    nav.add_argument("--lidar-range", type=_float_in(0.2, 1000.0), metavar="M", help="laser maximum range (m)")
    nav.add_argument("--lidar-beams", type=_int_in(2, 20_000), metavar="N", help="laser beams")
    nav.add_argument("--lidar-fov", type=_float_in(1.0, 360.0), metavar="DEG", help="laser field of view (degrees)")
    nav.add_argument("--lidar-rate", type=_float_in(0.1, 1000.0), metavar="HZ", help="scans per second")
    nav.add_argument("--prior-map", metavar="FILE", help="with --sensing lidar: the map the robot starts with "
                     "(any --map format; default none, the world is unknown and planned as free)")
    nav.add_argument("--add-obstacle", type=_floats(3), action="append", default=[], metavar="X,Y,R",
                     help="a cylinder in the true world only (no map shows it); repeatable")
    nav.add_argument("--add-mover", type=_floats(5), action="append", default=[], metavar="X,Y,VX,VY,R",
                     help="a cylinder moving at constant velocity in the true world (m, m/s, m); repeatable")
    nav.add_argument("--tracking", action=argparse.BooleanOptionalAction, default=None,
                     help="with --sensing lidar: track what moves from the scans and predict it in the MPC "
                          "(default: on in a world with movers, off in a static one; --no-tracking: the ablation)")
    nav.add_argument("--no-replan", action="store_true", help="with --sensing lidar: never re-plan (ablation)")
    nav.add_argument("--plant", default="kinematic", choices=["kinematic", "mujoco"],
                     help="simulated robot: kinematic, or MuJoCo physics (the Jackal skid-steers; obstacles are solid)")
    nav.add_argument("--render", metavar="FILE.gif", help="with --plant mujoco: a 3-D rendered GIF of the run "
                     "(robot, laser rays, obstacles, route)")
    nav.add_argument("--dt", type=_positive_float, help="control period (s)")
    nav.add_argument("--horizon", type=_positive_int, help="prediction horizon N (default: the task's, 20)")
    nav.add_argument("--time-limit", type=_positive_float, help="give up after this long (s)")
    nav.add_argument("--seed", type=_seed, default=0)
    _latency_options(nav, "measured")
    nav.add_argument("--command-delay", type=_seconds_in(0.0, 1.0), metavar="S",
                     help="plan each command from where the robot will be S s after its pose (the computation plus "
                          "a drive's own delay; 0: from the pose itself); default: the latency the stack can know "
                          "(--latency-s, or the median of its ticks' measured computation)")
    nav.add_argument("--mover-lookahead", type=_seconds_in(0.0, 10.0), metavar="S",
                     help="with --tracking: cap the reference speed so that the route stays clear of the tracked "
                          "movers' predicted paths S s ahead (0: no cap; default 3)")
    nav.add_argument("--max-turn-rate", type=_float_in(0.01, 100.0), metavar="RAD_S",
                     help="hold the controller's turn rate to this (rad/s), below the robot's own; with --plant "
                          "mujoco a skid-steer turns at most 2 whatever this says (its wheels slip more the faster "
                          "it turns)")
    nav.add_argument("--max-reverse-speed", type=_float_in(0.01, 50.0), metavar="M_S",
                     help="hold the controller's speed backwards to this (m/s), below the robot's own (where its laser does "
                          "not see behind it)")
    nav.add_argument("--localisation", default="odometry", choices=["odometry", "truth"],
                     help="the pose the robot navigates on: odometry (wheel encoders and a gyro, drifting, as a real "
                          "robot's; default) or truth (the simulator's pose, which no robot has)")
    nav.add_argument("--plot", metavar="FILE")
    nav.add_argument("--animate", metavar="FILE")
    nav.add_argument("--bag", metavar="FILE.mcap", help="write the run as a ROS 2 bag with /tf, the footprint and "
                     "the obstacles as markers, and the movers and the robot's tracks (needs the 'bags' extra)")
    _live_options(nav)
    nav.add_argument("--json", metavar="FILE", help="write the metrics as JSON ('-' for stdout)")
    nav.add_argument("--quiet", action="store_true")


def run(args) -> int:
    import dataclasses

    import numpy as np

    from ddmpc.model import preset
    from ddmpc.navigation import navigate, parse_hacks
    from ddmpc.navigation.tasks import moving_world_fields, task_config
    from ddmpc.planning import BarnWorld, MapError, PlanningError, load_map
    from ddmpc.sim import PlantConfig

    try:
        loaded = load_map(args.map, cell_size_m=args.cell_size, world=args.world, option="--map")
        hacks = parse_hacks(args.hacks, "--hacks")
    except (MapError, ValueError) as exc:
        raise ConfigError(str(exc)) from None
    barn = isinstance(loaded, BarnWorld)
    grid = loaded.grid if barn else loaded
    try:
        robot = preset(args.robot or (loaded.robot if barn else None) or ("jackal" if barn else "burger"))
    except ValueError as exc:       # a world file naming a robot there is no preset of
        raise ConfigError(f"--map: {exc}") from None
    if args.start is not None:
        start = np.array(args.start)
    elif barn:
        start = loaded.start_pose
    elif grid.start_cell is not None:
        start = np.array([*grid.cell_center(grid.start_cell), 0.0])
    else:
        raise ConfigError("--start: required, the map marks no start cell 'S'")
    if args.goal is not None:
        goal = np.array(args.goal)
    elif barn:
        goal = loaded.goal_xy
    elif grid.goal_cell is not None:
        goal = grid.cell_center(grid.goal_cell)
    else:
        raise ConfigError("--goal: required, the map marks no goal cell 'G'")
    sensing, prior, extra = _sensing_options(args, robot, grid, start, goal)
    movers = _movers(args, loaded.movers if barn else None)
    tracking = args.tracking if args.tracking is not None else (movers is not None and sensing.enabled)
    if tracking and not sensing.enabled:
        raise ConfigError("--tracking: needs the laser (--sensing lidar)")
    sensing = dataclasses.replace(sensing, tracking=tracking)
    if args.dt is not None and args.dt > 1.0:
        raise ConfigError(f"--dt: must be in (0, 1] s for navigation, got {args.dt:g}")
    if args.time_limit is not None and not 0.5 <= args.time_limit <= 1e5:
        raise ConfigError(f"--time-limit: must be in [0.5, 1e5] s, got {args.time_limit:g}")
    fields = {"controller": args.controller, "hacks": hacks, "sensing": sensing,
              "obstacle_avoidance": not args.no_obstacle_avoidance, "plant": PlantConfig(model=args.plant),
              "latency": _latency_config(args), "localisation": args.localisation}
    if movers is not None:         # a world that moves: a horizon to see a mover coming (DynaBARN's for the Jackal)
        fields.update(moving_world_fields(robot))
    if args.command_delay is not None:
        fields["command_delay_s"] = args.command_delay
    if args.mover_lookahead is not None:
        fields["mover_lookahead_s"] = args.mover_lookahead
    if args.max_turn_rate is not None:
        fields["model_max_turn_rate_radps"] = args.max_turn_rate
    if args.max_reverse_speed is not None:
        fields["max_reverse_speed_mps"] = args.max_reverse_speed
    if args.dt:
        fields["dt_s"] = args.dt
    if args.horizon is not None:        # else the task's (NavConfig's) default, not a second copy of it
        fields["horizon"] = args.horizon
    if barn:
        fields.update(goal_tolerance_m=loaded.goal_tolerance_m, time_limit_s=loaded.time_limit_s)
    if args.time_limit:
        fields["time_limit_s"] = args.time_limit
    # before anything imports mujoco (the physics set-up measures the robot in it): the render's
    # GL backend must be chosen first
    render = _physics_render(args)
    try:      # the task's set-up (BARN's, or a map file's), the bench's on the physics plant too
        cfg = task_config("barn" if barn else "default", robot, **fields)
    except ValueError as exc:
        raise ConfigError(_flag_error(exc)) from None
    optimal = float(np.sum(np.hypot(*np.diff(loaded.path_xy, axis=0).T))) if barn else None
    live = _live_view(args, cfg.dt_s, grid=grid if not sensing.enabled else None)
    observers = [o for o in (live, render) if o is not None]
    try:
        result = navigate(grid, start, goal, robot, cfg, seed=args.seed, optimal_path_m=optimal, prior=prior,
                          extra_obstacles=extra, observer=_Observers(observers) if observers else None,
                          movers=movers)
    except (PlanningError, ValueError) as exc:   # ValueError: a bound of the loop, naming its field
        raise ConfigError(_flag_error(exc)) from None
    finally:
        if live is not None:
            live.close()
    metrics = result.metrics
    if not args.quiet:
        rows = [("map", args.map + (f" world {args.world}" if barn else "")), ("robot", robot.name),
                ("controller", args.controller), ("hacks", "+".join(hacks) or "none"),
                ("sensing", args.sensing if not sensing.enabled else
                 f"lidar ({sensing.laser.name}, {sensing.laser.beams} beams, {sensing.laser.range_max_m:g} m, "
                 f"{sensing.laser.rate_hz:g} Hz), {'prior map' if prior is not None else 'no map'}, "
                 f"{metrics['replans']} re-plans"),
                ("plant", args.plant),
                ("result", "success" if metrics["success"] else ("COLLISION" if metrics["collided"] else
                                                                  "off the goal" if metrics["off_goal"] else "timeout")),
                ("localisation", f"{metrics['localisation']}"
                 f"{' on the map' if metrics['map_localisation'] else ''}, odometry drift "
                 f"{metrics['odometry_drift_m'] * 100:.1f} cm over {metrics['odometry_distance_m']:.1f} m, pose error "
                 f"{metrics['pose_error_m'] * 100:.1f} cm, truly {metrics['goal_error_m']:.2f} m from the goal"),
                ("time", f"{metrics['steps'] * cfg.dt_s:.2f} s"),
                ("path length", f"{metrics['path_length_m']:.2f} m"),
                ("RMS cross-track (to plan)", f"{metrics['rms_cross_track_error_m'] * 100:.2f} cm"),
                ("min clearance", f"{metrics['min_clearance_m'] * 100:.1f} cm"),
                ("RMS angular jerk", f"{metrics['rms_angular_jerk']:.2f} rad/s^3"),
                ("step time median", f"{metrics['step_time_ms']['median']:.3f} ms"),
                ("latency median/p95/max", "{median:.1f} / {p95:.1f} / {max:.1f} ms ({0})".format(
                    metrics["latency"], **metrics["latency_ms"]))]
        if metrics.get("contact"):
            c = metrics["contact"]
            rows.append(("contact", f"{c['obstacle']} at ({c['x_m']:.2f}, {c['y_m']:.2f}) m, t = {c['time_s']:.2f} s"))
        if "barn_score" in metrics:
            rows.append(("BARN score", f"{metrics['barn_score']:.3f}"))
        if "movers" in metrics:
            mv = metrics["movers"]
            text = f"{mv['count']} (mean {mv['mean_speed_mps']:.2f} m/s), tracking {'on' if mv['tracking'] else 'off'}"
            if mv["tracking"] and mv["position_error_m"]["median"] is not None:
                text += (f"; track error median {mv['position_error_m']['median'] * 100:.1f} cm, "
                         f"{mv['velocity_error_mps']['median']:.2f} m/s")
            rows.append(("movers", text))
        width = max(len(r[0]) for r in rows)
        for label, value in rows:
            print(f"  {label:<{width}}  {value}")
    if args.json:
        text = json.dumps(_json_ready(metrics), indent=2, allow_nan=False)
        print(text) if args.json == "-" else _write(args.json, text)
    if args.plot:
        from ddmpc.adapters.plots import plot_navigation, plot_sensing

        _ensure_parent(args.plot)
        figure = plot_sensing(result, grid) if result.perceiver is not None else plot_navigation(result, grid)
        figure.savefig(args.plot, dpi=120)
    if args.animate:
        from ddmpc.adapters.plots import animate_run

        _ensure_parent(args.animate)
        animate_run(dataclasses.replace(result.run, path=result.plan.path), args.animate, grid=grid,
                    perceiver=result.perceiver, movers=result.movers)
    if render is not None:
        _ensure_parent(args.render)
        render.save(args.render)
    if args.bag:
        from ddmpc.adapters.bag import write_run_bag

        _ensure_parent(args.bag)
        known = grid.circles if grid.circles is not None else grid.obstacle_circles()
        pc = result.perceiver
        tracks = ([(snap[0], rows) for snap, rows in zip(pc.map_snapshots, pc.track_snapshots)]
                  if pc is not None and pc.track_snapshots else None)
        write_run_bag(dataclasses.replace(result.run, path=result.plan.path), args.bag, footprint=cfg.footprint,
                      obstacles=np.vstack([known, result.extra_obstacles]), movers=result.movers, tracks=tracks)
    return 0


class _Observers:
    """Several navigation observers as one (the live view and the 3-D render)."""

    def __init__(self, observers) -> None:
        self.observers = list(observers)

    def start(self, context: dict) -> None:
        for o in self.observers:
            o.start(context)

    def step(self, t_s: float, info: dict) -> None:
        for o in self.observers:
            o.step(t_s, info)


def _physics_render(args):
    """The 3-D render of ``--render`` (None without it); it needs ``--plant mujoco``."""
    if not args.render:
        return None
    if args.plant != "mujoco":
        raise ConfigError("--render: needs the physics plant (--plant mujoco)")
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")   # must precede the first import of mujoco
    from ddmpc.adapters.render3d import PhysicsRender

    return PhysicsRender()


def _movers(args, world_movers):
    """The true world's movers: the file's (DynaBARN's) and ``--add-mover``'s; None if nothing moves."""
    from ddmpc.planning import Movers, parse_mover

    try:
        rows = [parse_mover(",".join(map(str, v)), "--add-mover") for v in args.add_mover]
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    movers = world_movers if world_movers is not None else Movers.none()
    if rows:
        movers = movers.merged(Movers.constant_velocity(rows))
    return movers if len(movers) else None


def _sensing_options(args, robot, grid, start, goal):
    """``(SensingConfig, prior map or None, added obstacles (k, 3))`` from the navigate options."""
    from ddmpc.navigation import SensingConfig
    from ddmpc.navigation.sensing import added_obstacles
    from ddmpc.perception import laser_from_options
    from ddmpc.planning import BarnWorld, load_map

    try:
        extra = added_obstacles(args.add_obstacle, grid.extent_m, (("start", start), ("goal", goal)), name="--add-obstacle")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    lidar_opts = (args.lidar, args.lidar_range, args.lidar_beams, args.lidar_fov, args.lidar_rate, args.prior_map)
    if args.sensing == "none":
        if any(o is not None for o in lidar_opts) or args.no_replan:
            raise ConfigError("--sensing: the --lidar* options, --prior-map and --no-replan need --sensing lidar")
        return SensingConfig(), None, extra
    if args.lidar is None and robot.laser is None:
        raise ConfigError(f"--lidar: the {robot.name} has no laser of its own; name one")
    try:
        # the robot's own laser; --lidar naming another robot's is the explicit choice of a mismatch
        laser = laser_from_options(args.lidar or robot.laser, args.lidar_range, args.lidar_beams, args.lidar_fov,
                                   args.lidar_rate)
        prior = None
        if args.prior_map is not None:
            loaded = load_map(args.prior_map, cell_size_m=args.cell_size, world=args.world, unknown_occupied=False,
                              option="--prior-map")
            prior = loaded.grid if isinstance(loaded, BarnWorld) else loaded
    except ValueError as exc:     # MapError included
        raise ConfigError(str(exc)) from None
    return (SensingConfig(mode="lidar", laser=laser, other_laser=args.lidar is not None, replan=not args.no_replan),
            prior, extra)
