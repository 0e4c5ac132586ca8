name: sine-fast
description: A sinusoid faster than the burger's wheels allow at its crests, so the wheel bounds stay active.
robot: burger
dt_s: 0.1
duration_s: 25.0
initial_state: [0.0, -0.2, 0.0]
reference: {type: sine, speed_mps: 0.2, amplitude_m: 0.5, frequency_rad_per_m: 1.5}
tracking: {mode: trajectory}
controller:
  type: lmpc
  horizon: 20
  weights: {q: [10.0, 10.0, 1.0], r: [0.1, 0.1]}
