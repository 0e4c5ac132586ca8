name: tutorial
description: The lifted-MPC tutorial's own reference, x = t and y = A sin(w t) at 1 m/s along x, on a Jackal (2 m/s wheels; a burger's 0.22 m/s cannot drive it).
robot: jackal
dt_s: 0.1
duration_s: 20.0
initial_state: [0.0, -0.2, 0.0]
reference: {type: sine, speed_mps: 1.0, amplitude_m: 1.0, frequency_rad_per_m: 0.5}
tracking: {mode: trajectory}
controller:
  type: lmpc
  horizon: 20
  weights: {q: [10.0, 10.0, 1.0], r: [0.1, 0.1]}
