# A seeded family of NEO-like scenes: configs/panda_moving_spheres.yaml with each sphere's start moved by up to
# 0.15 m per axis, its speed in 0.1-0.3 m/s and its direction within 30 degrees of -y; 15 s each, every mode,
# every run measured again with coal between samples (verify: true). Success: no contact, and the hand within
# 1 cm of its target at the end. A draw in which a sphere certainly touches a link that no joint moves (the base
# capsule, the shoulder's centre) is drawn again (avoidable_only), and the report lists it.
#   geoavoid sweep configs/sweeps/moving_spheres_family.yaml
name: moving_spheres_family
description: 30 NEO-like scenes (Panda, two crossing spheres), every mode, verified with coal
base: ../panda_moving_spheres.yaml
generator: {kind: moving_spheres, scenarios: 30, seed: 0, jitter: 0.15, speed: [0.1, 0.3], cone_deg: 30, avoidable_only: true}
verify: true
target_tolerance: 0.01    # [m]
batch_size: 5
influence_distance: 0.3   # [m], as the QPs' rows
