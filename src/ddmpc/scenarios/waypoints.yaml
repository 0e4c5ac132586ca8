name: waypoints
description: A smooth path through a few waypoints, path tracking at 0.2 m/s on a waffle.
robot: waffle
dt_s: 0.1
duration_s: 40.0
initial_state: [0.0, 0.0, 0.0]
reference:
  type: waypoints
  points: [[0, 0], [1.5, 0.2], [2.5, 1.2], [2.0, 2.5], [0.5, 2.5]]
  speed_mps: 0.2
tracking: {mode: path}
controller:
  type: lmpc
  horizon: 20
  weights: {q: [10.0, 10.0, 1.0], r: [0.1, 0.1]}
