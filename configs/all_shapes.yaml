# Every obstacle shape at once around the paper's robot, a moving ball, and a
# self-collision pair: the Section III motion past a sphere, a table top (box),
# a wall (plane), a bar (capsule) and a column (cylinder); the forearm is also
# kept clear of a short base post (base_post-forearm, found by
# self_collision: auto, which leaves out links that share a frame).
name: all_shapes
description: sphere, cylinder, capsule, box, plane, a moving ball and a self pair around the Table 1 robot
units: mm

robot:
  dh:
    convention: standard   # A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha); joint i turns about z_(i-1)
    theta: home            # the theta column is the zero posture: theta_i = q_i (README: The method)
    angle_unit: deg
    rows:                  # [theta, alpha, d, a]  (paper, Table 1)
      - [0,  -90, 0,     0]
      - [90,  90, 103.5, 0]
      - [90,   0, 0,     262]
      - [90,  90, 0,     0]
      - [0,  -60, 363,   0]
      - [0,   60, 0,     0]
      - [0,    0, 0,     0]
  end_effector: frame_7    # no tool offset in Table 1: the end effector is the wrist
  links:
    - {name: base_post, start: frame_0, end: frame_2, radius: 30, weight: 1.0}
    - {name: upper_arm, start: frame_0, end: frame_3, radius: 40, weight: 1.0}
    - {name: forearm,   start: frame_3, end: frame_5, radius: 40, weight: 0.8}
  joint_limits:
    velocity: [3, 3, 3, 3, 3, 3, 3]   # [rad/s]
  self_collision: {pairs: auto, exclude_adjacent: true}

obstacles:
  - {type: sphere,   name: sphere, center: [-230, 170, -100], radius: 100}
  - {type: box,      name: table, center: [-300, 560, -130], half_extents: [120, 100, 40], rpy: [0, 0, pi/12]}
  - {type: plane,    name: wall, point: [0, 660, 0], normal: [0, -1, 0]}      # the solid is y > 660 mm
  - {type: capsule,  name: bar, start: [-450, 320, 210], end: [-100, 320, 210], radius: 20}
  - {type: cylinder, name: column, base: [-480, 380, -200], top: [-480, 380, 300], radius: 40}
  - type: sphere
    name: ball
    center: [-500, 500, 300]
    radius: 40
    motion: {waypoints: [[0, 0, 0, 0], [1, 120, 0, -100], [2, 120, 0, -100]]}   # [s, mm, mm, mm] from the centre above

task:
  initial_joints: [0, pi/10, 9*pi/10, pi/6, 0, pi/2, 0]
  velocity: [20, 0, -50, 0, 0, 0]
  feedback_gain: 2
  dt: 0.005
  duration: 2.0

potential: {kp: 1.0e-4, threshold: 150, threshold_on: gap}

controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 1.0, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - name: qp_damper
    mode: qp
    solver: daqp
    k: 0.01
    distance_rows: {form: damper, safe_distance: 10, influence_distance: 60, xi: 100}
  - name: qp_cbf
    mode: qp
    solver: daqp
    k: 0.01
    distance_rows: {form: cbf, safe_distance: 10, influence_distance: 60, gamma: 4}   # gamma = 2 would be the damper above: xi / (d_in - d_s)
