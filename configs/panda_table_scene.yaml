# The Panda reaching over a table whose geometry comes from a scene URDF (obstacles_from): the table top (a box),
# its four legs and a lamp (cylinders and a sphere), each collision element of configs/scenes/table.urdf an
# obstacle at its pose, named after its link. Needs the `robots` extra: pip install ".[robots]"
#   geoavoid run configs/panda_table_scene.yaml
name: panda_table_scene
description: Panda reaching over a table loaded from a scene URDF (box top, cylinder legs, a lamp)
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
obstacles_from:
  - {urdf: scenes/table.urdf, position: [0.55, 0.0, 0.0]}
simulation:
  initial_joints: [0, -0.785398, 0, -2.356194, 0, 1.570796, 0.785398]
  dt: 0.01
  duration: 4.0
tasks:
  - {name: reach, kind: position, frame: panda_hand_tcp, target: {position: [0.55, 0.32, 0.55]}, feedback_gain: 1.0}
potential: {kp: 400.0, threshold: 0.08}
controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 0.05}
  - {name: qp_damper, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: damper, safe_distance: 0.02, influence_distance: 0.2, xi: 0.5}}
