# The same controllers on the Franka Panda of example-robot-data (7 DOF, fingers
# locked), with capsule links and several obstacles. Needs the `robots` extra:
#   pip install ".[robots]"
name: panda_obstacles
description: Franka Panda URDF, three capsule links, two spheres and a vertical column
units: m

robot:
  urdf:
    path: "example-robot-data:panda_description/urdf/panda.urdf"
    locked_joints: [panda_finger_joint1, panda_finger_joint2]
  end_effector: panda_hand
  links:                       # capsules between URDF frame origins (choice of radii)
    - {name: upper_arm, start: panda_link2, end: panda_link4, radius: 0.07}
    - {name: forearm,   start: panda_link4, end: panda_link6, radius: 0.06}
    - {name: wrist,     start: panda_link6, end: panda_hand,  radius: 0.05}

obstacles:
  - {type: sphere,   name: ball,   center: [0.1, 0.1, 0.55], radius: 0.06}
  - {type: sphere,   name: lamp,   center: [-0.05, -0.15, 0.75], radius: 0.05}
  - {type: cylinder, name: column, base: [0.35, 0.13, 0.0], top: [0.35, 0.13, 0.9], radius: 0.04}

task:
  initial_joints: [0, -pi/4, 0, -3*pi/4, 0, pi/2, pi/4]   # the usual "ready" posture [rad]
  velocity: [0.05, 0.0, -0.08, 0, 0, 0]                 # [m/s, rad/s]
  feedback_gain: 5.0                                   # [1/s]
  dt: 0.005
  duration: 2.0

potential:
  kp: 100.0            # [m^-2]
  threshold: 0.15      # [m]
  threshold_on: gap

controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 2.0}
  - name: qp_damper
    mode: qp
    solver: daqp
    k: 0.01
    distance_rows: {form: damper, safe_distance: 0.01, influence_distance: 0.06, xi: 0.1}
