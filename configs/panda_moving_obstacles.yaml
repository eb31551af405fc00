# The Franka Panda reaches a target while two balls cross its path at constant velocity, one
# through the elbow and one over the forearm. The capsules are the collision model of
# example-robot-data's panda_collision.urdf (its spheres and cylinders, read through Pinocchio's
# GeometryModel), self-collision is every pair of them that panda.srdf does not disable, and the
# QP's damper rows carry the balls' own velocity as a feed-forward term (n . v_B).
# Needs the `robots` extra: pip install ".[robots]"
name: panda_moving_obstacles
description: Panda reaching a target, its URDF collision capsules, two balls crossing at constant velocity
units: m

robot:
  urdf:
    path: "example-robot-data:panda_description/urdf/panda_collision.urdf"
    locked_joints: [panda_finger_joint1, panda_finger_joint2]
  srdf: "example-robot-data:panda_description/srdf/panda.srdf"
  end_effector: panda_hand
  links:
    - {from_urdf_collision: true, weight: 1.0}   # its 39 spheres and cylinders; a cylinder becomes its capsule
  self_collision: {pairs: auto, exclude_adjacent: true}

obstacles:
  - {type: sphere, name: ball_elbow, center: [-0.17, -0.25, 0.68], radius: 0.05, motion: {velocity: [0, 0.25, 0]}}
  - {type: sphere, name: ball_forearm, center: [0.1, 0.55, 0.78], radius: 0.05, motion: {velocity: [0, -0.25, 0]}}

simulation:
  initial_joints: [0, -pi/4, 0, -3*pi/4, 0, pi/2, pi/4]   # the usual "ready" posture [rad]
  dt: 0.01
  duration: 3.0

tasks:
  - name: reach                              # level 1: the hand's position
    kind: position
    frame: panda_hand
    target: {position: [0.45, 0.25, 0.40]}   # [m]
    feedback_gain: 2.0                       # [1/s]
  - name: hand_orientation                   # level 2: keep the hand's initial orientation if it can
    kind: orientation
    frame: panda_hand
    priority: 2
    feedback_gain: 2.0

potential:
  kp: 400.0            # [m^-2]
  threshold: 0.08      # [m]

controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 1.0, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - name: qp_damper
    mode: qp
    solver: daqp
    k: 0.05
    distance_rows: {form: damper, safe_distance: 0.01, influence_distance: 0.1, xi: 0.5}
