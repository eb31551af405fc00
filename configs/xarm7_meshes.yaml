# The xArm7 of example-robot-data, whose collision model is meshes only: one capsule fitted to each link's
# meshes (every vertex inside; `geoavoid links configs/xarm7_meshes.yaml` prints them), a table with a rock
# on it (a mesh: configs/scenes/meshes/rock.stl, its convex hull the obstacle), and a ball crossing past the
# hand. Needs the `robots` extra: pip install ".[robots]"
name: xarm7_meshes
description: xArm7 with capsules fitted to its collision meshes, a table, a rock (mesh) and a crossing ball
units: m
robot:
  urdf: {path: "example-robot-data:xarm_description/urdf/xarm7.urdf"}
  srdf: "example-robot-data:xarm_description/srdf/xarm7.srdf"
  end_effector: link_eef
  links:
    - {from_urdf_collision: true, fit: capsule}
  self_collision: {pairs: auto, exclude_adjacent: true}
obstacles:
  - {type: box, name: table, center: [0.5, 0.0, 0.04], half_extents: [0.2, 0.4, 0.04]}
  - {type: mesh, name: rock, file: scenes/meshes/rock.stl, position: [0.5, -0.12, 0.13], rpy: [0, 0, 0.5]}
  - {type: sphere, name: ball, center: [0.35, 0.3, 0.4], radius: 0.05, motion: {velocity: [0, -0.12, 0]}}
simulation:
  initial_joints: [0, 0.3, 0, 1.0, 0, 0.7, 0]
  dt: 0.01
  duration: 5.0
tasks:
  - {name: reach, kind: position, frame: link_eef, target: {position: [0.45, -0.25, 0.35]}, feedback_gain: 1.0}
potential: {kp: 400.0, threshold: 0.08}
controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 0.05}
  - {name: qp_damper, mode: qp, solver: daqp, k: 0.05, distance_rows: {form: damper, safe_distance: 0.02, influence_distance: 0.2, xi: 0.5}}
