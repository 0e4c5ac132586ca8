name: circle
description: Three laps of a 1 m circle; the heading crosses +-pi six times.
robot: burger
dt_s: 0.1
duration_s: 130.0   # three laps take 125.7 s; the rest lets the robot settle on the end
initial_state: [0.0, -1.1, 0.0]
reference: {type: circle, center: [0.0, 0.0], radius_m: 1.0, speed_mps: 0.15, laps: 3}
tracking: {mode: trajectory}
controller:
  type: lmpc
  horizon: 20
  weights: {q: [10.0, 10.0, 1.0], r: [0.1, 0.1]}
