# A mobile manipulator: Tiago (example-robot-data) on a planar base joint (x, y, yaw), torso lift,
# a 7-joint arm and the head; the wheels are locked (the planar joint stands for the base's
# motion). The tool reaches a target on a table beyond the arm's reach, so the base has to drive,
# and the forearm passes a pillar on the way. The planar joint has no position limits: it is in
# the QP's box through its speed limit only (default_speed_limit, the URDF gives none).
# Needs the `robots` extra: pip install ".[robots]"
name: tiago_base_and_arm
description: Tiago with a planar base reaching over a table past a pillar
units: m

robot:
  urdf:
    path: "example-robot-data:tiago_description/robots/tiago_no_hand.urdf"
    root_joint: planar
    locked_joints: [wheel_left_joint, wheel_right_joint]
  links:
    - {name: base, start: {frame: base_link, offset: [0, 0, 0.05]}, end: {frame: base_link, offset: [0, 0, 0.05]}, radius: 0.28}
    - {name: torso, start: {frame: base_link, offset: [-0.06, 0, 0.3]}, end: {frame: torso_lift_link, offset: [0, 0, -0.1]}, radius: 0.16}
    - {name: upper_arm, start: arm_3_joint, end: arm_4_joint, radius: 0.06}
    - {name: forearm, start: arm_4_joint, end: arm_6_joint, radius: 0.05}
    - {name: wrist, start: arm_6_joint, end: arm_tool_link, radius: 0.05}
  self_collision: {pairs: auto, exclude_adjacent: true}

obstacles:
  - {type: cylinder, name: pillar, base: [0.5, -0.74, 0.0], top: [0.5, -0.74, 1.6], radius: 0.05}
  - {type: box, name: table, center: [1.35, -0.45, 0.35], half_extents: [0.25, 0.4, 0.35]}

simulation:
  #               base x, y, cos, sin   torso  arm (7)                head (2)
  initial_joints: [0, 0, 1, 0,          0.15,  0, 0, 0, 0, 0, 0, 0,   0, 0]
  dt: 0.01
  duration: 4.0

tasks:
  - name: tool
    kind: position
    frame: arm_tool_link
    target: {position: [1.2, -0.5, 0.85]}    # [m], over the table
    feedback_gain: 1.0                       # [1/s]
  - name: torso_and_head
    kind: posture
    joints: [torso_lift_joint, head_1_joint, head_2_joint]
    priority: 2
    feedback_gain: 1.0

potential:
  kp: 400.0            # [m^-2]
  threshold: 0.1       # [m]

controllers:
  - {name: minimum_norm, mode: minimum_norm, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - {name: gradient_projection, mode: gradient_projection, k: 2.0, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - name: qp_cascade
    mode: qp
    solver: daqp
    k: 0.05
    default_speed_limit: 1.0    # [m/s, rad/s] of the planar base, which has no speed limit in the URDF
    distance_rows: {form: damper, safe_distance: 0.01, influence_distance: 0.1, xi: 0.1}
