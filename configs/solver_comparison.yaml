# Solver comparison: both paper scenarios and a cylinder scenario, every mode,
# every installed QP solver. Run with:  geoavoid compare configs/solver_comparison.yaml
name: solver_comparison
description: min-norm, gradient projection and three QP variants over every installed solver
units: mm                        # of the lengths below (distance rows, influence distance)
scenarios:                       # relative to this file; their own controllers are ignored
  - paper_simulation.yaml
  - paper_experiment.yaml
  - cylinder_vertical.yaml
solvers: installed               # or a list of qpsolvers names: [osqp, proxqp, quadprog, daqp, clarabel, piqp]
solver_settings:                 # per solver, named settings profiles (solver defaults when absent)
  osqp:
    default: {eps_abs: 1.0e-9, eps_rel: 1.0e-9, polish: true, max_iter: 100000, adaptive_rho: true}
  proxqp:
    default: {eps_abs: 1.0e-9}
  piqp:
    default: {eps_abs: 1.0e-9, eps_rel: 1.0e-9}
  clarabel:
    default: {tol_gap_abs: 1.0e-10, tol_gap_rel: 1.0e-10, tol_feas: 1.0e-10}
influence_distance: 100          # [mm] for the samples_inside_influence metric
controllers:
  - {name: minimum_norm, mode: minimum_norm}
  - {name: gradient_projection, mode: gradient_projection, k: 1.0}
  - {name: qp, mode: qp, k: 1.0}                                        # = gradient projection (W = I, no rows)
  # With the rows the potential can be weak (k = 0.001, too weak alone: the
  # links would hit the obstacle); the rows keep the gap above safe_distance.
  - name: qp_linearized
    mode: qp
    k: 0.001
    distance_rows: {form: linearized, safe_distance: 10, influence_distance: 100}   # [mm]
  - name: qp_damper
    mode: qp
    k: 0.001
    distance_rows: {form: damper, safe_distance: 10, influence_distance: 100, xi: 50}   # [mm], xi [mm/s]
