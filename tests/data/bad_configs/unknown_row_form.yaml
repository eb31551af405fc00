# expect key: controllers[1].distance_rows.form
# expect message: expected a row form, one of ['none', 'linearized', 'damper', 'cbf']; got 'barrier'
name: paper_simulation
description: Section III simulation, sphere obstacle, min-norm (u1/f1) vs gradient projection (u2/f2)
units: mm
robot:
  dh:
    convention: standard
    theta: home
    angle_unit: deg
    rows:
    - [0, -90, 0, 0]
    - [90, 90, 103.5, 0]
    - [90, 0, 0, 262]
    - [90, 90, 0, 0]
    - [0, -60, 363, 0]
    - [0, 60, 0, 0]
    - [0, 0, 0, 0]
  end_effector: frame_7
  links:
  - {name: upper_arm, start: frame_0, end: frame_3, radius: 40, weight: 1.0}
  - {name: forearm, start: frame_3, end: frame_5, radius: 40, weight: 0.8}
obstacles:
- {type: sphere, name: s, center: [-230, 170, -100], radius: 100}
task:
  initial_joints: [0, pi/10, 9*pi/10, pi/6, 0, pi/2, 0]
  velocity: [20, 0, -50, 0, 0, 0]
  feedback_gain: 0
  dt: 0.005
  duration: 2.0
potential: {kp: 0.0001, threshold: 250, threshold_on: gap}
controllers:
- {name: minimum_norm, mode: minimum_norm}
- {name: qp, mode: qp, k: 1.0, distance_rows: {form: barrier}}
