# Whole-body: Talos (example-robot-data) with its legs and grippers locked: 18 joints (torso 2,
# two arms of 7, head 2). Both hands follow their own motions at the highest priority, the torso
# and head keep their posture one level below, and the robot avoids a table (box), a pole
# (cylinder) and itself (arms against torso and head, minus the pairs talos.srdf disables).
# Needs the `robots` extra: pip install ".[robots]"
name: talos_bimanual
description: Talos, two hand tasks over a posture task, a table, a pole and self-collision
units: m

robot:
  urdf:
    path: "example-robot-data:talos_data/robots/talos_reduced.urdf"
    locked_joints: [leg_left_1_joint, leg_left_2_joint, leg_left_3_joint, leg_left_4_joint, leg_left_5_joint,
                    leg_left_6_joint, leg_right_1_joint, leg_right_2_joint, leg_right_3_joint, leg_right_4_joint,
                    leg_right_5_joint, leg_right_6_joint, gripper_left_joint, gripper_right_joint]
  srdf: "example-robot-data:talos_data/srdf/talos.srdf"
  links:   # hand-written capsules (the URDF's collision geometries are meshes)
    - {name: torso, start: {frame: torso_2_link, offset: [-0.06, 0, 0.06]}, end: {frame: torso_2_link, offset: [-0.06, 0, 0.26]}, radius: 0.16}
    - {name: head, start: {frame: head_2_link, offset: [0.02, 0, 0.1]}, end: {frame: head_2_link, offset: [0.02, 0, 0.1]}, radius: 0.12}
    - {name: left_upper_arm, start: arm_left_2_joint, end: arm_left_4_joint, radius: 0.06}
    - {name: left_forearm, start: arm_left_4_joint, end: arm_left_7_joint, radius: 0.05}
    - {name: left_hand, start: arm_left_7_joint, end: gripper_left_base_link, radius: 0.05}
    - {name: right_upper_arm, start: arm_right_2_joint, end: arm_right_4_joint, radius: 0.06}
    - {name: right_forearm, start: arm_right_4_joint, end: arm_right_7_joint, radius: 0.05}
    - {name: right_hand, start: arm_right_7_joint, end: gripper_right_base_link, radius: 0.05}
  self_collision: {pairs: auto, exclude_adjacent: true}

obstacles:
  - {type: box, name: table, center: [0.55, 0.1, -0.23], half_extents: [0.25, 0.5, 0.03]}
  - {type: cylinder, name: pole, base: [-0.3, -0.5, 0.2], top: [0.5, -0.5, 0.2], radius: 0.04}   # a horizontal bar

simulation:
  #                torso      left arm (7)                     right arm (7)                      head
  initial_joints: [0, 0,     0.2, 0.3, 0, -1.3, 0, 0, 0,      -0.2, -0.3, 0, -1.3, 0, 0, 0,      0, 0]
  dt: 0.01
  duration: 4.0

tasks:
  - name: left_hand
    kind: frame
    frame: gripper_left_base_link
    priority: 1
    velocity: [0.05, -0.1, -0.02, 0, 0, 0]      # [m/s, rad/s]: forward, inwards and down over the table
    feedback_gain: 5.0
  - name: right_hand
    kind: position
    frame: gripper_right_base_link
    priority: 1
    velocity: [0.0, -0.05, 0.0]                 # [m/s]: outwards, past the pole
    oscillation: {amplitude: [0.0, 0.0, 0.08], frequency: 0.25}
    feedback_gain: 5.0
  - name: torso_and_head
    kind: posture
    joints: [torso_1_joint, torso_2_joint, head_1_joint, head_2_joint]
    priority: 2
    feedback_gain: 2.0

potential:
  kp: 400.0            # [m^-2]
  threshold: 0.08      # [m]

controllers:
  - {name: minimum_norm, mode: minimum_norm, damping: {method: adaptive, mu: 0.05, epsilon: 0.05}}
  - {name: gradient_projection, mode: gradient_projection, k: 2.0, damping: {method: adaptive, mu: 0.05, epsilon: 0.05}}
  - name: qp_cascade
    mode: qp
    solver: daqp
    k: 0.05
    distance_rows: {form: damper, safe_distance: 0.01, influence_distance: 0.08, xi: 0.1}
