# The Panda reaching into a shelf seen as a point cloud: 10,000 points (configs/scenes/clouds/shelf.npy, a depth
# camera's view of two boards and a back wall, 2 mm of noise), each a ball of 5 mm. One pair per link and cloud:
# its gap is to the nearest point, found through a ball tree built once. Needs the `robots` extra.
#   geoavoid run configs/panda_point_cloud.yaml
name: panda_point_cloud
description: Panda reaching between the boards of a shelf given as a 10,000-point cloud
units: m
robot:
  urdf:
    path: "example-robot-data:panda_description/urdf/panda.urdf"
    locked_joints: [panda_finger_joint1, panda_finger_joint2]
  end_effector: panda_hand_tcp
  links:
    - {name: upper_arm, start: panda_link2, end: panda_link4, radius: 0.07}
    - {name: forearm,   start: panda_link4, end: panda_link6, radius: 0.06}
    - {name: wrist,     start: panda_link6, end: panda_hand,  radius: 0.05}
    - {name: hand, start: {frame: panda_hand, offset: [0, -0.05, 0.04]}, end: {frame: panda_hand, offset: [0, 0.05, 0.04]}, radius: 0.04}
obstacles:
  - {type: points, name: shelf, file: scenes/clouds/shelf.npy, radius: 0.005, position: [0.42, 0.0, 0.05]}
simulation:
  initial_joints: [0, -0.785398, 0, -2.356194, 0, 1.570796, 0.785398]
  dt: 0.01
  duration: 4.0
tasks:
  - {name: reach, kind: position, frame: panda_hand_tcp, target: {position: [0.55, 0.1, 0.28]}, feedback_gain: 1.0}
potential: {kp: 400.0, threshold: 0.08}
controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 0.05}
  - {name: qp_damper, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: damper, safe_distance: 0.02, influence_distance: 0.2, xi: 0.5}}
