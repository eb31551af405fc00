# A sphere falls through the upper arm of the paper's robot while the end
# effector holds still (task velocity zero, feedback on). Min-norm does not
# move, so the sphere goes through the link; the QP with damper rows and their
# feed-forward term (n . v_B: the obstacle's own motion) swings the elbow out of
# the way and keeps the gap above the safe distance while the hand stays put.
name: moving_sphere
description: a sphere moving at 150 mm/s through the upper arm of a robot that holds its end effector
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
    - {name: upper_arm, start: frame_0, end: frame_3, radius: 40, weight: 1.0}
    - {name: forearm,   start: frame_3, end: frame_5, radius: 40, weight: 0.8}
  joint_limits:
    velocity: [3, 3, 3, 3, 3, 3, 3]   # [rad/s]: hard distance rows need speed limits

obstacles:
  - type: sphere
    name: ball
    center: [-118, 92, 330]           # above the middle of the upper arm
    radius: 50
    motion: {velocity: [0, 0, -150]}  # [mm/s]: through the link at about t = 1.6 s

task:
  initial_joints: [0, pi/10, 9*pi/10, pi/6, 0, pi/2, 0]
  velocity: [0, 0, 0, 0, 0, 0]        # hold the end effector
  feedback_gain: 5                    # [1/s]
  dt: 0.005
  duration: 4.0

potential: {kp: 1.0e-4, threshold: 100, threshold_on: gap}

controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 1.0, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - name: qp_damper
    mode: qp
    solver: daqp
    k: 0.001
    distance_rows: {form: damper, safe_distance: 10, influence_distance: 80, xi: 100}
