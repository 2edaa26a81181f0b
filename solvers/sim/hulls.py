# SPDX-License-Identifier: GPL-3.0-or-later
"""Convex collision hulls for the MuJoCo model (numpy + scipy, no bpy).

MuJoCo collides a mesh geom as its convex hull, so every collider here is a
convex hull with a bounded vertex count: the exact hull of the points,
reduced by farthest-point sampling of the hull vertices to at most
``max_vertices`` points (a subset of the hull vertices, so the reduced hull
lies inside the exact one), then hulled again.  Faces come out oriented
outward (counter-clockwise seen from outside), as MuJoCo expects.

A region that is far from convex (a palm with the thumb web, an L-shaped
part) is split: when its hull volume exceeds its own volume estimate by more
than ``split_ratio``, its points are clustered by k-means (k = 2, 3, 4, the
first k whose hulls together fall under the ratio, else 4) and each cluster
is hulled.  The own volume of a region is the signed volume of its triangles
about their centroid: exact for a closed surface, about 2/3 of the enclosed
volume for an open tube piece (the two missing end caps), so convex finger
segments stay well under the default ratio 3.

Units are those of the input points (scene units = metres); no frame change.
"""
import numpy as np
from scipy.spatial import ConvexHull, QhullError

MAX_HULL_VERTICES = 64
SPLIT_RATIO = 3.0
MAX_PIECES = 4


def farthest_points(P, k, start=0):
    """Indices of ``k`` points of P (n, 3) by farthest-point sampling, first
    ``start``; all of them (in order) when n <= k."""
    n = len(P)
    if n <= k:
        return np.arange(n)
    idx = np.empty(k, np.int64)
    idx[0] = start
    d = np.linalg.norm(P - P[start], axis=1)
    for i in range(1, k):
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, np.linalg.norm(P - P[idx[i]], axis=1))
    return idx


def oriented_hull(P):
    """(V (h, 3), F (m, 3) outward) of the convex hull of P, or None when P
    has fewer than 4 points or spans no volume."""
    P = np.asarray(P, float)
    if len(P) < 4:
        return None
    try:
        h = ConvexHull(P)
    except (QhullError, ValueError):
        return None
    if h.volume <= 0.0:
        return None
    used = np.unique(h.simplices)
    remap = np.full(len(P), -1, np.int64)
    remap[used] = np.arange(len(used))
    V = P[used]
    F = remap[h.simplices]
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = (n * h.equations[:, :3]).sum(axis=1) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return V, F


def bounded_hull(P, max_vertices=MAX_HULL_VERTICES):
    """:func:`oriented_hull` of P with at most ``max_vertices`` vertices
    (farthest-point sampling of the exact hull's vertices, starting at the
    one farthest from their mean)."""
    hull = oriented_hull(P)
    if hull is None or len(hull[0]) <= max_vertices:
        return hull
    V = hull[0]
    start = int(np.argmax(np.linalg.norm(V - V.mean(axis=0), axis=1)))
    return oriented_hull(V[farthest_points(V, max_vertices, start)])


def hull_volume(V, F):
    """Volume enclosed by the outward-oriented closed triangle mesh (V, F)."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def own_volume(V, F):
    """Volume estimate of a (possibly open) triangle patch: |signed volume of
    its triangles about their centroid| (see the module docstring)."""
    if F is None or len(F) == 0:
        return 0.0
    c = V[F].reshape(-1, 3).mean(axis=0)
    return abs(hull_volume(V - c, F))


def region_hulls(V, F=None, max_vertices=MAX_HULL_VERTICES, split_ratio=SPLIT_RATIO, seed=0):
    """Convex hulls [(V_i, F_i), ...] covering the region with vertices V (n, 3)
    and triangles F (m, 3) indexing V (None: no split test).  Empty list when
    the region spans no volume."""
    V = np.asarray(V, float)
    whole = bounded_hull(V, max_vertices)
    if whole is None:
        return []
    own = own_volume(V, F)
    if F is None or own <= 0.0 or hull_volume(*whole) <= split_ratio * own:
        return [whole]
    from scipy.cluster.vq import kmeans2
    best = None
    for k in range(2, MAX_PIECES + 1):
        if len(V) < 4 * k:
            break
        _, label = kmeans2(V, k, minit="++", seed=seed)
        pieces = [bounded_hull(V[label == i], max_vertices) for i in range(k)]
        if any(p is None for p in pieces):                  # a flat or tiny cluster: no cover
            continue
        best = pieces
        if sum(hull_volume(*p) for p in pieces) <= split_ratio * own:
            break
    return best or [whole]
