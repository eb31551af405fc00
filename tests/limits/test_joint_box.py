"""The joint box against its formula written out: clip((q_lim - q) / dt, +-qdot_max), then the acceleration box."""

from __future__ import annotations

import numpy as np

from geoavoid.limits.joint_box import joint_box, velocity_bounds
from geoavoid.solvers.layout import UNBOUNDED


def test_velocity_bounds_are_the_clipped_position_steps():
    rng = np.random.default_rng(5)
    nv, dt = 7, 0.01
    q_min, q_max = -rng.uniform(1, 2, nv), rng.uniform(1, 2, nv)
    qdot_max = rng.uniform(0.5, 2, nv)
    qdot_max[0] = np.inf  # no speed limit: capped at UNBOUNDED
    for _ in range(50):
        q = rng.uniform(-2.5, 2.5, nv)  # inside and outside the position limits
        lb, ub = velocity_bounds(q, q_min, q_max, qdot_max, dt)
        v = np.minimum(qdot_max, UNBOUNDED)
        lower, upper = np.clip((q_min - q) / dt, -v, v), np.clip((q_max - q) / dt, -v, v)
        np.testing.assert_array_equal(ub, upper)
        np.testing.assert_array_equal(lb, np.minimum(lower, upper))
        assert np.all(lb <= ub)


def test_joint_box_with_acceleration_limits_stays_within_a_dt_of_the_previous_command():
    rng = np.random.default_rng(6)
    nv, dt = 5, 0.01
    q_min, q_max, qdot_max, qddot_max = -np.ones(nv), np.ones(nv), np.full(nv, 2.0), np.full(nv, 10.0)
    for _ in range(50):
        q, previous = rng.uniform(-1.2, 1.2, nv), rng.uniform(-2, 2, nv)
        limits = np.vstack([q_min, q_max, qdot_max, qddot_max, previous])
        lb, ub = np.empty(nv), np.empty(nv)
        joint_box(q, limits, dt, lb, ub)
        box_lb, box_ub = velocity_bounds(q, q_min, q_max, qdot_max, dt)
        step = qddot_max * dt
        assert np.all(lb <= ub)
        assert np.all(lb >= previous - step - 1e-15) and np.all(ub <= previous + step + 1e-15)
        meets = (np.maximum(box_lb, previous - step) <= np.minimum(box_ub, previous + step))
        np.testing.assert_array_equal(lb[meets], np.maximum(box_lb, previous - step)[meets])
        np.testing.assert_array_equal(ub[meets], np.minimum(box_ub, previous + step)[meets])
