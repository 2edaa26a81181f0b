# SPDX-License-Identifier: GPL-3.0-or-later
"""Repair of users' broken triangle meshes: :func:`repair` (what
``SurfaceMesh.repaired`` runs).

Steps, in order (each change is one entry of the report):

1. drop faces that use a missing vertex index, or a vertex with a
   non-finite or overflowing position;
2. weld vertices closer than ``tol`` (default 1e-6 of the bounding-box
   diagonal: float32 round trips through Blender or an exporter leave
   duplicates ~1e-7 of the extent apart, real features are >= 1e-3 of it,
   so the weld moves the surface by <= ``tol``, far below 0.5 h);
3. until stable: drop faces repeating a vertex and duplicate faces (same
   three vertices, either winding; the first is kept); fix slivers (faces
   below the validator's quality, ``validation.face_quality``): a needle's
   short edge is collapsed, a cap is removed by flipping its longest edge
   (the apex then splits the neighbour, exact up to the sliver's height),
   a cap on a boundary or that cannot be flipped is dropped;
4. orient faces consistently (``igl.bfs_orient``), split non-manifold edges
   and vertices (``igl.split_nonmanifold``: each sheet of faces gets its own
   copy of the vertex), then orient every closed component outward (signed
   volume) and every open one the way most of its input faces were;
5. keep the largest component by area (``keep="largest"``; potpourri3d gives
   NaN on the others) or all of them (``keep="all"``);
6. drop unreferenced vertices; the result must pass ``check_mesh``.

Maps (all int64): ``vertex_map`` (input vertex -> output vertex, -1 if
dropped; a vertex split in step 4 maps to its first copy), ``vertex_source``
(output vertex -> input vertex whose position it has), ``face_map`` (output
face -> the input face it comes from; a flipped pair of faces both map to the
neighbour's input face).  Positions are never moved except by welding and
edge collapses (onto the lowest-index vertex of the welded set).
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from . import args
from .errors import ContactEditError
from .validation import MAX_COORDINATE, MIN_FACE_QUALITY, check_mesh, face_quality

REPAIR_QUALITY = 4 * MIN_FACE_QUALITY     # margin above what the validator refuses
NEEDLE_RATIO = 0.01                        # shortest / longest edge of a needle
NEEDLE_H = 0.1                             # ... or shortest edge <= this * h
MAX_ROUNDS = 50


class Repaired:
    """The result of :func:`repair`: arrays ``V`` (n,3), ``F`` (m,3), the
    ``report`` (list of dicts) and the maps described in the module doc."""

    def __init__(self, V, F, report, vertex_map, vertex_source, face_map):
        self.V, self.F, self.report = V, F, report
        self.vertex_map, self.vertex_source, self.face_map = vertex_map, vertex_source, face_map


def weld(V, tol):
    """Weld classes (n,) int64 of vertex positions ``V``: vertices closer than
    ``tol`` (chains included) share a class; ``tol`` 0 welds identical
    positions only.  Classes are numbered by first occurrence."""
    V = np.asarray(V, float)
    if len(V) == 0:
        return np.zeros(0, np.int64)
    if tol > 0:
        from scipy.spatial import cKDTree
        pairs = cKDTree(V).query_pairs(float(tol), output_type="ndarray")
        n = len(V)
        g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        lab = connected_components(g, directed=False)[1]
    else:
        lab = np.unique(V, axis=0, return_inverse=True)[1].reshape(-1)
    first = np.full(lab.max() + 1, len(V), np.int64)
    np.minimum.at(first, lab, np.arange(len(V)))
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[lab]


def _entry(kind, count, first, message):
    return {"kind": kind, "count": int(count), "first": [int(x) for x in list(first)[:5]],
            "message": message}


def _parse(V, F):
    V = args.array("V", V, (None, 3), finite=False)
    try:
        F = np.asarray(F)
    except (TypeError, ValueError):
        raise ContactEditError("F must be an integer array of shape (m, 3)") from None
    if F.ndim != 2 or F.shape[1] != 3:
        raise ContactEditError(f"F must have shape (m, 3) (triangles), got {F.shape}")
    if len(F) == 0:
        raise ContactEditError("Mesh has no faces")
    if F.dtype == bool or not (np.issubdtype(F.dtype, np.integer) or np.issubdtype(F.dtype, np.floating)):
        raise ContactEditError("F must hold integer vertex indices")
    if np.issubdtype(F.dtype, np.floating) and (not np.isfinite(F).all() or (np.mod(F, 1) != 0).any()):
        raise ContactEditError("F must hold integer vertex indices")
    return V.copy(), F.astype(np.int64)


def _repeats(F):
    return (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 2] == F[:, 0])


def _duplicates(F):
    """Mask of faces whose vertex set repeats an earlier face's."""
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    dup = np.ones(len(F), bool)
    dup[first] = False
    return dup


def _edge_lookup(F, n):
    key = (F * np.int64(n) + F[:, [1, 2, 0]]).reshape(-1)
    order = np.argsort(key, kind="stable")
    return key[order], order


def _find(keys, order, a, b, n):
    """Halfedges a->b (array of 3f+c), -1 if none, -2 if several."""
    k = np.asarray(a, np.int64) * n + np.asarray(b, np.int64)
    lo, hi = np.searchsorted(keys, k, "left"), np.searchsorted(keys, k, "right")
    return np.where(hi - lo == 1, order[np.minimum(lo, len(order) - 1)], np.where(hi > lo, -2, -1))


def _fix_slivers(V, F, src, bad, h):
    """One round of sliver fixes on faces ``bad``; returns (F, src, vertex
    relabelling of the collapses, counts)."""
    n = len(V)
    T = V[F[bad]]
    L = np.linalg.norm(T[:, [1, 2, 0]] - T, axis=2)         # edge c: F[c] -> F[c+1]
    short, long_ = L.argmin(1), L.argmax(1)
    needle = (L.min(1) <= NEEDLE_RATIO * L.max(1)) | (L.min(1) <= NEEDLE_H * h)
    fb = np.flatnonzero(bad)
    # needles: collapse the short edge onto its lower-index vertex
    nf = fb[needle]
    a, b = F[nf, short[needle]], F[nf, (short[needle] + 1) % 3]
    g = coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n))
    lab = connected_components(g, directed=False)[1]
    low = np.full(lab.max() + 1, n, np.int64)
    np.minimum.at(low, lab, np.arange(n))
    relabel = low[lab]
    F = relabel[F]
    # caps: flip the longest edge a->b (apex c) with the neighbour b->a (apex d)
    keys, order = _edge_lookup(F, n)
    drop, new_f, new_src, used = [], [], [], set()
    n_flip = n_drop = 0
    for f, c in zip(fb[~needle], long_[~needle]):
        if f in used or _repeats(F[f:f + 1])[0]:
            continue
        a, b, apex = F[f, c], F[f, (c + 1) % 3], F[f, (c + 2) % 3]
        hop = int(_find(keys, order, b, a, n))
        ok = hop >= 0 and hop // 3 not in used
        if ok:
            gf = hop // 3
            d = F[gf, (hop % 3 + 2) % 3]
            cand = np.array([[apex, a, d], [apex, d, b]])
            ok = (d != apex and (_find(keys, order, [apex, d], [d, apex], n) == -1).all()
                  and (face_quality(V, cand) >= REPAIR_QUALITY).all())
        used.add(f)
        drop.append(f)
        if ok:
            used.add(gf)
            drop.append(gf)
            new_f += [cand]
            new_src += [src[gf], src[gf]]
            n_flip += 1
        else:
            n_drop += 1
    keep = np.ones(len(F), bool)
    keep[drop] = False
    F = np.vstack([F[keep]] + new_f) if new_f else F[keep]
    src = np.concatenate([src[keep], np.asarray(new_src, np.int64)])
    return F, src, relabel, (int(needle.sum()), n_flip, n_drop)


def _parity(F0, F1):
    """True where row F1 is the reverse winding of row F0 (same vertex set)."""
    same = (F1 == F0).all(1) | (F1 == F0[:, [1, 2, 0]]).all(1) | (F1 == F0[:, [2, 0, 1]]).all(1)
    return ~same


def _components(F, n):
    m = len(F)
    g = coo_matrix((np.ones(3 * m), (np.repeat(np.arange(m), 3), F.reshape(-1))), shape=(m, n))
    adj = (g @ g.T).tocsr()
    return connected_components(adj, directed=False)[1]


def _orient(V, F, F_in):
    """Orient each component: closed ones outward, open ones as most of their
    input faces (rows of ``F_in``) were.  Returns (F, components)."""
    comp = _components(F, len(V))
    vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]]))
    src = F.reshape(-1)
    dst = F[:, [1, 2, 0]].reshape(-1)
    n = np.int64(len(V))
    fwd = np.unique(src * n + dst)
    rev = dst * n + src
    pos = np.minimum(np.searchsorted(fwd, rev), len(fwd) - 1)
    boundary_face = (fwd[pos] != rev).reshape(-1, 3).any(1)
    k = comp.max() + 1
    open_ = np.bincount(comp, boundary_face, minlength=k) > 0
    flipped_vote = np.bincount(comp, _parity(F_in, F).astype(float), minlength=k)
    size = np.bincount(comp, minlength=k)
    flip = np.where(open_, flipped_vote > size / 2, np.bincount(comp, vol, minlength=k) < 0)
    F = np.where(flip[comp][:, None], F[:, [0, 2, 1]], F)
    return F, comp


def repair(V, F, tol=None, keep="largest"):
    """Repair a triangle mesh; returns :class:`Repaired` (see the module doc).

    ``V`` (n,3) positions in mesh units, ``F`` (m,3) vertex indices; neither
    is modified.  ``tol``: weld distance (mesh units, >= 0; None: 1e-6 of the
    bounding-box diagonal of the used vertices).  ``keep``: "largest" or
    "all" components.  Raises ContactEditError when nothing valid is left.
    """
    V, F = _parse(V, F)
    keep = args.choice("keep", keep, ("largest", "all"))
    n, m = len(V), len(F)
    report = []
    src = np.arange(m)

    def drop(mask, kind, text):
        nonlocal F, src
        if mask.any():
            report.append(_entry(kind, mask.sum(), src[mask], text.format(int(mask.sum()))))
            F, src = F[~mask], src[~mask]

    drop(((F < 0) | (F >= n)).any(1), "out_of_range_index",
         "Dropped {} face(s) using a vertex index outside 0.." + str(n - 1))
    with np.errstate(invalid="ignore"):
        badv = ~np.isfinite(V).all(1) | (np.abs(V).max(1) > MAX_COORDINATE)
    drop(badv[F].any(1), "bad_vertex",
         "Dropped {} face(s) using a vertex with a non-finite or overflowing position "
         f"(|x| > {MAX_COORDINATE:g})")
    if not len(F):
        raise ContactEditError("Nothing left to repair: every face uses a missing or broken vertex")
    used = np.unique(F)
    diag = float(np.linalg.norm(np.ptp(V[used], axis=0)))
    tol = 1e-6 * diag if tol is None else args.number("tol", tol, lo=0.0)

    # weld: F indexes the lowest input vertex of each weld class
    cls = weld(V[used], tol)
    low = np.full(cls.max() + 1, n, np.int64)
    np.minimum.at(low, cls, used)
    rep = np.arange(n)
    rep[used] = low[cls]
    merged = used[rep[used] != used]
    if len(merged):
        report.append(_entry("weld", len(merged), merged,
                             f"Welded {len(merged)} vertex(es) onto others closer than {tol:.3g} "
                             "(duplicates, zero-length edges)"))
    F = rep[F]

    counts = {"repeated_vertex": 0, "duplicate_face": 0, "needle": 0, "flip": 0, "dropped_sliver": 0}
    firsts = {k: [] for k in counts}
    for _ in range(MAX_ROUNDS):
        for kind, mask in (("repeated_vertex", _repeats(F)), ("duplicate_face", None)):
            mask = _duplicates(F) if mask is None else mask
            counts[kind] += int(mask.sum())
            firsts[kind] += src[mask][:5].tolist()
            F, src = F[~mask], src[~mask]
        if not len(F):
            raise ContactEditError("Nothing left after repair: every face collapsed")
        bad = face_quality(V, F) < REPAIR_QUALITY
        if not bad.any():
            break
        firsts["needle"] += src[bad][:5].tolist()
        h = float(np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean())
        F, src, relabel, (a, b, c) = _fix_slivers(V, F, src, bad, h)
        rep = relabel[rep]
        counts["needle"] += a
        counts["flip"] += b
        counts["dropped_sliver"] += c
    else:
        bad = face_quality(V, F) < REPAIR_QUALITY
        counts["dropped_sliver"] += int(bad.sum())
        F, src = F[~bad], src[~bad]
    texts = {"repeated_vertex": "Dropped {} face(s) repeating a vertex (collapsed by welding or in the input)",
             "duplicate_face": "Dropped {} duplicate face(s) (same three vertices as an earlier face)",
             "needle": "Collapsed the short edge of {} sliver face(s) (needles)",
             "flip": "Flipped the long edge of {} sliver face(s) (caps; their apex now splits the neighbour)",
             "dropped_sliver": "Dropped {} sliver face(s) that could not be flipped (on a boundary)"}
    for kind, cnt in counts.items():
        if cnt:
            first = firsts["needle"] if kind in ("needle", "flip", "dropped_sliver") else firsts[kind]
            report.append(_entry(kind, cnt, first, texts[kind].format(cnt)))

    # orientation and non-manifold splitting (libigl), then components
    import igl
    F0 = F.copy()
    ukey = np.sort(np.column_stack([F.reshape(-1), F[:, [1, 2, 0]].reshape(-1)]), axis=1)
    _, inv, cnt = np.unique(ukey[:, 0] * np.int64(n) + ukey[:, 1], return_inverse=True, return_counts=True)
    nm_edges = np.flatnonzero(cnt > 2)
    if len(nm_edges):
        h0 = np.flatnonzero(np.isin(inv.reshape(-1), nm_edges))
        report.append(_entry("non_manifold_edge", len(nm_edges), F.reshape(-1)[h0],
                             f"Split {len(nm_edges)} non-manifold edge(s) (more than two faces on an edge)"))
    FB, _ = igl.bfs_orient(np.ascontiguousarray(F))
    SF, SVI = igl.split_nonmanifold(np.ascontiguousarray(FB))
    SF, SVI = np.asarray(SF, np.int64), np.asarray(SVI, np.int64)
    Vs = V[SVI]
    copies = np.bincount(SVI, minlength=n)
    split_v = np.flatnonzero(copies > 1)
    on_nm = np.zeros(n, bool)
    if len(nm_edges):
        on_nm[ukey[np.isin(inv.reshape(-1), nm_edges)].reshape(-1)] = True
    pinched = split_v[~on_nm[split_v]]
    if len(pinched):
        report.append(_entry("non_manifold_vertex", len(pinched), pinched,
                             f"Split {len(pinched)} non-manifold vertex(es) (separate fans of faces meeting "
                             "at one vertex) into one copy per fan"))
    # SF rows correspond to F rows; restore input windings for the vote
    SF, comp = _orient(Vs, SF, _as_in(SF, F0, SVI))
    col = np.argmax(SVI[SF] == F0[:, [0]], axis=1)          # keep each face's first corner
    SF = SF[np.arange(len(SF))[:, None], (col[:, None] + np.arange(3)) % 3]
    flipped = _parity(SVI[SF], F0)
    if flipped.any():
        report.append(_entry("flipped_face", flipped.sum(), src[flipped],
                             f"Flipped {int(flipped.sum())} face(s) to a consistent, outward orientation"))
    k = comp.max() + 1
    if k > 1 and keep == "largest":
        area = np.linalg.norm(np.cross(Vs[SF[:, 1]] - Vs[SF[:, 0]], Vs[SF[:, 2]] - Vs[SF[:, 0]]), axis=1)
        best = int(np.argmax(np.bincount(comp, area, minlength=k)))
        off = comp != best
        report.append(_entry("dropped_component", k - 1, src[off],
                             f"Kept the largest of {k} components; dropped {k - 1} (with {int(off.sum())} "
                             "face(s)): geodesics cannot cross between components"))
        SF, src = SF[~off], src[~off]

    # compact
    usedv = np.flatnonzero(np.bincount(SF.reshape(-1), minlength=len(Vs)))
    usedv = usedv[np.argsort(SVI[usedv], kind="stable")]     # output vertices in input order
    remap = np.full(len(Vs), -1, np.int64)
    remap[usedv] = np.arange(len(usedv))
    vertex_source = SVI[usedv]
    Fo = remap[SF]
    Vo = V[vertex_source]
    first_copy = np.full(n, -1, np.int64)
    first_copy[vertex_source[::-1]] = np.arange(len(vertex_source))[::-1]
    vertex_map = first_copy[rep]
    gone = np.setdiff1d(np.arange(n), np.unique(vertex_source))
    gone = gone[vertex_map[gone] < 0]
    if len(gone):
        report.append(_entry("unreferenced_vertex", len(gone), gone,
                             f"Dropped {len(gone)} vertex(es) no kept face uses"))
    check_mesh(Vo, Fo)
    return Repaired(Vo, Fo, report, vertex_map, vertex_source, src.astype(np.int64))


def _as_in(SF, F0, SVI):
    """The input winding of each face in the split vertex numbering."""
    G = SVI[SF]
    return np.where(_parity(F0, G)[:, None], SF[:, [0, 2, 1]], SF)


def summary(report):
    """One line per change of a repair report (for the status bar / logs)."""
    if not report:
        return "The mesh needed no repair"
    return "; ".join(e["message"] for e in report)


def map_to_repaired(mesh, V, F, faces, bary):
    """Surface points (``faces`` (k,), ``bary`` (k,3)) given on the input
    arrays (V, F) of a repair -> (faces, bary) on the repaired ``mesh``.

    Through ``mesh.face_map`` where the point's face survived (same corners,
    possibly rotated or flipped: the barycentric coordinates are permuted,
    exact), else the closest point on ``mesh`` to the point's input position."""
    V, F = np.asarray(V, float), np.asarray(F, np.int64)
    faces = np.asarray(faces, np.int64).reshape(-1)
    bary = np.asarray(bary, float).reshape(-1, 3)
    P = np.einsum("ki,kij->kj", bary, V[F[faces]])
    inv = np.full(len(F), -1, np.int64)
    inv[mesh.face_map] = np.arange(mesh.n_faces)
    out = inv[faces]
    ok = out >= 0
    T_in = V[F[faces[ok]]]                              # (k,3,3) input corners
    T_out = mesh.V[mesh.F[out[ok]]]
    d = np.linalg.norm(T_out[:, :, None] - T_in[:, None], axis=3)   # (k, out corner, in corner)
    perm = d.argmin(axis=2)
    scale = np.linalg.norm(T_in[:, 1] - T_in[:, 0], axis=1)
    good = (np.sort(perm, axis=1) == np.arange(3)).all(1) & (d.min(axis=2).max(1) <= 1e-9 * scale)
    rf, rb = np.empty(len(faces), np.int64), np.empty((len(faces), 3))
    idx = np.flatnonzero(ok)[good]
    rf[idx] = out[idx]
    rb[idx] = np.take_along_axis(bary[idx], perm[good], axis=1)
    rest = np.setdiff1d(np.arange(len(faces)), idx)
    if len(rest):
        rf[rest], rb[rest] = mesh.closest_points(P[rest])
    return rf, rb
