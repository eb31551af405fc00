# The NEO example scene (Haviland and Corke 2021, the Robotics Toolbox's Panda): two spheres of r = 5 cm crossing
# toward -y at 0.2 m/s while the hand reaches (0.6, -0.2, 0), every mode. The base of the seeded family
# configs/sweeps/moving_spheres_family.yaml. The Panda's joint speed limits come from its URDF, its acceleration
# limits from Franka's datasheet. Needs the `robots` extra: pip install ".[robots]"
#   geoavoid run configs/panda_moving_spheres.yaml --verify
name: panda_moving_spheres
description: Panda among two spheres crossing at 0.2 m/s (the NEO example scene), every mode
units: m
robot:
  urdf:
    path: "example-robot-data:panda_description/urdf/panda.urdf"
    locked_joints: [panda_finger_joint1, panda_finger_joint2]
  end_effector: panda_hand_tcp
  joint_limits:
    acceleration: [15, 7.5, 10, 12.5, 15, 20, 20]   # [rad/s^2] Franka's datasheet
  links:     # capsules of the Robotics Toolbox's Panda collision model, without the fixed base
    - {name: link1, start: {frame: panda_link1, offset: [0, 0, -0.333]}, end: {frame: panda_link1, offset: [0, 0, -0.05]}, radius: 0.06}
    - {name: link2, start: {frame: panda_link2, offset: [0, 0, -0.06]}, end: {frame: panda_link2, offset: [0, 0, 0.06]}, radius: 0.06}
    - {name: link3, start: {frame: panda_link3, offset: [0, 0, -0.22]}, end: {frame: panda_link3, offset: [0, 0, -0.07]}, radius: 0.06}
    - {name: link4, start: {frame: panda_link4, offset: [0, 0, 0.06]}, end: {frame: panda_link4, offset: [0, 0, -0.06]}, radius: 0.06}
    - {name: link5, start: {frame: panda_link5, offset: [0, 0, -0.31]}, end: {frame: panda_link5, offset: [0, 0, -0.21]}, radius: 0.06}
    - {name: link5b, start: {frame: panda_link5, offset: [0, 0.08, -0.06]}, end: {frame: panda_link5, offset: [0, 0.08, -0.2]}, radius: 0.025}
    - {name: link6, start: {frame: panda_link6, offset: [0, 0, 0.01]}, end: {frame: panda_link6, offset: [0, 0, -0.07]}, radius: 0.05}
    - {name: link7, start: {frame: panda_link7, offset: [0, 0, 0.08]}, end: {frame: panda_link7, offset: [0, 0, -0.06]}, radius: 0.04}
    - {name: link8, start: {frame: panda_link8, offset: [0.0424, 0.0424, -0.02]}, end: {frame: panda_link8, offset: [0.0424, 0.0424, -0.03]}, radius: 0.03}
    - {name: hand, start: {frame: panda_hand, offset: [0, -0.05, 0.04]}, end: {frame: panda_hand, offset: [0, 0.05, 0.04]}, radius: 0.04}
    - {name: fingers, start: {frame: panda_hand, offset: [0, -0.05, 0.1]}, end: {frame: panda_hand, offset: [0, 0.05, 0.1]}, radius: 0.02}
obstacles:
  - {type: sphere, name: s0, center: [0.45, 0.4, 0.3], radius: 0.05, motion: {velocity: [0, -0.2, 0]}}
  - {type: sphere, name: s1, center: [0.1, 0.35, 0.65], radius: 0.05, motion: {velocity: [0, -0.2, 0]}}
simulation:
  initial_joints: [0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.7853981633974483]
  dt: 0.01
  duration: 15.0
tasks:
  - {name: reach, kind: frame, frame: panda_hand_tcp, target: {position: [0.6, -0.2, 0.0], rpy: [3.141592653589793, -0.1, 0.0]}, feedback_gain: 0.5}
potential:   # as configs/panda_moving_obstacles.yaml
  kp: 400.0
  threshold: 0.08
controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 0.05}
  - {name: qp, mode: qp, solver: daqp, k: 0.05}
  - {name: qp_damper, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: damper, safe_distance: 0.05, influence_distance: 0.3, xi: 1.0}}
  - {name: qp_cbf, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: cbf, safe_distance: 0.05, influence_distance: 0.3, gamma: 2.0}}   # half the damper's rate (gamma 4 would be the damper)
