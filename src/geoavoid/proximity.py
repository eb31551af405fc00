r"""Distances of every (link, obstacle) pair at one configuration, with gradients.

For each pair this evaluates two distances, both with their gradient in q:

* the **surface gap** ``gap`` [m], exact (:mod:`geoavoid.geometry.distance`),
  negative when a link penetrates an obstacle;
* the **centre distance** ``centre`` [m], from the link's axis segment to the
  obstacle's core: the sphere centre, or the cylinder's axis segment. These
  are the paper's :math:`d_1, d_2` (Fig. 5); for a sphere
  :math:`\text{gap} = \text{centre} - r - r_0`.

Gradients follow :math:`\nabla_q d = -n^T \big((1-t^*) J_a + t^* J_b\big)` with
the witness parameter :math:`t^*` held fixed, :math:`J_a, J_b` the
translational Jacobians of the segment ends [m/rad].
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .geometry.distance import (
    Proximity,
    _any_perpendicular,
    _unit,
    capsule_cylinder,
    capsule_sphere,
    segment_segment_parameters,
)
from .geometry.shapes import Cylinder, Obstacle, Sphere
from .robot import KinematicState, LinkSpec


class PairDistances(NamedTuple):
    """Distances of all P = links x obstacles pairs (link-major order).

    Attributes:
        gap: Surface gap [m], shape (P,).
        gap_gradient: :math:`\\nabla_q` gap [m/rad], shape (P, nv).
        centre: Centre distance [m], shape (P,).
        centre_gradient: :math:`\\nabla_q` centre [m/rad], shape (P, nv).
        gap_proximity: Witness points, normals and parameters of the gaps.
    """

    gap: np.ndarray
    gap_gradient: np.ndarray
    centre: np.ndarray
    centre_gradient: np.ndarray
    gap_proximity: Proximity


def _gradient(normal: np.ndarray, t: np.ndarray, J_a: np.ndarray, J_b: np.ndarray) -> np.ndarray:
    J_point = (1.0 - t)[:, None, None] * J_a + t[:, None, None] * J_b  # [m/rad]
    return -np.einsum("pi,pij->pj", normal, J_point)


class PairModel:
    """The (link, obstacle) pairs of a scenario and their batched evaluation.

    Args:
        links: Capsule links of the robot, in the robot's order.
        obstacles: Obstacles, each a :class:`Sphere` or :class:`Cylinder`.
    """

    def __init__(self, links: Sequence[LinkSpec], obstacles: Sequence[Obstacle]) -> None:
        self.links = tuple(links)
        self.obstacles = tuple(obstacles)
        n_links, n_obstacles = len(self.links), len(self.obstacles)
        self.n_pairs = n_links * n_obstacles
        self.names = tuple(f"{lk.name}-{ob.name}" for lk in self.links for ob in self.obstacles)
        self.link_index = np.repeat(np.arange(n_links), n_obstacles)
        self.obstacle_index = np.tile(np.arange(n_obstacles), n_links)
        self.r0 = np.array([lk.radius for lk in self.links])[self.link_index]
        kinds = np.array([ob.kind for ob in self.obstacles])[self.obstacle_index] if n_obstacles else np.array([])
        self.sphere_pairs = np.flatnonzero(kinds == "sphere")
        self.cylinder_pairs = np.flatnonzero(kinds == "cylinder")
        spheres = [self.obstacles[i] for i in self.obstacle_index[self.sphere_pairs]]
        cylinders = [self.obstacles[i] for i in self.obstacle_index[self.cylinder_pairs]]
        self._sphere_center = np.array([s.center for s in spheres if isinstance(s, Sphere)]).reshape(-1, 3)
        self._sphere_radius = np.array([s.radius for s in spheres], dtype=float)
        self._cyl_base = np.array([c.base for c in cylinders if isinstance(c, Cylinder)]).reshape(-1, 3)
        self._cyl_top = np.array([c.top for c in cylinders if isinstance(c, Cylinder)]).reshape(-1, 3)
        self._cyl_radius = np.array([c.radius for c in cylinders], dtype=float)
        self.obstacle_radius = np.zeros(self.n_pairs)
        self.obstacle_radius[self.sphere_pairs] = self._sphere_radius
        self.obstacle_radius[self.cylinder_pairs] = self._cyl_radius

    def _spheres_fast(self, a, b, J_a, J_b) -> PairDistances | None:
        """All-sphere scenes: the clamped projection and its gradient in a few array calls.

        Same formulas as :func:`~geoavoid.geometry.distance.capsule_sphere`; returns
        None when a sphere centre lies on a link axis (the plain path then picks
        the normal).
        """
        c = self._sphere_center
        u = b - a
        uu = np.einsum("ij,ij->i", u, u)
        t = np.einsum("ij,ij->i", c - a, u) / np.where(uu > 0.0, uu, 1.0)
        np.clip(t, 0.0, 1.0, out=t)
        p = a + t[:, None] * u
        diff = c - p
        centre = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        if centre.min(initial=np.inf) < 1e-15:
            return None
        n = diff / centre[:, None]
        J_point = J_a + t[:, None, None] * (J_b - J_a)  # [m/rad]
        gradient = -np.matmul(n[:, None, :], J_point)[:, 0, :]
        gap = centre - self._sphere_radius - self.r0
        r0 = self.r0[:, None]
        proximity = Proximity(gap, p + r0 * n, c - self._sphere_radius[:, None] * n, n, t)
        return PairDistances(gap, gradient, centre, gradient, proximity)

    def evaluate(self, kin: KinematicState, fast: bool = True) -> PairDistances:
        """Gaps and centre distances of every pair at the state ``kin``.

        Args:
            kin: Kinematics of the robot.
            fast: Take the lean path for all-sphere scenes (same numbers to
                rounding); False always runs the general kernels.
        """
        if fast and len(self.cylinder_pairs) == 0 and self.n_pairs:
            i, j = kin.start_index[self.link_index], kin.end_index[self.link_index]
            result = self._spheres_fast(kin.points[i], kin.points[j], kin.J_points[i], kin.J_points[j])
            if result is not None:
                return result
        return self._evaluate_plain(kin)

    def _evaluate_plain(self, kin: KinematicState) -> PairDistances:
        """The general path: batched kernels per obstacle kind."""
        P = self.n_pairs
        nv = kin.J.shape[1]
        a = kin.segment_start[self.link_index]
        b = kin.segment_end[self.link_index]
        J_a = kin.J_start[self.link_index]
        J_b = kin.J_end[self.link_index]
        gap = np.empty(P)
        centre = np.empty(P)
        normal = np.empty((P, 3))
        t = np.empty(P)
        point_link = np.empty((P, 3))
        point_obstacle = np.empty((P, 3))
        centre_gradient = np.empty((P, nv))
        s_idx, c_idx = self.sphere_pairs, self.cylinder_pairs
        if len(s_idx):
            prox = capsule_sphere(a[s_idx], b[s_idx], self.r0[s_idx], self._sphere_center, self._sphere_radius)
            gap[s_idx], normal[s_idx], t[s_idx] = prox.distance, prox.normal, prox.t
            point_link[s_idx], point_obstacle[s_idx] = prox.point_link, prox.point_obstacle
            centre[s_idx] = prox.distance + self._sphere_radius + self.r0[s_idx]
        if len(c_idx):
            prox = capsule_cylinder(a[c_idx], b[c_idx], self.r0[c_idx], self._cyl_base, self._cyl_top, self._cyl_radius)
            gap[c_idx], normal[c_idx], t[c_idx] = prox.distance, prox.normal, prox.t
            point_link[c_idx], point_obstacle[c_idx] = prox.point_link, prox.point_obstacle
            s, u = segment_segment_parameters(a[c_idx], b[c_idx], self._cyl_base, self._cyl_top)
            p = a[c_idx] + s[:, None] * (b[c_idx] - a[c_idx])
            core = self._cyl_base + u[:, None] * (self._cyl_top - self._cyl_base)
            n_c, centre[c_idx] = _unit(core - p, lambda: _any_perpendicular(b[c_idx] - a[c_idx]))
            centre_gradient[c_idx] = _gradient(n_c, s, J_a[c_idx], J_b[c_idx])
        gap_gradient = _gradient(normal, t, J_a, J_b)
        if len(s_idx):
            centre_gradient[s_idx] = gap_gradient[s_idx]
        return PairDistances(
            gap=gap,
            gap_gradient=gap_gradient,
            centre=centre,
            centre_gradient=centre_gradient,
            gap_proximity=Proximity(gap, point_link, point_obstacle, normal, t),
        )
