# SPDX-License-Identifier: GPL-3.0-or-later
"""Packing of Axis-Embedded patches (thesis 4.4.2): the default axis, the
local region around a patch, and the embedding of contact points on an axis.

:func:`_embed` gives every contact point its axis point k and logmap
coordinates (r, theta) at a_k (r in mesh units, theta in radians from a_k's
direction), Newton-shot so exp_{a_k}(r, theta) lands on the point, retries
points the shot misses from other axis points, and measures the per-point
reconstruction error ``pack_error`` (in h) by reconstructing; ``missed`` =
``pack_error > MISS_H``.  Used by :class:`.ae.AEPatch`; bpy-free.
"""
import numpy as np
from scipy.spatial import cKDTree

from . import tangent
from .axis import Axis
from .errors import ContactEditError
from .geodesics import shoot, trace, _vhm_guess
from .local import LocalSurface
from .paths import shortest_path

MISS_H = 0.05          # a point reconstructed farther than this (in h) from where it was painted is missed


def _embed(mesh, ax, faces, bary, local):
    """(axis index, r, theta, pack_error, missed) of every contact point for
    axis ``ax``.  Each point is shot from the axis point nearest by VHM logmap
    length; a point the shot misses (> 1e-6 h) is retried from the chord
    guess and from the next-nearest axis points (by VHM length), keeping the
    best.  ``pack_error`` is the reconstruction error in h, measured by
    reconstructing; ``missed`` = pack_error > MISS_H."""
    st = ax.walk()
    h = mesh.mean_edge_length
    P = mesh.positions(faces, bary)
    A = mesh.positions(st.faces, st.bary)
    # local region must reach the axis too (an artist's axis may leave the patch)
    if not local.contains_faces(st.faces).all():
        seeds = np.concatenate([mesh.nearest_vertices(faces, bary), mesh.nearest_vertices(st.faces, st.bary)])
        local = LocalSurface(mesh, seeds, 4 * h)
    # candidates by Euclidean distance, decided by VHM logmap length
    kc = min(8, st.count)
    _, cand = cKDTree(A).query(P, k=kc)
    cand = np.asarray(cand).reshape(len(P), kc)
    need = np.unique(cand)
    R = np.full((len(P), kc), np.inf)
    TH = np.zeros((len(P), kc))
    av = mesh.nearest_vertices(st.faces, st.bary)
    for a in need:
        rows, cols = np.nonzero(cand == a)
        r, th = _vhm_guess(mesh, local, int(av[a]), st.faces[a:a + 1], st.bary[a:a + 1], st.dirs[a:a + 1],
                           faces[rows], bary[rows])
        R[rows, cols], TH[rows, cols] = r, th
    rank = np.argsort(R, axis=1, kind="stable")
    rows = np.arange(len(P))
    best = rank[:, 0]
    k = cand[rows, best]
    r, th, err = shoot(mesh, st.faces[k], st.bary[k], st.dirs[k], faces, bary, R[rows, best], TH[rows, best])
    # points where the shot missed: retry from the chord guess, keep the better
    miss = np.flatnonzero(err > 1e-6 * h)
    if len(miss):
        r2, th2, err2 = shoot(mesh, st.faces[k[miss]], st.bary[k[miss]], st.dirs[k[miss]],
                              faces[miss], bary[miss])
        better = err2 < err[miss]
        r[miss[better]], th[miss[better]], err[miss[better]] = r2[better], th2[better], err2[better]
    # still missing (e.g. in a saddle vertex's shadow): the next-nearest axis points
    for j in range(1, kc):
        miss = np.flatnonzero((err > 1e-6 * h) & np.isfinite(R[rows, rank[:, j]]))
        if not len(miss):
            break
        c = rank[miss, j]
        kk = cand[miss, c]
        for guess in ((R[miss, c], TH[miss, c]), (None, None)):
            r2, th2, err2 = shoot(mesh, st.faces[kk], st.bary[kk], st.dirs[kk], faces[miss], bary[miss],
                                  *guess)
            better = err2 < err[miss]
            sel = miss[better]
            r[sel], th[sel], err[sel], k[sel] = r2[better], th2[better], err2[better], kk[better]
    # last resort: farther axis points (a point may hide behind a saddle from all near ones)
    miss = np.flatnonzero(err > 1e-6 * h)
    if len(miss) and st.count > kc:
        kx = min(kc + 24, st.count)
        _, far = cKDTree(A).query(P[miss], k=kx)
        far = np.asarray(far).reshape(len(miss), kx)[:, kc:]
        rows2 = np.repeat(miss, far.shape[1])
        kk = far.reshape(-1)
        r2, th2, err2 = shoot(mesh, st.faces[kk], st.bary[kk], st.dirs[kk], faces[rows2], bary[rows2])
        e2 = err2.reshape(len(miss), -1)
        j = np.argmin(e2, axis=1)
        pick = np.arange(len(miss)) * far.shape[1] + j
        better = err2[pick] < err[miss]
        sel = miss[better]
        r[sel], th[sel], err[sel], k[sel] = r2[pick][better], th2[pick][better], err2[pick][better], kk[pick][better]
    pack_error = _reconstruction_error(mesh, st, k, r, th, P)
    return k, r, th, pack_error, pack_error > MISS_H


def _reconstruction_error(mesh, st, k, r, theta, P):
    """|exp_{a_k}(r, theta) - P| / h per point, traced as reconstruct() does."""
    f, b, d = tangent.rotate(mesh, st.faces[k], st.bary[k], st.dirs[k], theta)
    res = trace(mesh, f, b, d, r)
    zero = r <= 0
    res.faces[zero], res.bary[zero] = st.faces[k[zero]], st.bary[k[zero]]
    return np.linalg.norm(mesh.positions(res.faces, res.bary) - P, axis=1) / mesh.mean_edge_length


def _check_component(mesh, faces):
    comp = np.unique(mesh.components[faces])
    if len(comp) > 1:
        raise ContactEditError(
            "The patch spans separate pieces of the mesh; an AE patch must lie on one connected piece")


def default_axis_points(mesh, faces, bary, local=None):
    """Farthest pair of patch points by heat distance (double sweep)."""
    if local is None:
        local = _patch_region(mesh, faces, bary)
    nv = mesh.nearest_vertices(faces, bary)
    d0 = local.interpolate(local.distance(nv[0]), faces, bary)
    i = int(np.argmax(d0))
    d1 = local.interpolate(local.distance(nv[i]), faces, bary)
    j = int(np.argmax(d1))
    if i == j or d1[j] <= 1e-9 * mesh.mean_edge_length:
        raise ContactEditError("The patch is a single point: paint a larger area")
    return i, j


def _patch_region(mesh, faces, bary, margin=4.0):
    """Local region covering the patch with a margin of ``margin`` h; the
    patch must be one island (its points within reach of each other)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    nv = np.unique(mesh.nearest_vertices(faces, bary))
    # every patch vertex seeds the region; the margin keeps the VHM off its border
    local = LocalSurface(mesh, nv, margin * mesh.mean_edge_length)
    F = local.F
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = len(local.vertices)
    k, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)),
                                directed=False)
    if k > 1:
        raise ContactEditError(
            "The patch has separate islands (for example two fingertips): make one patch per "
            "island and group them")
    return local


def axis_through(mesh, points):
    """Axis along shortest geodesics through a list of surface points."""
    if len(points) < 2:
        raise ContactEditError("An axis needs at least two points")
    polys, segs, joints = [], [], []
    n = 0
    for a, b in zip(points[:-1], points[1:]):
        path = shortest_path(mesh, a, b)
        pts, sf = path.points, path.seg_faces
        if polys:
            pts = pts[1:]
            joints.append(n - 1)
        polys.append(pts)
        segs.append(sf)
        n += len(pts)
    return Axis.from_polyline(mesh, np.vstack(polys), np.concatenate(segs), joints=joints)
