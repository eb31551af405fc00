# The UR5 of example-robot-data, whose collision model is meshes only: two capsules fitted to each link's
# meshes (fit: {capsules: 2}; every vertex inside), a table under the tool's path with a rock
# on it (a mesh, its convex hull the obstacle) and a ball crossing it.
# A 3-D position task leaves gradient projection 3 joints of null space.
# Needs the `robots` extra: pip install ".[robots]"
name: ur5_meshes
description: UR5 with two capsules fitted to each link's collision meshes, a table, a rock (mesh) and a crossing ball
units: m
robot:
  urdf: {path: "example-robot-data:ur_description/urdf/ur5_robot.urdf"}
  srdf: "example-robot-data:ur_description/srdf/ur5.srdf"
  end_effector: tool0
  links:
    - {from_urdf_collision: true, fit: {capsules: 2}}
  self_collision: {pairs: auto, exclude_adjacent: true}
obstacles:
  - {type: box, name: table, center: [0.45, 0.0, -0.05], half_extents: [0.25, 0.5, 0.05]}
  - {type: mesh, name: rock, file: scenes/meshes/rock.stl, position: [0.5, 0.05, 0.05], rpy: [0, 0, 0.5]}
  - {type: sphere, name: ball, center: [0.45, 0.35, 0.3], radius: 0.05, motion: {velocity: [0, -0.1, 0]}}
simulation:
  initial_joints: [0, -1.2, 1.6, -1.9, -1.57, 0]
  dt: 0.01
  duration: 5.0
tasks:
  - {name: reach, kind: position, frame: tool0, target: {position: [0.45, -0.2, 0.25]}, feedback_gain: 1.0}
potential: {kp: 400.0, threshold: 0.08}
controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 0.05}
  - {name: qp_damper, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: damper, safe_distance: 0.02, influence_distance: 0.2, xi: 0.5}}
