# An xArm7 whose base capsule starts 20 mm inside a fixed floor (a static pair), a ball crossing past the hand.
name: xarm7_floor
units: m
robot:
  urdf: {path: "example-robot-data:xarm_description/urdf/xarm7.urdf"}
  end_effector: link_eef
  links:
    - {name: base, start: {frame: link_base, offset: [0, 0, 0]}, end: {frame: link_base, offset: [0, 0, 0.1]}, radius: 0.06}
    - {name: upper, start: link2, end: link4, radius: 0.05}
    - {name: fore, start: link4, end: link6, radius: 0.045}
    - {name: hand, start: link6, end: link_eef, radius: 0.04}
obstacles:
  - {type: plane, name: floor, point: [0, 0, -0.04], normal: [0, 0, 1]}
  - {type: sphere, name: ball, center: [0.35, 0.25, 0.25], radius: 0.06, motion: {velocity: [0, -0.15, 0]}}
simulation:
  initial_joints: [0, 0.3, 0, 1.0, 0, 0.7, 0]
  dt: 0.01
  duration: 3.0
tasks:
  - {name: reach, kind: position, frame: link_eef, target: {position: [0.35, -0.25, 0.25]}, feedback_gain: 1.0}
potential: {kp: 400.0, threshold: 0.08}
controllers:
  - {name: qp_damper, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: damper, safe_distance: 0.02, influence_distance: 0.2, xi: 0.5}}
