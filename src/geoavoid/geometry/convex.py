r"""The exact signed distance between a segment and a convex polytope: GJK where separated, SAT where not.

The polytope P is given by its vertices :math:`V_i` and its facets
:math:`n_f \cdot x \le b_f` (unit outward normals), the segment S by its end
points A, B, all in one frame [m].

* **Separated** (GJK, Gilbert, Johnson and Keerthi 1988): the closest point
  v of the Minkowski difference :math:`D = P - S` to the origin, found on
  simplices of support points :math:`w = V_i - S_j` (:math:`i =
  \arg\max_i -v \cdot V_i`, :math:`j = \arg\max_j v \cdot S_j`); on a
  polytope the iteration ends exactly when a support point repeats (or when
  :math:`|v|^2 - v \cdot w \le 10^{-13} |v|^2`). :math:`d = |v|`, the witness
  points are the simplex's barycentric combinations, the normal (from the
  segment to P) :math:`v / |v|`.
* **Touching or intersecting** (:math:`d \le 10^{-12}` m): the penetration
  depth, the least translation of S that separates it from P, is
  :math:`\min_n h_P(n) - \min(n \cdot A, n \cdot B)` over the facet normals
  of D: P's facet normals (:math:`h_P(n_f) = b_f`) and
  :math:`\pm (e \times (B - A)) / |e \times (B - A)|` for P's edge
  directions e (the separating-axis theorem; this candidate set holds every
  facet normal of D, so the minimum is exact, as EPA's would be). The
  segment's witness is its point deepest along that axis, the normal (from the
  segment to P) minus the axis.

Data layout (one flat float row, :func:`polytope_data`): ``[nv, nf, ne,
V (nv x 3), facets (nf x 4: n, b), edges (ne x 3 unit directions)]``.
"""

from __future__ import annotations

import math

import numpy as np

from .._compiled import njit

#: Distances at or below this [m] are treated as touching (the SAT depth is used).
TOUCHING = 1e-12


def polytope_data(vertices: np.ndarray) -> np.ndarray:
    """The flat row ``[nv, nf, ne, V, facets, edges]`` of the convex hull of ``vertices`` (n, 3) [m] (Qhull).

    Facets of Qhull's triangulation that share a plane are merged (one normal
    each); edges are the hull's unique edge directions.

    Raises:
        ValueError: When the points span no volume (Qhull's words).
    """
    from scipy.spatial import ConvexHull

    pts = np.asarray(vertices, dtype=float).reshape(-1, 3)
    hull = ConvexHull(pts)
    used = np.unique(hull.simplices)
    V = pts[used]
    remap = {int(v): k for k, v in enumerate(used)}
    planes = hull.equations  # n.x + c <= 0 inside, n unit
    facets = np.column_stack([planes[:, :3], -planes[:, 3]])
    facets = np.unique(np.round(facets, 12), axis=0)
    edges = set()
    for tri in hull.simplices:
        for a, b in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            edges.add((min(remap[int(a)], remap[int(b)]), max(remap[int(a)], remap[int(b)])))
    dirs = np.array([V[b] - V[a] for a, b in sorted(edges)])
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    # One direction per line: e and -e give the same candidate axes.
    dirs *= np.where(dirs[:, [0]] < 0, -1.0, 1.0)
    dirs = np.unique(np.round(dirs, 12), axis=0)
    return np.concatenate([[len(V), len(facets), len(dirs)], V.ravel(), facets.ravel(), dirs.ravel()])


@njit
def _closest_on_simplex(W, n, lam):  # noqa: ANN001, ANN202 - compiled
    """Closest point to the origin of the hull of W[:n] (n <= 4); barycentric weights into ``lam``.

    Returns (x, y, z, inside): inside when n == 4 and the origin is in the tetrahedron.
    """
    for k in range(4):
        lam[k] = 0.0
    if n == 1:
        lam[0] = 1.0
        return W[0, 0], W[0, 1], W[0, 2], False
    if n == 2:
        ux, uy, uz = W[1, 0] - W[0, 0], W[1, 1] - W[0, 1], W[1, 2] - W[0, 2]
        uu = ux * ux + uy * uy + uz * uz
        s = -(W[0, 0] * ux + W[0, 1] * uy + W[0, 2] * uz) / uu if uu > 0.0 else 0.0
        s = min(max(s, 0.0), 1.0)
        lam[0], lam[1] = 1.0 - s, s
        return W[0, 0] + s * ux, W[0, 1] + s * uy, W[0, 2] + s * uz, False
    if n == 3:  # the indices as computed integers: literal ones would compile a second specialization (0.4 s)
        return _closest_on_triangle(W, n - 3, n - 2, n - 1, lam)
    # n == 4: the origin inside, or the nearest of the faces it lies beyond
    best = math.inf
    bx, by, bz = 0.0, 0.0, 0.0
    tmp = np.zeros(4)
    best_lam = np.zeros(4)
    outside_any = False
    faces = ((0, 1, 2, 3), (0, 1, 3, 2), (0, 2, 3, 1), (1, 2, 3, 0))
    for f in faces:
        i, j, k, o = f
        # the face's normal, oriented away from the opposite vertex
        e1x, e1y, e1z = W[j, 0] - W[i, 0], W[j, 1] - W[i, 1], W[j, 2] - W[i, 2]
        e2x, e2y, e2z = W[k, 0] - W[i, 0], W[k, 1] - W[i, 1], W[k, 2] - W[i, 2]
        nx, ny, nz = e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x
        so = nx * (W[o, 0] - W[i, 0]) + ny * (W[o, 1] - W[i, 1]) + nz * (W[o, 2] - W[i, 2])
        sp = -(nx * W[i, 0] + ny * W[i, 1] + nz * W[i, 2])  # the origin's side
        if so * sp < 0.0 or so == 0.0:  # the origin beyond this face (or a flat tetrahedron)
            outside_any = True
            x, y, z, _ = _closest_on_triangle(W, i, j, k, tmp)
            d2 = x * x + y * y + z * z
            if d2 < best:
                best, bx, by, bz = d2, x, y, z
                for m in range(4):
                    best_lam[m] = tmp[m]
    if not outside_any:
        return 0.0, 0.0, 0.0, True
    for m in range(4):
        lam[m] = best_lam[m]
    return bx, by, bz, False


@njit
def _closest_on_triangle(W, ia, ib, ic, lam):  # noqa: ANN001, ANN202 - compiled
    """Closest point to the origin of triangle W[ia], W[ib], W[ic] (Ericson 5.1.5); weights into lam[ia, ib, ic]."""
    for k in range(4):
        lam[k] = 0.0
    ax, ay, az = W[ia, 0], W[ia, 1], W[ia, 2]
    abx, aby, abz = W[ib, 0] - ax, W[ib, 1] - ay, W[ib, 2] - az
    acx, acy, acz = W[ic, 0] - ax, W[ic, 1] - ay, W[ic, 2] - az
    apx, apy, apz = -ax, -ay, -az
    d1 = abx * apx + aby * apy + abz * apz
    d2 = acx * apx + acy * apy + acz * apz
    if d1 <= 0.0 and d2 <= 0.0:
        lam[ia] = 1.0
        return ax, ay, az, False
    bpx, bpy, bpz = -W[ib, 0], -W[ib, 1], -W[ib, 2]
    d3 = abx * bpx + aby * bpy + abz * bpz
    d4 = acx * bpx + acy * bpy + acz * bpz
    if d3 >= 0.0 and d4 <= d3:
        lam[ib] = 1.0
        return W[ib, 0], W[ib, 1], W[ib, 2], False
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        lam[ia], lam[ib] = 1.0 - v, v
        return ax + v * abx, ay + v * aby, az + v * abz, False
    cpx, cpy, cpz = -W[ic, 0], -W[ic, 1], -W[ic, 2]
    d5 = abx * cpx + aby * cpy + abz * cpz
    d6 = acx * cpx + acy * cpy + acz * cpz
    if d6 >= 0.0 and d5 <= d6:
        lam[ic] = 1.0
        return W[ic, 0], W[ic, 1], W[ic, 2], False
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        lam[ia], lam[ic] = 1.0 - w, w
        return ax + w * acx, ay + w * acy, az + w * acz, False
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        lam[ib], lam[ic] = 1.0 - w, w
        return (W[ib, 0] + w * (W[ic, 0] - W[ib, 0]), W[ib, 1] + w * (W[ic, 1] - W[ib, 1]),
                W[ib, 2] + w * (W[ic, 2] - W[ib, 2]), False)  # fmt: skip
    denom = va + vb + vc
    if denom == 0.0:  # a degenerate triangle: its vertex a
        lam[ia] = 1.0
        return ax, ay, az, False
    v, w = vb / denom, vc / denom
    lam[ia], lam[ib], lam[ic] = 1.0 - v - w, v, w
    return ax + abx * v + acx * w, ay + aby * v + acy * w, az + abz * v + acz * w, False


@njit
def segment_polytope(A, B, data, off):  # noqa: ANN001, ANN201 - compiled
    """Signed distance [m] of segment A-B to the polytope at ``data[off:]``; (d, t, q (3 floats), n (3 floats)).

    t is the segment's witness parameter, q P's witness point and n the unit
    normal from the segment to P; d < 0 is minus the penetration depth.
    """
    nv, nf, ne = int(data[off]), int(data[off + 1]), int(data[off + 2])
    v0 = off + 3
    f0 = v0 + 3 * nv
    e0 = f0 + 4 * nf
    S = ((A[0], A[1], A[2]), (B[0], B[1], B[2]))
    W = np.empty((4, 3))
    vi = np.empty(4, dtype=np.int64)
    sj = np.empty(4, dtype=np.int64)
    lam = np.zeros(4)
    # start from vertex 0 against end A
    n = 1
    vi[0], sj[0] = 0, 0
    for x in range(3):
        W[0, x] = data[v0 + x] - S[0][x]
    vx, vy, vz = W[0, 0], W[0, 1], W[0, 2]
    lam[0] = 1.0
    inside = False
    for _ in range(128):
        vv = vx * vx + vy * vy + vz * vz
        if vv <= TOUCHING * TOUCHING:
            inside = True
            break
        best, i = -math.inf, 0  # support of P in -v
        for k in range(nv):
            s = -(vx * data[v0 + 3 * k] + vy * data[v0 + 3 * k + 1] + vz * data[v0 + 3 * k + 2])
            if s > best:
                best, i = s, k
        j = 0 if vx * A[0] + vy * A[1] + vz * A[2] >= vx * B[0] + vy * B[1] + vz * B[2] else 1
        wx = data[v0 + 3 * i] - S[j][0]
        wy = data[v0 + 3 * i + 1] - S[j][1]
        wz = data[v0 + 3 * i + 2] - S[j][2]
        repeated = False
        for k in range(n):
            if vi[k] == i and sj[k] == j:
                repeated = True
        if repeated or vv - (vx * wx + vy * wy + vz * wz) <= 1e-13 * vv:
            break
        vi[n], sj[n] = i, j
        W[n, 0], W[n, 1], W[n, 2] = wx, wy, wz
        n += 1
        vx, vy, vz, inside = _closest_on_simplex(W, n, lam)
        if inside:
            break
        m = 0  # keep the vertices with weight
        for k in range(n):
            if lam[k] > 0.0:
                W[m, 0], W[m, 1], W[m, 2] = W[k, 0], W[k, 1], W[k, 2]
                vi[m], sj[m], lam[m] = vi[k], sj[k], lam[k]
                m += 1
        n = m
    if not inside:
        d = math.sqrt(vx * vx + vy * vy + vz * vz)
        if d > TOUCHING:
            t, qx, qy, qz = 0.0, 0.0, 0.0, 0.0
            for k in range(n):
                t += lam[k] * sj[k]
                qx += lam[k] * data[v0 + 3 * vi[k]]
                qy += lam[k] * data[v0 + 3 * vi[k] + 1]
                qz += lam[k] * data[v0 + 3 * vi[k] + 2]
            return d, t, qx, qy, qz, vx / d, vy / d, vz / d
    # touching or intersecting: the least separating translation over D's facet normals
    ux, uy, uz = B[0] - A[0], B[1] - A[1], B[2] - A[2]
    ulen = math.sqrt(ux * ux + uy * uy + uz * uz)
    depth, ax_x, ax_y, ax_z = math.inf, 0.0, 0.0, 1.0
    for f in range(nf):
        nx, ny, nz, b = data[f0 + 4 * f], data[f0 + 4 * f + 1], data[f0 + 4 * f + 2], data[f0 + 4 * f + 3]
        h = b - min(nx * A[0] + ny * A[1] + nz * A[2], nx * B[0] + ny * B[1] + nz * B[2])
        if h < depth:
            depth, ax_x, ax_y, ax_z = h, nx, ny, nz
    if ulen > 0.0:
        for e in range(ne):
            ex, ey, ez = data[e0 + 3 * e], data[e0 + 3 * e + 1], data[e0 + 3 * e + 2]
            cx, cy, cz = ey * uz - ez * uy, ez * ux - ex * uz, ex * uy - ey * ux
            cn = math.sqrt(cx * cx + cy * cy + cz * cz)
            if cn <= 1e-9 * ulen:
                continue
            cx, cy, cz = cx / cn, cy / cn, cz / cn
            hi, lo = -math.inf, math.inf  # P's extent along the axis
            for k in range(nv):
                s = cx * data[v0 + 3 * k] + cy * data[v0 + 3 * k + 1] + cz * data[v0 + 3 * k + 2]
                hi = max(hi, s)
                lo = min(lo, s)
            sa, sb = cx * A[0] + cy * A[1] + cz * A[2], cx * B[0] + cy * B[1] + cz * B[2]
            h_plus = hi - min(sa, sb)  # move the segment along +axis
            h_minus = max(sa, sb) - lo  # along -axis
            if h_plus < depth:
                depth, ax_x, ax_y, ax_z = h_plus, cx, cy, cz
            if h_minus < depth:
                depth, ax_x, ax_y, ax_z = h_minus, -cx, -cy, -cz
    sa, sb = ax_x * A[0] + ax_y * A[1] + ax_z * A[2], ax_x * B[0] + ax_y * B[1] + ax_z * B[2]
    t = 0.5 if abs(sa - sb) <= 1e-12 * max(ulen, 1e-300) else (0.0 if sa < sb else 1.0)
    px, py, pz = A[0] + t * ux, A[1] + t * uy, A[2] + t * uz
    return (-depth, t, px + depth * ax_x, py + depth * ax_y, pz + depth * ax_z, -ax_x, -ax_y, -ax_z)
