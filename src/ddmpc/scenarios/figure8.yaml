name: figure8
description: A figure eight followed as a path at constant speed (path tracking).
robot: burger
dt_s: 0.1
duration_s: 60.0
initial_state: [0.0, 0.0, 0.785]
reference: {type: figure8, size_m: 1.0, period_s: 60.0}
tracking: {mode: path, speed_mps: 0.15}
controller:
  type: lmpc
  horizon: 20
  weights: {q: [10.0, 10.0, 1.0], r: [0.1, 0.1]}
