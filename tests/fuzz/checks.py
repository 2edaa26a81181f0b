# SPDX-License-Identifier: GPL-3.0-or-later
"""What "silent garbage" means, as checks on an entry's output.

Every check returns a list of problems (strings; empty = fine).  A problem is
an output that is returned *without* a flag and is wrong: non-finite numbers,
face indices out of range, barycentric coordinates outside the simplex, a
round trip off by more than ``TOL_H`` edge lengths (h = the mesh's mean edge
length).  Points a patch flags are exempt from the round-trip tolerance: the
per-point flags are read with ``getattr`` so the checks work before and after
the patches carry them (``missed`` and ``pack_error`` on AE patches,
``foldover`` on SPE patches, ``hit_boundary`` on traces).
"""
import numpy as np

TOL_H = 0.05          # round trips: edge lengths (h)
BARY_EPS = 1e-9       # simplex: bary >= -eps, |sum - 1| <= eps


def points(mesh, faces, bary, what="points"):
    """Surface points (faces (k,), bary (k,3)) valid on ``mesh``."""
    out = []
    f = np.asarray(faces)
    b = np.asarray(bary)
    if f.ndim != 1 or b.shape != (len(f), 3):
        return [f"{what}: shapes {f.shape} / {b.shape}"]
    if not np.issubdtype(f.dtype, np.integer):
        out.append(f"{what}: face indices of dtype {f.dtype}")
    elif len(f) and (f.min() < 0 or f.max() >= mesh.n_faces):
        out.append(f"{what}: face index {int(f.min())}..{int(f.max())} outside 0..{mesh.n_faces - 1}")
    if not np.isfinite(b).all():
        out.append(f"{what}: {int((~np.isfinite(b).all(axis=1)).sum())} barycentrics non-finite")
    elif len(b) and (b.min() < -BARY_EPS or np.abs(b.sum(axis=1) - 1).max() > BARY_EPS):
        out.append(f"{what}: barycentrics outside the simplex (min {b.min():.3g}, "
                   f"sum off by {np.abs(b.sum(axis=1) - 1).max():.3g})")
    return out


def finite(what, *arrays):
    for a in arrays:
        a = np.asarray(a, float)
        if not np.isfinite(a).all():
            return [f"{what}: non-finite values"]
    return []


def flags(patch, n, name):
    """A per-point boolean flag of the patch ((n,), False if absent)."""
    v = getattr(patch, name, None)
    if v is None:
        return np.zeros(n, bool)
    v = np.asarray(v)
    if v.shape != (n,):
        return np.zeros(n, bool)
    return v.astype(bool)


def flagged(patch, n):
    """Points the patch owns up to: missed (AE), foldover (SPE), hit_boundary."""
    return flags(patch, n, "missed") | flags(patch, n, "foldover") | flags(patch, n, "hit_boundary")


def pack_quality(patch, n):
    """Problems with the per-point report of a pack, if the patch has one."""
    out = []
    err = getattr(patch, "pack_error", None)
    if err is not None:
        err = np.asarray(err, float)
        if err.shape != (n,):
            out.append(f"pack_error has shape {err.shape}, expected ({n},)")
        elif np.isnan(err).any():
            out.append("pack_error contains NaN")
    m = getattr(patch, "missed", None)
    if m is not None and np.asarray(m).shape != (n,):
        out.append(f"missed has shape {np.asarray(m).shape}, expected ({n},)")
    return out


def pack_error_honest(patch, err_h):
    """``pack_error`` (h) must not under-report the measured round-trip
    error ``err_h`` (h) of a point beyond the tolerance."""
    pe = getattr(patch, "pack_error", None)
    if pe is None or err_h is None:
        return []
    pe = np.asarray(pe, float)
    if pe.shape != err_h.shape:
        return []
    bad = (err_h > TOL_H) & ~(pe >= 0.5 * err_h)
    if bad.any():
        i = int(np.argmax(np.where(bad, err_h, 0)))
        return [f"pack_error under-reports {int(bad.sum())} points (point {i}: measured {err_h[i]:.3g} h, "
                f"pack_error {pe[i]:.3g} h)"]
    return []


def round_trip(mesh, patch, faces, bary, rf, rb, what="round trip", tol_h=TOL_H):
    """Reconstructed points (rf, rb) vs the packed ones (faces, bary): every
    point within ``tol_h`` h or flagged.  Returns (problems, errors in h)."""
    out = points(mesh, rf, rb, what)
    if out:
        return out, None
    if len(rf) != len(faces):
        return [f"{what}: {len(rf)} points back for {len(faces)} packed"], None
    h = mesh.mean_edge_length
    e = np.linalg.norm(mesh.positions(rf, rb) - mesh.positions(faces, bary), axis=1) / h
    bad = (e > tol_h) & ~flagged(patch, len(e))
    if bad.any():
        out.append(f"{what}: {int(bad.sum())}/{len(e)} points beyond {tol_h:g} h unflagged "
                   f"(max {e[bad].max():.3g} h)")
    return out, e


def same_points(mesh, a, b, what, tol_h=1e-9):
    """Two reconstructions of one patch agree (e.g. dict round trip)."""
    out = points(mesh, *b, what)
    if out:
        return out
    if len(a[0]) != len(b[0]):
        return [f"{what}: {len(b[0])} points, expected {len(a[0])}"]
    h = mesh.mean_edge_length
    d = np.linalg.norm(mesh.positions(*a) - mesh.positions(*b), axis=1) / h
    if len(d) and d.max() > tol_h:
        return [f"{what}: points moved by up to {d.max():.3g} h (tolerance {tol_h:g} h)"]
    return []


def spe_tolerance(mesh, faces, bary):
    """Per-point tolerance of an SPE round trip (mesh units): SPE reconstructs
    mesh vertices (Eq. 4.1), so a point may come back as any vertex about as
    near as its own nearest one - its nearest vertex's distance plus half
    the longest edge of its face."""
    P = mesh.positions(faces, bary)
    T = mesh.V[mesh.F[faces]]
    near = np.min(np.linalg.norm(T - P[:, None], axis=2), axis=1)
    longest = np.max(np.linalg.norm(T - np.roll(T, 1, axis=1), axis=2), axis=1)
    return near + 0.5 * longest


def spe_round_trip(mesh, patch, faces, bary, rf, rb, what="SPE round trip"):
    """Each packed point must come back as a vertex within
    :func:`spe_tolerance`, unless flagged (foldover)."""
    out = points(mesh, rf, rb, what)
    if out:
        return out
    h = mesh.mean_edge_length
    e = np.linalg.norm(mesh.positions(rf, rb) - mesh.positions(faces, bary), axis=1)
    bad = (e > spe_tolerance(mesh, faces, bary)) & ~flagged(patch, len(e))
    if bad.any():
        return [f"{what}: {int(bad.sum())}/{len(e)} vertices farther than the point's neighbourhood "
                f"(max {e[bad].max() / h:.3g} h), unflagged"]
    return []


def painted_core(mesh, painted, noise=0.1):
    """Vertices of the painted area that any Boundary packing must keep: the
    faces with three painted vertices, in face-connected pieces, without the
    pieces of at most ``noise`` x the painted area (painting noise, which
    the Boundary model may drop)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    full = np.flatnonzero(painted[mesh.F].all(axis=1))
    if not len(full):
        return np.zeros(0, np.int64)
    idx = -np.ones(mesh.n_faces, np.int64)
    idx[full] = np.arange(len(full))
    nb = mesh.face_neighbors[full]
    j = idx[np.maximum(nb, 0)]
    ok = (nb >= 0) & (j >= 0)
    rows = np.repeat(np.arange(len(full)), 3)[ok.ravel()]
    _, lab = connected_components(coo_matrix((np.ones(len(rows)), (rows, j[ok])),
                                             shape=(len(full), len(full))), directed=False)
    T = mesh.V[mesh.F[full]]
    area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
    piece = np.bincount(lab, weights=area)
    keep = piece[lab] > noise * area.sum()
    return np.unique(mesh.F[full[keep]])


def region(mesh, faces, bary, region_vertices, what="Boundary area"):
    """A Boundary reconstruction holds the painted area (:func:`painted_core`
    of the packed points' nearest vertices; at least 95 % of its vertices)
    and does not spill past the painted points (a ring never becomes a
    thimble)."""
    rv = np.asarray(region_vertices)
    if rv.ndim != 1 or not np.issubdtype(rv.dtype, np.integer) or (
            len(rv) and (rv.min() < 0 or rv.max() >= mesh.n_vertices)):
        return [f"{what}: vertex indices out of range"]
    painted = np.zeros(mesh.n_vertices, bool)
    painted[mesh.nearest_vertices(faces, bary)] = True
    want = painted_core(mesh, painted)
    have = np.zeros(mesh.n_vertices, bool)
    have[rv] = True
    miss = (~have[want]).sum()
    out = []
    if miss > 0.05 * max(1, len(want)):
        out.append(f"{what}: {int(miss)}/{len(want)} vertices of the painted area outside it")
    P = mesh.positions(faces, bary)
    c = P.mean(axis=0)
    reach = np.linalg.norm(P - c, axis=1).max() + 3 * mesh.mean_edge_length
    far = np.linalg.norm(mesh.V[rv] - c, axis=1) > reach
    if far.sum() > 0.05 * len(rv):
        out.append(f"{what}: {int(far.sum())}/{len(rv)} area vertices beyond the painted extent")
    return out


def iou(a, b):
    """Intersection over union of two vertex sets."""
    a, b = set(np.asarray(a).tolist()), set(np.asarray(b).tolist())
    return len(a & b) / max(1, len(a | b))
