name: line
description: A straight line on a Jackal at 1 m/s from a 0.3 m lateral offset.
robot: jackal
dt_s: 0.05
duration_s: 8.0
initial_state: [0.0, 0.3, 0.0]
reference: {type: line, start: [0.0, 0.0], heading_rad: 0.0, speed_mps: 1.0, length_m: 8.0}
tracking: {mode: trajectory}
controller:
  type: lmpc
  horizon: 20
  weights: {q: [10.0, 10.0, 1.0], r: [0.1, 0.1]}
