# expect key: robot
# expect message: required key is missing
name: paper_simulation
description: Section III simulation, sphere obstacle, min-norm (u1/f1) vs gradient projection (u2/f2)
units: mm
obstacles:
- type: sphere
  name: sphere
  center: [-230, 170, -100]
  radius: 100
task:
  initial_joints: [0, pi/10, 9*pi/10, pi/6, 0, pi/2, 0]
  velocity: [20, 0, -50, 0, 0, 0]
  feedback_gain: 0
  dt: 0.005
  duration: 2.0
potential: {kp: 0.0001, threshold: 250, threshold_on: gap}
controllers:
- {name: minimum_norm, mode: minimum_norm}
- {name: gradient_projection, mode: gradient_projection, k: 1.0}
