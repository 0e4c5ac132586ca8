"""How to navigate: the typed configuration of the navigation stack, its bounds, and the
set-ups derived from it (physics, sensed-map planning, the controller's spec).

One table of defaults: every front end (the ``navigate`` command, scenario files, the ROS 2
parameters, the benchmarks) starts from :class:`NavConfig` and maps its own names onto its
fields; errors name the field (``navigation.horizon``), and a front end may rename it.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

from ddmpc.control.weights import MpcWeights
from ddmpc.model import RobotParams
from ddmpc.navigation.footprint import Footprint
from ddmpc.navigation.sensing import SensingConfig
from ddmpc.sim.latency import LatencyConfig
from ddmpc.sim.odometry import LOCALISATIONS
from ddmpc.sim.plant import PlantConfig

__all__ = ["HACKS", "RESOLUTION_FORMS", "NAV_CONTROLLERS", "HORIZON_BOUNDS", "NavConfig", "parse_hacks",
           "controller_spec", "for_physics", "sensed_planning", "PHYSICS_MARGIN_M", "MAX_COMMAND_DELAY_S",
           "footprint_of"]

HACKS = ("resolution", "corrective", "adaptive")
#: how the 'resolution' hack acts (:attr:`NavConfig.resolution_form`)
RESOLUTION_FORMS = ("waypoints", "profile")
NAV_CONTROLLERS = ("nmpc-rti", "nmpc-ms", "lmpc", "pure-pursuit")
#: the prediction horizon's bounds (steps), for every front end
HORIZON_BOUNDS = (1, 200)



def parse_hacks(text: str, name: str = "navigation.hacks") -> tuple[str, ...]:
    """``'all'``, ``'none'`` or a comma list of :data:`HACKS`; errors name ``name`` (a front
    end passes its own: the CLI's option, the ROS parameter)."""
    text = text.strip().lower()
    if text == "all":
        return HACKS
    if text in ("none", ""):
        return ()
    names = tuple(h.strip() for h in text.split(","))
    for h in names:
        if h not in HACKS:
            raise ValueError(f"{name}: unknown hack {h!r}; allowed: {', '.join(HACKS)}, all, none")
    return names


#: the longest delay the stack plans ahead for (s): a command waiting longer is a fault, not a delay
MAX_COMMAND_DELAY_S = 1.0

@dataclass(frozen=True)
class NavConfig:
    """How to navigate. Speeds default to fractions of the robot's top speed."""

    controller: str = "nmpc-rti"
    horizon: int = 20
    dt_s: float = 0.1
    hacks: tuple[str, ...] = HACKS
    cruise_fraction: float = 0.5          #: constant reference speed without 'resolution' (x v_max)
    straight_fraction: float = 0.9        #: speed on straights with 'resolution'
    corner_fraction: float = 0.3          #: speed at corners with 'resolution'
    accel_fraction: float = 0.25          #: reference acceleration (x the wheel acceleration limit)
    uniform_spacing_m: float = 0.25
    dense_spacing_m: float = 0.1
    sparse_spacing_m: float = 0.5
    turn_zone_m: float = 0.6
    #: how 'resolution' acts: 'waypoints' (the MPC tracks the kept waypoints: a stage's position
    #: weight is full at a waypoint and falls to ``free_waypoint_weight`` between sparse ones; the
    #: speed profile below as well) or 'profile' (only the speed profile: fast straights, slow turns;
    #: the same runs as 'waypoints' with a free weight of 1)
    resolution_form: str = "waypoints"
    #: 'waypoints' form: the position weight between waypoints (x the full one). 0.5: at 0.1 the
    #: robot stalled in one more BARN world with the laser (134, after a re-plan), at 0.5 as in
    #: 'profile' (149/150 both, score 0.465 both; Sood: the same or slightly lower jerk)
    free_waypoint_weight: float = 0.5
    corner_depth_m: float = 0.124         #: deepest cut of a corrective arc inside its corner (0.3 m radius at 90 deg)
    corner_radius_m: float = 2.0          #: largest arc radius of a corrective turn
    turn_rate_fraction: float = 0.5       #: speed cap on arcs: omega <= this x the robot's limit
    slow_clearance_m: float = 0.2         #: 'adaptive' slows down below this clearance
    slow_in_turns_only: bool = True       #: 'adaptive' slows for clearance only within turn_zone_m of a turn
    weights: MpcWeights = field(default_factory=lambda: MpcWeights(q=(10, 10, 1), r=(0.1, 0.1),
                                                                   r_delta=(0.05, 0.05)))
    straight_heading_gain: float = 8.0    #: 'adaptive': heading weight x this on straights
    turn_position_gain: float = 3.0       #: 'adaptive': position weight x this in turns
    obstacle_avoidance: bool = True
    safety_margin_m: float = 0.05
    inflation_margin_m: float = 0.05
    connectivity: int = 8
    shortcut: bool = False
    goal_tolerance_m: float = 0.1
    goal_heading_tolerance_rad: float = 0.0524   #: a goal driven to directly (no map): its heading within this
    time_limit_s: float = 0.0             #: 0: three times the planned length at cruise speed, + 20 s
    n_obstacles: int = 6                  #: obstacle circles passed to the NLP (nmpc-ms)
    footprint: Footprint | None = None    #: default: a circle of the robot's footprint radius
    plant: PlantConfig = field(default_factory=PlantConfig)
    sensing: SensingConfig = field(default_factory=SensingConfig)
    #: the simulator's: how long a tick's computation delays its command. Navigation pays the
    #: wall time it took (a re-plan inside a tick holds the previous command meanwhile); 'fixed'
    #: for reproducible runs, 'none' for the old, free computation (see :mod:`ddmpc.sim.latency`)
    latency: LatencyConfig = field(default_factory=lambda: LatencyConfig(mode="measured"))
    #: the simulator's: the pose the robot navigates on, its 'odometry' (wheel encoders and a
    #: gyro, drifting; its map is built in that frame) or the 'truth' (an oracle no robot has)
    localisation: str = "odometry"
    #: the simulator's referee (m): with it, a run ends as a success when the robot's *true*
    #: pose comes within this of the goal, as a benchmark's referee ends an episode (BARN's
    #: 1 m); None: a run ends when the robot believes it arrived, and is judged a success if it
    #: truly is within its own tolerance (or :data:`~ddmpc.navigation.simulate.GOAL_JUDGE_MIN_M`)
    goal_judge_m: float | None = None
    #: with a known map and the laser, match each scan to the map and correct the odometry's
    #: drift (as AMCL does for Nav2); off: the odometry alone
    map_localisation: bool = True
    #: arrival within this distance of the goal ends a route whatever the progress along it (a
    #: benchmark's rule, BARN's 1 m); None: the end of the route within ``goal_tolerance_m``
    arrival_radius_m: float | None = None
    #: reference speed along a plan given from outside (``set_plan``: a Nav2 plan); None: the
    #: cruise speed, ``cruise_fraction`` x the robot's top speed
    plan_speed_mps: float | None = None
    #: the wheel separation of the controller's unicycle model (m); None: the robot's. A
    #: skid-steer turns less than its track says: its drivers calibrate an effective one
    #: (Clearpath's Jackal: 1.5 x the track), see :func:`~ddmpc.sim.mujoco_plant.effective_track_m`
    model_wheel_base_m: float | None = None
    #: the wheel acceleration bound of the controller's model, and of the route's speed profile
    #: (m/s^2); None: the robot's. Below
    #: the motors' limit where traction is what bounds it (a skid-steer braking in a turn
    #: slides, and its encoders count what the wheels turned, not what the body did)
    model_wheel_accel_mps2: float | None = None
    #: the turn-rate bound of the controller's model (rad/s), at most the robot's; None: the
    #: robot's. A skid-steer's wheels scrub sideways in every turn and slip more the faster it
    #: turns, and its odometry counts what they turned (:data:`SKID_STEER_TURN_RATE_RADPS`)
    model_max_turn_rate_radps: float | None = None
    #: the controller's bound on driving backwards (m/s), at most the robot's; None: the robot's.
    #: The MPC backs away from what comes at it, and a laser that sees the front 270 degrees does
    #: not see where it backs into (Nav2's MPPI defaults to 0.35 m/s back against 0.5 forward)
    max_reverse_speed_mps: float | None = None
    #: delay compensation (s): a command acts only after the tick's computation (and the drive's
    #: own delay), so the controller plans from where the robot will be then, driven meanwhile by
    #: the command it already has (as Autoware's MPC does); 0: plan from the measured pose; None:
    #: the delay the stack can know, ``latency``'s stated one or the median of its recent ticks'
    #: computation (a real robot's drive may add its own: state it)
    command_delay_s: float | None = None
    #: how far ahead (s) the reference speed is checked against the tracked movers' predicted
    #: paths: it is capped to the fastest speed whose route stays clear of them that long
    #: (:func:`~ddmpc.navigation.shaping.mover_speed_cap`); 0: off. Only movers (tracking on)
    #: count, so a static world is unchanged. 3 s: twice the Jackal's DynaBARN horizon, the time
    #: a 1.7 m/s cylinder takes to cross its 5 m of route; DynaBARN hard (fixed 10 ms latency)
    #: 1/10 without, 3, 2, 4, 4 at 1.5, 2, 3, 4 s
    mover_lookahead_s: float = 3.0

    def __post_init__(self) -> None:
        if self.localisation not in LOCALISATIONS:
            raise ValueError(f"navigation.localisation: must be one of {', '.join(LOCALISATIONS)}, got {self.localisation!r}")
        if not isinstance(self.map_localisation, bool):
            raise ValueError(f"navigation.map_localisation: must be true or false, got {self.map_localisation!r}")
        if self.goal_judge_m is not None and not (isinstance(self.goal_judge_m, (int, float))
                                                  and not isinstance(self.goal_judge_m, bool)
                                                  and 0.001 <= self.goal_judge_m <= 100):
            raise ValueError(f"navigation.goal_judge_m: must be in [0.001, 100] m, got {self.goal_judge_m!r}")
        if self.controller not in NAV_CONTROLLERS:
            raise ValueError(f"navigation.controller: must be one of {', '.join(NAV_CONTROLLERS)}, "
                             f"got {self.controller!r}")
        for h in self.hacks:
            if h not in HACKS:
                raise ValueError(f"navigation.hacks: unknown hack {h!r}; allowed: {', '.join(HACKS)}")
        if self.resolution_form not in RESOLUTION_FORMS:
            raise ValueError(f"navigation.resolution_form: must be one of {', '.join(RESOLUTION_FORMS)}, "
                             f"got {self.resolution_form!r}")
        if not (isinstance(self.free_waypoint_weight, (int, float)) and 0.0 <= self.free_waypoint_weight <= 1.0):
            raise ValueError(f"navigation.free_waypoint_weight: must be in [0, 1], got {self.free_waypoint_weight!r}")
        lo, hi = HORIZON_BOUNDS
        if not (isinstance(self.horizon, int) and lo <= self.horizon <= hi):
            raise ValueError(f"navigation.horizon: must be a whole number in [{lo}, {hi}], got {self.horizon!r}")
        if not (isinstance(self.dt_s, (int, float)) and 0.005 <= self.dt_s <= 1.0):
            raise ValueError(f"navigation.dt_s: must be in [0.005, 1] s, got {self.dt_s!r}")
        for name in ("safety_margin_m", "inflation_margin_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.0 <= value <= 5.0):
                raise ValueError(f"navigation.{name}: must be in [0, 5] m, got {value!r}")
        if not (math.isfinite(self.goal_tolerance_m) and 0.001 <= self.goal_tolerance_m <= 100.0):
            raise ValueError(f"navigation.goal_tolerance_m: must be in [0.001, 100] m, got {self.goal_tolerance_m!r}")
        if self.arrival_radius_m is not None and not (math.isfinite(self.arrival_radius_m)
                                                      and 0.001 <= self.arrival_radius_m <= 100.0):
            raise ValueError(f"navigation.arrival_radius_m: must be in [0.001, 100] m, got {self.arrival_radius_m!r}")
        if self.plan_speed_mps is not None and not (math.isfinite(self.plan_speed_mps) and 0.0 < self.plan_speed_mps <= 20.0):
            raise ValueError(f"navigation.plan_speed_mps: must be in (0, 20] m/s, got {self.plan_speed_mps!r}")
        if self.model_wheel_base_m is not None and not (0.01 <= self.model_wheel_base_m <= 10.0):
            raise ValueError(f"navigation.model_wheel_base_m: must be in [0.01, 10] m, got {self.model_wheel_base_m!r}")
        if self.command_delay_s is not None and not (isinstance(self.command_delay_s, (int, float))
                                                     and not isinstance(self.command_delay_s, bool)
                                                     and 0.0 <= self.command_delay_s <= MAX_COMMAND_DELAY_S):
            raise ValueError(f"navigation.command_delay_s: must be in [0, {MAX_COMMAND_DELAY_S:g}] s, "
                             f"got {self.command_delay_s!r}")
        if not (isinstance(self.mover_lookahead_s, (int, float)) and not isinstance(self.mover_lookahead_s, bool)
                and 0.0 <= self.mover_lookahead_s <= 10.0):
            raise ValueError(f"navigation.mover_lookahead_s: must be in [0, 10] s, got {self.mover_lookahead_s!r}")
        if self.model_wheel_accel_mps2 is not None and not (0.01 <= self.model_wheel_accel_mps2 <= 100.0):
            raise ValueError("navigation.model_wheel_accel_mps2: must be in [0.01, 100] m/s^2, "
                             f"got {self.model_wheel_accel_mps2!r}")
        back = self.max_reverse_speed_mps
        if back is not None and (isinstance(back, bool) or not isinstance(back, (int, float))
                                 or not 0.01 <= back <= 50.0):
            raise ValueError(f"navigation.max_reverse_speed_mps: must be in [0.01, 50] m/s, got {back!r}")
        turn = self.model_max_turn_rate_radps
        if turn is not None and (isinstance(turn, bool) or not isinstance(turn, (int, float))
                                 or not 0.01 <= turn <= 100.0):
            raise ValueError(f"navigation.model_max_turn_rate_radps: must be in [0.01, 100] rad/s, got {turn!r}")


def footprint_of(robot: RobotParams, cfg: NavConfig) -> Footprint:
    """The footprint the stack keeps clear: the configured one, or the robot's circle."""
    return cfg.footprint or Footprint.circle(robot.footprint_radius_m)



def controller_spec(cfg: NavConfig, fp: Footprint) -> dict:
    """The registry spec of the navigation controller: the footprint's circles and the
    obstacle constraints (rows in the dense QP, or circles in the NLP) on top of the weights."""
    w = cfg.weights
    spec = {"type": cfg.controller, "horizon": cfg.horizon,
            "weights": {"q": list(w.q), "r": list(w.r), "r_delta": list(w.r_delta), "q_e": list(w.q_e)},
            "footprint_offsets_m": [list(o) for o in fp.offsets_m]}
    if cfg.controller == "nmpc-ms":
        spec.update(max_iter=50, n_obstacles=cfg.n_obstacles if cfg.obstacle_avoidance else 0)
    elif cfg.controller in ("nmpc-rti", "lmpc"):
        spec.update(qp_solver="daqp", obstacle_rows=cfg.obstacle_avoidance)
    return spec


#: the MPC's safety margin on the physics plant, at least (m): the skid-steer lags its unicycle
#: model in turns; with BARN's 2 cm it brushed 15 of the 150 worlds, with 4 cm 3
PHYSICS_MARGIN_M = 0.04
#: the turn rate a skid-steer's controller is held to on the physics plant (rad/s; the Jackal's own
#: limit is 4). Its wheels scrub in every turn, the faster the more they slip, and the odometry
#: counts the wheels: turning at up to 4 rad/s the position drifted 6 cm in 0.2 s of a hard turn,
#: up to 43 cm in a run, and the chassis brushed a cylinder in 9 of 800 runs (BARN-like worlds of
#: three seeds and the development worlds, the laser, 10 ms latency); at 2 rad/s, 2 of 800, drift
#: at most 24 cm, a few more slow turns (5 timeouts against 2). Nav2's MPPI bounds the turn rate
#: at 1.9 rad/s by default (wz_max).
SKID_STEER_TURN_RATE_RADPS = 2.0


def for_physics(cfg: NavConfig, robot: RobotParams) -> NavConfig:
    """``cfg`` as a robot's driver sets it up on the physics plant: the controller's unicycle gets
    the effective track measured on the physics robot (a skid-steer turns less than its track
    says; a two-wheeler gets its own track back), the safety margin is at least
    :data:`PHYSICS_MARGIN_M`, and a skid-steer turns at most :data:`SKID_STEER_TURN_RATE_RADPS`.
    Unchanged for the kinematic plant."""
    if cfg.plant.model != "mujoco":
        return cfg
    import importlib.util

    if importlib.util.find_spec("mujoco") is None:
        raise ValueError("plant.model: mujoco needs the 'mujoco' extra (pip install 'ddmpc[mujoco]')")
    from ddmpc.sim.mujoco_plant import effective_track_m
    from ddmpc.sim.mujoco_scene import body_spec

    turn = cfg.model_max_turn_rate_radps
    if body_spec(robot).drive == "skid_steer":
        turn = min(turn or math.inf, SKID_STEER_TURN_RATE_RADPS)
    return dataclasses.replace(cfg, model_wheel_base_m=effective_track_m(robot, cfg.plant),
                               safety_margin_m=max(cfg.safety_margin_m, PHYSICS_MARGIN_M),
                               model_max_turn_rate_radps=turn)


def sensed_planning(cfg: NavConfig) -> NavConfig:
    """The configuration to plan on a sensed map with: the inflation grown by the radius of the
    returns' discs that the MPC keeps clear."""
    return dataclasses.replace(cfg, inflation_margin_m=cfg.inflation_margin_m + cfg.sensing.return_radius_m)


