# SPDX-License-Identifier: GPL-3.0-or-later
"""Mesh checks that must pass before any potpourri3d / libigl call.

potpourri3d crashes (uncatchably) on zero-length edges and misbehaves on
non-manifold or inconsistently oriented input, so every check here names the
problem and the first offending index.  All functions are vectorized numpy.
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .errors import ContactEditError

# A face is refused when twice its area over its longest edge squared (its
# "quality" q: ~0.87 equilateral, apex height / longest edge for a sliver)
# is below this.  Barycentric round trips on a face lose ~1e-16 / q (measured
# with the cross-product formula of ``SurfaceMesh.bary_matrices``: 7e-11 at
# q = 1e-6, 7e-10 at 1e-7), so every accepted face keeps them below 1e-9.
MIN_FACE_QUALITY = 1e-6
# Coordinates beyond this overflow squared lengths and cross products
# (|x|^4 must stay finite in float64) or lose all precision.
MAX_COORDINATE = 1e30


def face_quality(V, F):
    """(m,) 2 * area / (longest edge)^2 of each face: 0 for a degenerate face,
    sqrt(3)/2 for an equilateral one; the inverse of the conditioning of
    barycentric coordinates on the face (dimensionless)."""
    e = V[F[:, [1, 2, 0]]] - V[F]
    L2 = (e * e).sum(axis=2).max(axis=1)
    dbl = np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(L2 > 0, dbl / np.where(L2 > 0, L2, 1.0), 0.0)


def as_arrays(V, F):
    """Return (V float64 (n,3), F int64 (m,3)) or raise ContactEditError."""
    try:
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F)
    except (TypeError, ValueError) as exc:
        raise ContactEditError(f"Mesh data is not numeric: {exc}") from None
    if V.ndim != 2 or V.shape[1] != 3:
        raise ContactEditError(f"Vertex array must have shape (n, 3), got {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise ContactEditError(f"Face array must have shape (m, 3) (triangles), got {F.shape}")
    if len(F) == 0:
        raise ContactEditError("Mesh has no faces")
    if not np.issubdtype(F.dtype, np.integer):
        if not np.all(np.equal(np.mod(F, 1), 0)):
            raise ContactEditError("Face indices must be integers")
    F = F.astype(np.int64)
    bad = np.flatnonzero(~np.isfinite(V).all(axis=1))
    if len(bad):
        raise ContactEditError(f"Vertex {bad[0]} has a non-finite position (NaN or inf)")
    far = np.flatnonzero(np.abs(V).max(axis=1) > MAX_COORDINATE)
    if len(far):
        v = int(far[0])
        raise ContactEditError(
            f"Vertex {v} is too far away (coordinate {np.abs(V[v]).max():.3g} exceeds {MAX_COORDINATE:g}, "
            "so lengths overflow): move or rescale the mesh, or delete that vertex")
    return V, F


def halfedge_keys(F, n_vertices):
    """Directed edge i->j of face f, corner c (i = F[f,c], j = F[f,c+1]) as i*n + j."""
    src = F.reshape(-1)
    dst = F[:, [1, 2, 0]].reshape(-1)
    return src, dst, src * np.int64(n_vertices) + dst


def check_mesh(V, F):
    """Validate a triangle mesh; return the halfedge-opposite array.

    Returns ``opp`` (3m,) int64: for halfedge h = 3f + c (F[f,c] -> F[f,c+1])
    the opposite halfedge index, or -1 on a boundary.
    """
    n, m = len(V), len(F)
    lo, hi = F.min(), F.max()
    if lo < 0 or hi >= n:
        f = int(np.flatnonzero(((F < 0) | (F >= n)).any(axis=1))[0])
        raise ContactEditError(
            f"Face {f} uses vertex index {F[f].tolist()} outside 0..{n - 1}")
    rep = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])
    if rep.any():
        f = int(np.flatnonzero(rep)[0])
        raise ContactEditError(f"Face {f} repeats a vertex index {F[f].tolist()}")

    e = V[F[:, [1, 2, 0]]] - V[F]                       # (m,3,3) edge vectors
    elen = np.linalg.norm(e, axis=2)
    used = np.unique(F)
    scale = float(np.ptp(V[used], axis=0).max())
    if not np.isfinite(scale) or not np.isfinite(elen).all():
        f = int(np.flatnonzero(~np.isfinite(elen).all(axis=1))[0]) if not np.isfinite(elen).all() else 0
        raise ContactEditError(
            f"Face {f} has coordinates so large that its edge lengths overflow: move or rescale the mesh")
    scale = max(scale, 1e-300)
    zero = elen <= 1e-12 * scale
    if zero.any():
        f, c = map(int, np.argwhere(zero)[0])
        raise ContactEditError(
            f"Zero-length edge between vertices {F[f, c]} and {F[f, (c + 1) % 3]} "
            f"(face {f}): merge these duplicate vertices first")
    q = face_quality(V, F)
    degenerate = q < MIN_FACE_QUALITY
    if degenerate.any():
        f = int(np.flatnonzero(degenerate)[0])
        if q[f] <= 1e-12:
            raise ContactEditError(f"Face {f} is degenerate (zero area, its vertices are collinear)")
        raise ContactEditError(
            f"Face {f} is a sliver (degenerate: height {q[f]:.1e} of its longest edge, below "
            f"{MIN_FACE_QUALITY:g}), so barycentric coordinates on it are unreliable: "
            "repair the mesh (SurfaceMesh.repaired) or dissolve the face")

    srt = np.sort(F, axis=1)
    fkey = (srt[:, 0] * n + srt[:, 1]) * n + srt[:, 2]
    order = np.argsort(fkey, kind="stable")
    dup = np.flatnonzero(fkey[order][1:] == fkey[order][:-1])
    if len(dup):
        a, b = sorted((int(order[dup[0]]), int(order[dup[0] + 1])))
        raise ContactEditError(f"Face {b} duplicates face {a}")

    src, dst, key = halfedge_keys(F, n)
    ukey = np.minimum(src, dst) * np.int64(n) + np.maximum(src, dst)
    uniq, inv, cnt = np.unique(ukey, return_inverse=True, return_counts=True)
    if (cnt > 2).any():
        h = int(np.flatnonzero(cnt[inv] > 2)[0])
        raise ContactEditError(
            f"Non-manifold edge between vertices {src[h]} and {dst[h]}: "
            f"{cnt[inv[h]]} faces share it (at most 2 may)")
    korder = np.argsort(key, kind="stable")
    ks = key[korder]
    same = np.flatnonzero(ks[1:] == ks[:-1])
    if len(same):
        h = int(korder[same[0]])
        raise ContactEditError(
            f"Inconsistent face orientation at edge {src[h]}-{dst[h]} (faces {korder[same[0]] // 3} "
            f"and {korder[same[0] + 1] // 3} are wound the same way): recalculate normals")

    rkey = dst * np.int64(n) + src
    pos = np.searchsorted(ks, rkey)
    pos = np.minimum(pos, len(ks) - 1)
    found = ks[pos] == rkey
    opp = np.where(found, korder[pos], -1).astype(np.int64)

    # Non-manifold vertices: corners around a vertex must form one fan.
    h = np.flatnonzero(opp >= 0)
    g = opp[h]
    # corner of src(h) in face h//3 is h itself; in face g//3 it is next(g)
    nxt = (g // 3) * 3 + (g % 3 + 1) % 3
    graph = coo_matrix((np.ones(len(h)), (h, nxt)), shape=(3 * m, 3 * m))
    ncomp, label = connected_components(graph, directed=False)
    pairs = np.unique(src * np.int64(ncomp) + label)
    fans = np.bincount(pairs // ncomp, minlength=n)
    if (fans > 1).any():
        v = int(np.flatnonzero(fans > 1)[0])
        raise ContactEditError(
            f"Non-manifold vertex {v}: {fans[v]} separate fans of faces meet there")
    return opp
