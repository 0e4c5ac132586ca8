"""Differential-drive kinematics: parameters, presets, dynamics, discretisation, Jacobians.

State ``x`` is ``(3,)`` = ``[x_m, y_m, theta_rad]``; input ``u`` is ``(2,)`` =
``[v_left_mps, v_right_mps]`` (wheel rim speeds). ``v = (v_l + v_r) / 2`` and
``omega = (v_r - v_l) / L`` with ``L`` the wheel base (track width).

Every function here is pure and works on plain numpy arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

__all__ = [
    "RobotParams",
    "PRESETS",
    "preset",
    "wheels_to_twist",
    "twist_to_wheels",
    "wheel_speeds_to_rates",
    "wheel_rates_to_speeds",
    "continuous_dynamics",
    "euler_step",
    "rk4_step",
    "euler_jacobians",
    "rk4_jacobians",
    "discrete_step",
    "discrete_jacobians",
    "discrete_linearize",
    "rollout",
    "rk4_linearize",
    "euler_linearize",
    "clip_wheels",
]


@dataclass(frozen=True)
class RobotParams:
    """Geometry and limits of a differential-drive robot.

    Attributes
    ----------
    name : preset name or a free label.
    wheel_base_m : distance between the wheel contact points, L (m), > 0.
    wheel_radius_m : wheel radius (m), > 0; only used for wheel angular rates.
    max_wheel_speed_mps : bound on |v_left| and |v_right| (m/s), > 0.
    max_wheel_accel_mps2 : bound on |d v_wheel / dt| (m/s^2), > 0.
    max_linear_speed_mps : optional bound on |v| (m/s); ``inf`` means only the wheel bound.
    max_reverse_speed_mps : optional, tighter bound on -v (m/s), backwards: a laser that sees the
        front 270 degrees does not see where the robot backs into (Nav2's ``vx_min``); ``inf``
        means the bound on |v|.
    max_angular_speed_radps : optional bound on |omega| (rad/s); ``inf`` means none.
    footprint_radius_m : radius of a circle covering the robot (m), used for collision checks.
    laser : the name of its own laser's preset (``ddmpc.perception.LASER_PRESETS``: its range,
        beams and mounting); None when it has none. Sensing uses it unless told otherwise.
    """

    name: str
    wheel_base_m: float
    wheel_radius_m: float
    max_wheel_speed_mps: float
    max_wheel_accel_mps2: float
    max_linear_speed_mps: float = math.inf
    max_angular_speed_radps: float = math.inf
    footprint_radius_m: float = 0.1
    laser: str | None = None
    max_reverse_speed_mps: float = math.inf

    def __post_init__(self) -> None:
        for field in ("wheel_base_m", "wheel_radius_m", "max_wheel_speed_mps",
                      "max_wheel_accel_mps2", "max_linear_speed_mps",
                      "max_angular_speed_radps", "footprint_radius_m", "max_reverse_speed_mps"):
            value = getattr(self, field)
            if not isinstance(value, (int, float)) or math.isnan(value) or value <= 0:
                raise ValueError(f"robot.{field}: must be a number > 0, got {value!r}")
        for field in ("wheel_base_m", "wheel_radius_m", "max_wheel_speed_mps",
                      "max_wheel_accel_mps2", "footprint_radius_m"):
            if math.isinf(getattr(self, field)):
                raise ValueError(f"robot.{field}: must be finite, got inf")

    @property
    def max_wheel_rate_radps(self) -> float:
        """Largest wheel angular rate (rad/s)."""
        return self.max_wheel_speed_mps / self.wheel_radius_m

    @property
    def linear_speed_range_mps(self) -> tuple[float, float]:
        """The bounds on v (m/s), ``(lowest, highest)``: backwards at most the reverse bound."""
        return -min(self.max_linear_speed_mps, self.max_reverse_speed_mps), self.max_linear_speed_mps

    @property
    def twist_limits_tighter(self) -> bool:
        """True when a v or omega bound can bind before the wheel bound does."""
        wheel = self.max_wheel_speed_mps
        return (min(self.max_linear_speed_mps, self.max_reverse_speed_mps) < wheel
                or self.max_angular_speed_radps * self.wheel_base_m < 2.0 * wheel)

    def scaled(self, wheel_base_scale: float = 1.0, wheel_radius_scale: float = 1.0) -> RobotParams:
        """The same robot with its geometry scaled (model-mismatch studies)."""
        return replace(self, wheel_base_m=self.wheel_base_m * wheel_base_scale,
                       wheel_radius_m=self.wheel_radius_m * wheel_radius_scale)


# TurtleBot3 figures are ROBOTIS' e-manual specifications; the Jackal's are Clearpath's;
# the TIAGo base follows Sood et al. 2022's benchmark specification. Each names its laser's
# preset; ddmpc has none for the TIAGo's, so a TIAGo that senses must be given a laser.
PRESETS: dict[str, RobotParams] = {
    "burger": RobotParams("burger", wheel_base_m=0.160, wheel_radius_m=0.033,
                          max_wheel_speed_mps=0.22, max_wheel_accel_mps2=2.0,
                          max_linear_speed_mps=0.22, max_angular_speed_radps=2.84,
                          footprint_radius_m=0.105, laser="burger"),
    "waffle": RobotParams("waffle", wheel_base_m=0.287, wheel_radius_m=0.033,
                          max_wheel_speed_mps=0.26, max_wheel_accel_mps2=2.0,
                          max_linear_speed_mps=0.26, max_angular_speed_radps=1.82,
                          footprint_radius_m=0.22, laser="waffle"),
    "jackal": RobotParams("jackal", wheel_base_m=0.376, wheel_radius_m=0.098,
                          max_wheel_speed_mps=2.0, max_wheel_accel_mps2=4.0,
                          max_linear_speed_mps=2.0, max_angular_speed_radps=4.0,
                          footprint_radius_m=0.335, laser="jackal"),
    "tiago": RobotParams("tiago", wheel_base_m=0.4044, wheel_radius_m=0.0985,
                         max_wheel_speed_mps=1.0, max_wheel_accel_mps2=2.0,
                         max_linear_speed_mps=1.0, max_angular_speed_radps=2.0,
                         footprint_radius_m=0.27),
}


def preset(name: str) -> RobotParams:
    """Return the preset called ``name`` (see :data:`PRESETS`)."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"robot: unknown preset {name!r}, allowed: {', '.join(PRESETS)}") from None


# --- conversions ------------------------------------------------------------------------

def wheels_to_twist(u, wheel_base_m: float) -> np.ndarray:
    """Wheel speeds ``(..., 2)`` [v_l, v_r] (m/s) -> twist ``(..., 2)`` [v_mps, omega_radps]."""
    if isinstance(u, np.ndarray) and u.shape == (2,) and u.dtype == np.float64:
        # one command, every tick (the navigator's and the simulator's): in floats, the same two
        # operations (numpy's indexing and stack of two numbers cost 4 us)
        left, right = float(u[0]), float(u[1])
        return np.array([0.5 * (left + right), (right - left) / wheel_base_m])
    u = np.asarray(u, dtype=float)
    v = 0.5 * (u[..., 0] + u[..., 1])
    omega = (u[..., 1] - u[..., 0]) / wheel_base_m
    return np.stack([v, omega], axis=-1)


def twist_to_wheels(twist, wheel_base_m: float) -> np.ndarray:
    """Twist ``(..., 2)`` [v_mps, omega_radps] -> wheel speeds ``(..., 2)`` [v_l, v_r] (m/s)."""
    twist = np.asarray(twist, dtype=float)
    half = 0.5 * wheel_base_m * twist[..., 1]
    return np.stack([twist[..., 0] - half, twist[..., 0] + half], axis=-1)


def wheel_speeds_to_rates(u, wheel_radius_m: float) -> np.ndarray:
    """Wheel rim speeds (m/s) -> wheel angular rates (rad/s)."""
    return np.asarray(u, dtype=float) / wheel_radius_m


def wheel_rates_to_speeds(rates, wheel_radius_m: float) -> np.ndarray:
    """Wheel angular rates (rad/s) -> wheel rim speeds (m/s)."""
    return np.asarray(rates, dtype=float) * wheel_radius_m


def clip_wheels(u, robot: RobotParams) -> np.ndarray:
    """Clip wheel speeds ``(2,)`` or ``(..., 2)`` (m/s) to the wheel bound, then v and omega to
    their optional bounds."""
    w = robot.max_wheel_speed_mps
    if np.shape(u) == (2,):
        # one command, every control tick: in floats (numpy's clips of two numbers cost 2.4 us),
        # the same operations as below in the same order
        left, right = min(max(float(u[0]), -w), w), min(max(float(u[1]), -w), w)
        if not robot.twist_limits_tighter:
            return np.array([left, right])
        v = 0.5 * (left + right)
        omega = (right - left) / robot.wheel_base_m
        v_low, v_high = robot.linear_speed_range_mps
        v = min(max(v, v_low), v_high)
        omega = min(max(omega, -robot.max_angular_speed_radps), robot.max_angular_speed_radps)
        half = 0.5 * robot.wheel_base_m * omega
        return np.array([v - half, v + half])
    u = np.asarray(u, dtype=float).clip(-w, w)
    if not robot.twist_limits_tighter:
        return u
    twist = wheels_to_twist(u, robot.wheel_base_m)
    twist[..., 0] = twist[..., 0].clip(*robot.linear_speed_range_mps)
    twist[..., 1] = twist[..., 1].clip(-robot.max_angular_speed_radps, robot.max_angular_speed_radps)
    return twist_to_wheels(twist, robot.wheel_base_m)


# --- dynamics ---------------------------------------------------------------------------
# All dynamics functions broadcast over leading batch dimensions: ``x`` may be ``(..., 3)``
# and ``u`` ``(..., 2)``, so a whole horizon is linearised in one call.

def continuous_dynamics(x, u, wheel_base_m: float) -> np.ndarray:
    """State derivative ``(..., 3)`` [x_dot_mps, y_dot_mps, theta_dot_radps] of the unicycle."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    v = 0.5 * (u[..., 0] + u[..., 1])
    omega = (u[..., 1] - u[..., 0]) / wheel_base_m
    return np.stack([v * np.cos(x[..., 2]), v * np.sin(x[..., 2]), omega], axis=-1)


def euler_step(x, u, dt_s: float, wheel_base_m: float) -> np.ndarray:
    """One explicit-Euler step of length ``dt_s``."""
    return np.asarray(x, dtype=float) + dt_s * continuous_dynamics(x, u, wheel_base_m)


def rk4_step(x, u, dt_s: float, wheel_base_m: float) -> np.ndarray:
    """One classical Runge-Kutta-4 step of length ``dt_s`` with ``u`` held constant.

    The unicycle's heading rate does not depend on the state, so the stage headings are
    exactly ``theta``, ``theta + h omega / 2`` and ``theta + h omega`` and the RK4 step
    reduces to Simpson's rule on ``(v cos theta, v sin theta)``: the same numbers as the
    textbook four-stage evaluation, in fewer operations.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    v = 0.5 * (u[..., 0] + u[..., 1])
    omega = (u[..., 1] - u[..., 0]) / wheel_base_m
    th0 = x[..., 2]
    thm = th0 + 0.5 * dt_s * omega
    th1 = th0 + dt_s * omega
    k = dt_s / 6.0 * v
    out = np.broadcast_to(x, np.broadcast_shapes(x.shape, u.shape[:-1] + (3,))).copy()
    out[..., 0] += k * (np.cos(th0) + 4.0 * np.cos(thm) + np.cos(th1))
    out[..., 1] += k * (np.sin(th0) + 4.0 * np.sin(thm) + np.sin(th1))
    out[..., 2] += dt_s * omega
    return out


def _continuous_jacobians(x, u, wheel_base_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Jacobians of :func:`continuous_dynamics`: ``(..., 3, 3)`` in x and ``(..., 3, 2)`` in u."""
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    batch = np.broadcast_shapes(x.shape[:-1], u.shape[:-1])
    v = 0.5 * (u[..., 0] + u[..., 1])
    c, s = np.cos(x[..., 2]), np.sin(x[..., 2])
    a = np.zeros(batch + (3, 3))
    a[..., 0, 2] = -v * s
    a[..., 1, 2] = v * c
    b = np.zeros(batch + (3, 2))
    b[..., 0, :] = 0.5 * c[..., None]
    b[..., 1, :] = 0.5 * s[..., None]
    b[..., 2, 0] = -1.0 / wheel_base_m
    b[..., 2, 1] = 1.0 / wheel_base_m
    return a, b


def euler_jacobians(x, u, dt_s: float, wheel_base_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians (A ``(..., 3, 3)``, B ``(..., 3, 2)``) of :func:`euler_step`."""
    a, b = _continuous_jacobians(x, u, wheel_base_m)
    return np.eye(3) + dt_s * a, dt_s * b


def rk4_linearize(x, u, dt_s: float, wheel_base_m: float):
    """The RK4 step and its analytic Jacobians at once: ``(x_next, A, B)``.

    For the unicycle the heading rate does not depend on the state, so the four RK4 stage
    headings are ``theta``, ``theta + h omega / 2`` (twice) and ``theta + h omega`` exactly,
    and an RK4 step is Simpson's rule on ``(v cos, v sin)``. Differentiating that closed
    form is exact, shares the trigonometry with the step itself, and costs a handful of
    vector operations for a whole horizon.
    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    h = dt_s
    v = 0.5 * (u[..., 0] + u[..., 1])
    omega = (u[..., 1] - u[..., 0]) / wheel_base_m
    th0 = x[..., 2]
    thm = th0 + 0.5 * h * omega
    th1 = th0 + h * omega
    c0, cm, c1 = np.cos(th0), np.cos(thm), np.cos(th1)
    s0, sm, s1 = np.sin(th0), np.sin(thm), np.sin(th1)
    k = h / 6.0
    sum_c = c0 + 4.0 * cm + c1          # x_next = x + k v sum_c
    sum_s = s0 + 4.0 * sm + s1          # y_next = y + k v sum_s
    batch = np.broadcast_shapes(th0.shape, v.shape)
    x_next = np.broadcast_to(x, batch + (3,)).copy()
    kv = k * v
    x_next[..., 0] += kv * sum_c
    x_next[..., 1] += kv * sum_s
    x_next[..., 2] += h * omega
    a = np.zeros(batch + (3, 3))
    a[..., 0, 0] = a[..., 1, 1] = a[..., 2, 2] = 1.0
    a[..., 0, 2] = -kv * sum_s
    a[..., 1, 2] = kv * sum_c
    # d/d omega of the sums: the stage headings move by h/2 and h per unit omega
    dsum_c = kv * -(2.0 * h * sm + h * s1)
    dsum_s = kv * (2.0 * h * cm + h * c1)
    b = np.empty(batch + (3, 2))
    inv_l = 1.0 / wheel_base_m
    b[..., 0, 0] = 0.5 * k * sum_c - inv_l * dsum_c
    b[..., 0, 1] = 0.5 * k * sum_c + inv_l * dsum_c
    b[..., 1, 0] = 0.5 * k * sum_s - inv_l * dsum_s
    b[..., 1, 1] = 0.5 * k * sum_s + inv_l * dsum_s
    b[..., 2, 0] = -h * inv_l
    b[..., 2, 1] = h * inv_l
    return x_next, a, b


def rk4_jacobians(x, u, dt_s: float, wheel_base_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Analytic Jacobians (A ``(..., 3, 3)``, B ``(..., 3, 2)``) of :func:`rk4_step`."""
    _, a, b = rk4_linearize(x, u, dt_s, wheel_base_m)
    return a, b


def euler_linearize(x, u, dt_s: float, wheel_base_m: float):
    """The Euler step and its Jacobians at once: ``(x_next, A, B)``."""
    a, b = euler_jacobians(x, u, dt_s, wheel_base_m)
    return euler_step(x, u, dt_s, wheel_base_m), a, b


_STEPS = {"euler": euler_step, "rk4": rk4_step}
_JACOBIANS = {"euler": euler_jacobians, "rk4": rk4_jacobians}
_LINEARIZE = {"euler": euler_linearize, "rk4": rk4_linearize}


def discrete_step(x, u, dt_s: float, wheel_base_m: float, method: str = "rk4") -> np.ndarray:
    """Discrete step by ``method`` ('euler' or 'rk4')."""
    try:
        return _STEPS[method](x, u, dt_s, wheel_base_m)
    except KeyError:
        raise ValueError(f"integrator: must be 'euler' or 'rk4', got {method!r}") from None


def discrete_jacobians(x, u, dt_s: float, wheel_base_m: float, method: str = "rk4"):
    """Jacobians (A, B) of :func:`discrete_step` for ``method`` ('euler' or 'rk4')."""
    try:
        return _JACOBIANS[method](x, u, dt_s, wheel_base_m)
    except KeyError:
        raise ValueError(f"integrator: must be 'euler' or 'rk4', got {method!r}") from None


def discrete_linearize(x, u, dt_s: float, wheel_base_m: float, method: str = "rk4"):
    """``(x_next, A, B)`` of :func:`discrete_step` for ``method`` ('euler' or 'rk4')."""
    try:
        return _LINEARIZE[method](x, u, dt_s, wheel_base_m)
    except KeyError:
        raise ValueError(f"integrator: must be 'euler' or 'rk4', got {method!r}") from None


def rollout(x0, inputs, dt_s: float, wheel_base_m: float, method: str = "rk4") -> np.ndarray:
    """States ``(n+1, 3)`` from ``x0`` ``(3,)`` under ``inputs`` ``(n, 2)``, without a Python loop.

    The unicycle's headings are a cumulative sum of ``omega dt``, and with the headings
    known each position step is explicit, so a whole rollout is a few cumulative sums.
    """
    x0 = np.asarray(x0, dtype=float)
    u = np.asarray(inputs, dtype=float)
    n = len(u)
    v = 0.5 * (u[:, 0] + u[:, 1])
    omega = (u[:, 1] - u[:, 0]) / wheel_base_m
    out = np.empty((n + 1, 3))
    out[0] = x0
    theta = out[:, 2]
    theta[1:] = x0[2] + np.cumsum(dt_s * omega)
    th0 = theta[:-1]
    if method == "euler":
        dx, dy = dt_s * v * np.cos(th0), dt_s * v * np.sin(th0)
    elif method == "rk4":
        thm = th0 + 0.5 * dt_s * omega
        k = dt_s / 6.0 * v
        dx = k * (np.cos(th0) + 4.0 * np.cos(thm) + np.cos(theta[1:]))
        dy = k * (np.sin(th0) + 4.0 * np.sin(thm) + np.sin(theta[1:]))
    else:
        raise ValueError(f"integrator: must be 'euler' or 'rk4', got {method!r}")
    out[1:, 0] = x0[0] + np.cumsum(dx)
    out[1:, 1] = x0[1] + np.cumsum(dy)
    return out
