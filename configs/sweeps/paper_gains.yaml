# The Section III scenario over the gains of the paper's potential: where does
# gradient projection avoid the sphere, and what does it cost in joint speed?
# kp scales the product k kp (k = 1 rad^2/s in the base config), lambda is the
# threshold on the gap, and r0 the links' radius; min-norm is the baseline.
#   geoavoid sweep configs/sweeps/paper_gains.yaml
name: paper_gains
description: Section III, gradient projection against min-norm over kp (k kp), lambda and r0
base: ../paper_simulation.yaml     # a run config; its controllers run on every variation
mode: grid
axes:
  - {key: potential.kp, values: [1.0e-5, 3.0e-5, 1.0e-4, 3.0e-4, 1.0e-3]}   # [mm^-2]; the paper config: 1e-4
  - {key: potential.threshold, values: [50, 100, 150, 250, 350]}            # lambda [mm]; the paper: 250
  - {key: "robot.links[*].radius", values: [30, 40, 50]}                    # r0 [mm]; the choice: 40
batch_size: 5
influence_distance: 0.1            # [m], for the samples_inside_influence column
