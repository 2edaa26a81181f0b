# SPDX-License-Identifier: GPL-3.0-or-later
"""Triangulation of polygon meshes (Blender's n-gons) without degenerate
triangles: :func:`triangulate`.

* triangles stay as they are (a triangle mesh keeps its faces, so its
  fingerprint does not change);
* quads are split like Blender's loop triangles (diagonal 0-2, or 1-3 when
  the quad folds over 0-2), except when that split has a triangle of quality
  below ``QUAD_QUALITY`` and the other split is better (a quad with three
  collinear corners, from subdividing one edge of a triangle);
* larger polygons are ear-clipped in their best-fit plane (Newell normal):
  at each step the ear of best quality among the strictly convex ears that
  contain no other corner, so a corner on a straight run (180 degrees) is
  never the tip of an ear and no triangle is collinear.

Each polygon of k corners gives k-2 triangles, in polygon order and with the
polygon's winding, so ``tri_poly = repeat(arange(P), k-2)`` (the same
numbering as Blender's ``loop_triangles[i].polygon_index``).  Quality is
``validation.face_quality`` (2 area / longest edge^2).
"""
import numpy as np

from .errors import ContactEditError
from .validation import face_quality

QUAD_QUALITY = 1e-3
# a corner whose sine is below this is flat (on a straight run): never an ear
# tip, and a corner within this distance (polygon size 1) of an ear blocks it;
# well above float32 noise (a midpoint stored in float32 is ~1e-6 of the edge
# off its line)
FLAT = 1e-4


def _quads(V, Q):
    """(2q,3) triangles of quads Q (q,4), two per quad, in quad order."""
    a = np.stack([Q[:, [0, 1, 2]], Q[:, [0, 2, 3]]], axis=1)      # diagonal 0-2
    b = np.stack([Q[:, [0, 1, 3]], Q[:, [1, 2, 3]]], axis=1)      # diagonal 1-3
    P = V[Q]
    d13 = P[:, 2] - P[:, 0]
    fold = np.einsum("ij,ij->i", np.cross(P[:, 1] - P[:, 0], d13), np.cross(P[:, 3] - P[:, 0], d13)) > 0
    first = np.where(fold[:, None, None], b, a)                   # Blender's choice
    other = np.where(fold[:, None, None], a, b)
    qf = face_quality(V, first.reshape(-1, 3)).reshape(-1, 2).min(1)
    qo = face_quality(V, other.reshape(-1, 3)).reshape(-1, 2).min(1)
    swap = (qf < QUAD_QUALITY) & (qo > qf)
    return np.where(swap[:, None, None], other, first).reshape(-1, 3)


def _plane(P):
    """Orthonormal (u, v) of the best-fit plane of a polygon's corners P
    (k,3), oriented so the polygon winds counter-clockwise (Newell normal)."""
    Q = np.roll(P, -1, axis=0)
    n = np.array([((P[:, 1] - Q[:, 1]) * (P[:, 2] + Q[:, 2])).sum(),
                  ((P[:, 2] - Q[:, 2]) * (P[:, 0] + Q[:, 0])).sum(),
                  ((P[:, 0] - Q[:, 0]) * (P[:, 1] + Q[:, 1])).sum()])
    nn = np.linalg.norm(n)
    if not nn > 0:
        return None
    n /= nn
    u = P[np.argmax(np.linalg.norm(P - P[0], axis=1))] - P[0]
    u -= n * (u @ n)
    if not np.linalg.norm(u) > 0:
        return None
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def ear_clip(V, poly):
    """(k-2, 3) triangles of one polygon (corner indices ``poly`` into V),
    with the polygon's winding; see the module doc."""
    poly = np.asarray(poly, np.int64)
    k = len(poly)
    if k == 3:
        return poly[None].copy()
    P = V[poly]
    basis = _plane(P)
    if basis is None:
        return np.column_stack([np.full(k - 2, poly[0]), poly[1:-1], poly[2:]])    # flat: a fan
    u, v = basis
    X = np.column_stack([(P - P[0]) @ u, (P - P[0]) @ v])
    size = np.abs(X).max() or 1.0
    X /= size
    idx = list(range(k))
    out = []
    while len(idx) > 3:
        m = len(idx)
        I = np.array(idx)
        pv, cu, nx = np.roll(I, 1), I, np.roll(I, -1)
        A, B, C = X[pv], X[cu], X[nx]
        cross = (B[:, 0] - A[:, 0]) * (C[:, 1] - A[:, 1]) - (B[:, 1] - A[:, 1]) * (C[:, 0] - A[:, 0])
        convex = cross > FLAT * np.linalg.norm(B - A, axis=1) * np.linalg.norm(C - B, axis=1)
        ok = convex.copy()
        reflex = I[~convex]              # only non-convex corners can lie in an ear (or on its edges)
        cj = np.flatnonzero(convex)
        if len(reflex) and len(cj):
            inside = _inside(X[reflex], A[cj], B[cj], C[cj])             # (ears, reflex)
            inside &= (reflex[None] != pv[cj, None]) & (reflex[None] != nx[cj, None])
            ok[cj] = ~inside.any(axis=1)
        tris = np.column_stack([poly[pv], poly[cu], poly[nx]])
        q = face_quality(V, tris)
        cand = np.flatnonzero(ok) if ok.any() else (np.flatnonzero(convex) if convex.any() else np.arange(m))
        j = int(cand[np.argmax(q[cand])])
        out.append(tris[j])
        idx.pop(j)
    I = np.array(idx)
    out.append(poly[I])
    return np.array(out, np.int64)


def _inside(Q, A, B, C):
    """(e, k) mask: points Q (k,2) inside or on the CCW triangles A, B, C (e,2)."""
    def side(P0, P1):
        c = ((P1[:, None, 0] - P0[:, None, 0]) * (Q[None, :, 1] - P0[:, None, 1])
             - (P1[:, None, 1] - P0[:, None, 1]) * (Q[None, :, 0] - P0[:, None, 0]))
        return c / np.maximum(np.linalg.norm(P1 - P0, axis=1), 1e-300)[:, None]   # signed distance
    e = -FLAT                                 # (the polygon has size 1 here)
    return (side(A, B) >= e) & (side(B, C) >= e) & (side(C, A) >= e)


def triangulate(V, corners, sizes):
    """Triangles (T,3) int64 and their polygon index ``tri_poly`` (T,) of a
    polygon mesh: ``corners`` are the polygons' vertex indices concatenated
    in polygon order, ``sizes`` (P,) their corner counts (>= 3)."""
    V = np.asarray(V, float)
    corners = np.asarray(corners, np.int64).reshape(-1)
    sizes = np.asarray(sizes, np.int64).reshape(-1)
    if len(sizes) and sizes.min() < 3:
        raise ContactEditError(f"Polygon {int(np.argmin(sizes))} has {int(sizes.min())} corners (at least 3)")
    if sizes.sum() != len(corners):
        raise ContactEditError(f"{len(corners)} polygon corners for sizes summing to {int(sizes.sum())}")
    start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
    n_tri = sizes - 2
    tri_start = np.concatenate([[0], np.cumsum(n_tri)[:-1]]).astype(np.int64)
    F = np.empty((int(n_tri.sum()), 3), np.int64)
    t = np.flatnonzero(sizes == 3)
    F[tri_start[t]] = corners[start[t, None] + np.arange(3)]
    q = np.flatnonzero(sizes == 4)
    if len(q):
        two = _quads(V, corners[start[q, None] + np.arange(4)]).reshape(-1, 2, 3)
        F[tri_start[q]], F[tri_start[q] + 1] = two[:, 0], two[:, 1]
    for p in np.flatnonzero(sizes > 4):
        F[tri_start[p]:tri_start[p] + n_tri[p]] = ear_clip(V, corners[start[p]:start[p] + sizes[p]])
    return F, np.repeat(np.arange(len(sizes)), n_tri)
