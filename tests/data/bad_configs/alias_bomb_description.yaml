# expect key: 
# expect message: expands to more than 1,000,000 values
# Liu, Liang, Sun, Jiang: "Research on Obstacle Avoidance of Redundant Robots
# Based on Geometric Models", Section III (simulation, Fig. 5).
# Every number from the paper is marked (paper); the choices it does not make
# are marked (choice) with the reason.
x0: &x0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]
x1: &x1 [*x0, *x0, *x0, *x0, *x0, *x0, *x0, *x0, *x0, *x0]
x2: &x2 [*x1, *x1, *x1, *x1, *x1, *x1, *x1, *x1, *x1, *x1]
x3: &x3 [*x2, *x2, *x2, *x2, *x2, *x2, *x2, *x2, *x2, *x2]
x4: &x4 [*x3, *x3, *x3, *x3, *x3, *x3, *x3, *x3, *x3, *x3]
x5: &x5 [*x4, *x4, *x4, *x4, *x4, *x4, *x4, *x4, *x4, *x4]
x6: &x6 [*x5, *x5, *x5, *x5, *x5, *x5, *x5, *x5, *x5, *x5]
x7: &x7 [*x6, *x6, *x6, *x6, *x6, *x6, *x6, *x6, *x6, *x6]
x8: &x8 [*x7, *x7, *x7, *x7, *x7, *x7, *x7, *x7, *x7, *x7]
x9: &x9 [*x8, *x8, *x8, *x8, *x8, *x8, *x8, *x8, *x8, *x8]
name: paper_simulation
description: *x9
units: mm            # lengths, linear velocities and kp below are in mm (kp in mm^-2)
paper_figure: true   # also write fig5.png: the paper's Fig. 5 (centre distances, u1/f1/u2/f2)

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
  links:                   # key points S = frame_0, E = frame_3, W = frame_5
    - {name: upper_arm, start: frame_0, end: frame_3, radius: 40, weight: 1.0}  # r0 = 40 mm (choice), weight (paper, eq. 17b)
    - {name: forearm,   start: frame_3, end: frame_5, radius: 40, weight: 0.8}  # r0 = 40 mm (choice), weight 0.8 (paper)

obstacles:
  - {type: sphere, name: sphere, center: [-230, 170, -100], radius: 100}  # (paper)

task:
  initial_joints: [0, pi/10, 9*pi/10, pi/6, 0, pi/2, 0]   # [rad] (paper)
  velocity: [20, 0, -50, 0, 0, 0]                        # [mm/s, rad/s] (paper)
  feedback_gain: 0        # [1/s] open loop, as in the paper
  dt: 0.005               # [s] 5 ms (paper)
  duration: 2.0           # [s] (paper)

potential:
  kp: 1.0e-4              # [mm^-2] = 100 m^-2 (choice: the paper gives no kp; only k*kp matters)
  threshold: 250          # lambda [mm] (paper)
  threshold_on: gap       # eq. 16 applies lambda to the surface gap (choice; 'centre' also offered)

controllers:
  - {name: minimum_norm, mode: minimum_norm}                # u1, f1
  - {name: gradient_projection, mode: gradient_projection, k: 1.0}   # u2, f2; k > 0 [rad^2/s] (choice)
