# The soak as a sweep: 1,000 seeded random scenarios of the Table 1 robot
# (random posture, 1-3 spheres and cylinders near the links, a random task),
# every mode: min-norm, gradient projection, the QP without rows, with
# linearised rows and with the damper. Scenario i is the soak's scenario i
# (python experiments/soak.py --only i reruns one alone).
#   geoavoid sweep configs/sweeps/soak.yaml
name: soak
description: 1,000 random scenarios of the Table 1 robot, every mode
generator: {kind: soak, scenarios: 1000, seed: 0, duration: 0.5}
batch_size: 25
influence_distance: 0.1
