# SPDX-License-Identifier: GPL-3.0-or-later
"""Grasp diagnostics: penetration and the Ferrari-Canny quality.

World space, scene units.  Reported after every solve.
"""
import numpy as np

from ..contact_edit.pairing import inside


def penetration(hand_V, hand_F, object_mesh, samples=20000, seed=0):
    """Hand vertices inside the object: count, max depth (distance to the
    object surface), and the intersection volume by Monte Carlo in the
    overlap of both bounding boxes (``samples`` points, fixed seed)."""
    import igl
    hand_V = np.asarray(hand_V, float)
    ins = inside(object_mesh, hand_V)
    depth = 0.0
    if ins.any():
        d2, _, _ = object_mesh.aabb.squared_distance(object_mesh.V, object_mesh.F, hand_V[ins])
        depth = float(np.sqrt(d2.max()))
    lo = np.maximum(hand_V.min(axis=0), object_mesh.V.min(axis=0))
    hi = np.minimum(hand_V.max(axis=0), object_mesh.V.max(axis=0))
    vol = 0.0
    if (hi > lo).all():
        rng = np.random.default_rng(seed)
        Q = lo + (hi - lo) * rng.random((samples, 3))
        a = inside(object_mesh, Q)
        if a.any():
            b = igl.fast_winding_number(np.asarray(hand_V, float), np.asarray(hand_F, np.int64),
                                        np.ascontiguousarray(Q[a])) > 0.5
            vol = float(b.sum() / samples * np.prod(hi - lo))
    return {"vertices_inside": int(ins.sum()), "max_depth": depth, "volume": vol}


def cluster(points, normals, k=20, iters=20, seed=0):
    """k-means of contact points (k <= 20): centroids and mean unit normals."""
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    k = min(k, len(points))
    rng = np.random.default_rng(seed)
    C = points[rng.choice(len(points), k, replace=False)]
    for _ in range(iters):
        lab = np.argmin(((points[:, None] - C[None]) ** 2).sum(-1), axis=1)
        C = np.array([points[lab == j].mean(axis=0) if (lab == j).any() else C[j] for j in range(k)])
    lab = np.argmin(((points[:, None] - C[None]) ** 2).sum(-1), axis=1)
    Nc = np.array([normals[lab == j].sum(axis=0) for j in range(k)])
    ok = np.linalg.norm(Nc, axis=1) > 1e-12
    Nc = Nc[ok] / np.linalg.norm(Nc[ok], axis=1, keepdims=True)
    return C[ok], Nc


def ferrari_canny(points, inward_normals, center, mu=0.5, edges=8, scale=None):
    """Ferrari-Canny epsilon (L1): radius of the largest origin-centred ball
    in the convex hull of the contact wrenches (unit normal forces, friction
    cone of ``edges`` edges, torques about ``center`` divided by ``scale``,
    default the largest contact distance from the centre).  0 when the
    hull misses the origin (no force closure)."""
    from scipy.spatial import ConvexHull, QhullError
    P = np.asarray(points, float) - center
    Nn = np.asarray(inward_normals, float)
    if scale is None:
        scale = max(float(np.linalg.norm(P, axis=1).max()), 1e-12)
    W = []
    for p, n in zip(P, Nn):
        t1 = np.cross(n, [1.0, 0, 0] if abs(n[0]) < 0.9 else [0, 1.0, 0])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        for a in np.linspace(0, 2 * np.pi, edges, endpoint=False):
            f = n + mu * (np.cos(a) * t1 + np.sin(a) * t2)
            f /= np.linalg.norm(f)
            W.append(np.concatenate([f, np.cross(p, f) / scale]))
    W = np.array(W)
    if len(W) < 7:
        return 0.0
    try:
        hull = ConvexHull(W)
    except QhullError:
        return 0.0
    off = hull.equations[:, -1]           # a.x + off <= 0 inside; distance of origin = -off
    return float(max(0.0, (-off).min()))


def grasp_quality(points, object_normals, k=20, mu=0.5):
    """Ferrari-Canny on <= k clustered contacts; object normals point out of
    the object, so the forces the hand applies push along -normal."""
    C, Nc = cluster(points, object_normals, k)
    return ferrari_canny(C, -Nc, np.asarray(points, float).mean(axis=0), mu=mu)
