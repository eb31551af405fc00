# Whole-body comparison: the three whole-body scenarios, min-norm and gradient projection with the
# task stack, and the QP cascade on every installed solver. Needs the `robots` extra. Run with:
#   geoavoid compare configs/wholebody_comparison.yaml
name: wholebody_comparison
description: the task stack on Talos, the Panda with its URDF capsules and Tiago, every mode and solver
units: m
scenarios:
  - talos_bimanual.yaml
  - panda_moving_obstacles.yaml
  - tiago_base_and_arm.yaml
solvers: installed
influence_distance: 0.1        # [m] for the samples_inside_influence metric
controllers:
  - {name: minimum_norm, mode: minimum_norm, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - {name: gradient_projection, mode: gradient_projection, k: 1.0, damping: {method: adaptive, mu: 0.05, epsilon: 0.02}}
  - name: qp_cascade
    mode: qp
    k: 0.05
    default_speed_limit: 1.0
    distance_rows: {form: damper, safe_distance: 0.01, influence_distance: 0.1, xi: 0.5}
