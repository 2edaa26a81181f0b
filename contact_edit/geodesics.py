# SPDX-License-Identifier: GPL-3.0-or-later
"""Geodesic tracing with the end state potpourri3d does not return.

potpourri3d's ``GeodesicTracer.trace_geodesic_from_face`` gives only a 3D
polyline (start, one point per edge crossing, end).  :func:`trace` recovers the
end face and barycentric coordinates by walking the crossings through the face
adjacency (vectorized over all traces; an AABB query on the last segment's
midpoint is the fallback), the final direction from the last segment (hinged
into the end face when that segment is ~0), the length travelled and whether a
boundary stopped the trace.  Lengths are in mesh units, angles in radians.
"""
from dataclasses import dataclass

import numpy as np

from . import tangent
from .errors import ContactEditError
from .local import LocalSurface
from scipy.sparse.csgraph import dijkstra


@dataclass
class Trace:
    """Result of tracing k geodesics (all arrays have k rows)."""
    faces: np.ndarray       # (k,) end face
    bary: np.ndarray        # (k,3) end barycentric coordinates
    dirs: np.ndarray        # (k,3) unit direction of travel at the end, in the end face
    length: np.ndarray      # (k,) length actually travelled
    hit_boundary: np.ndarray  # (k,) bool: stopped short at a mesh boundary
    paths: list = None      # optional: per trace (points (p,3), segment faces (p-1,))


_MAX_ITER = 2 ** 62


def _polylines(mesh, faces, bary, dirs, lengths):
    # the bound C++ tracer directly: potpourri3d's wrapper only re-wraps arrays
    tr = mesh.tracer.bound_tracer
    vec = dirs * lengths[:, None]
    out = []
    for f, b, d, L in zip(faces.tolist(), bary, vec, lengths.tolist()):
        out.append(None if L <= 0.0 else tr.trace_geodesic_from_face(f, b, d, _MAX_ITER))
    return out


def trace(mesh, faces, bary, dirs, lengths, paths=False):
    """Trace straightest geodesics from surface points.

    ``dirs`` are unit 3D directions in the start faces' planes (use
    :mod:`tangent` to get them), ``lengths`` the distances to travel.
    With ``paths=True`` each trace also returns its polyline and the face of
    every segment.
    """
    faces = np.asarray(faces, np.int64)
    bary = np.asarray(bary, float)
    dirs = np.asarray(dirs, float)
    lengths = np.broadcast_to(np.asarray(lengths, float), faces.shape).copy()
    if not (np.isfinite(lengths).all() and np.isfinite(dirs).all()):
        raise ContactEditError("Geodesic trace got a NaN or infinite direction/length")
    k = len(faces)
    polys = _polylines(mesh, faces, bary, dirs, lengths)
    counts = np.array([2 if p is None else len(p) for p in polys], np.int64)
    start_pos = mesh.positions(faces, bary)
    pts = np.concatenate([np.stack([start_pos[i], start_pos[i]]) if p is None else p
                          for i, p in enumerate(polys)]) if k else np.zeros((0, 3))
    if not np.isfinite(pts).all():
        raise ContactEditError("Geodesic tracing produced NaN (is the mesh valid?)")
    offs = np.zeros(k + 1, np.int64)
    np.cumsum(counts, out=offs[1:])
    seg = pts[1:] - pts[:-1]
    seglen = np.linalg.norm(seg, axis=1)
    seglen[offs[1:-1] - 1] = 0.0                    # between two polylines, not a segment
    if k < 16:
        return _recover_by_aabb(mesh, faces, dirs, lengths, pts, offs, counts, seg, seglen, paths)
    # walk the crossings: interior polyline point j lies on an edge of the current face
    nb = mesh.face_neighbors
    M = mesh.bary_matrices
    V0 = mesh.V[mesh.F[:, 0]]
    cur = faces.copy()
    prev = np.full(k, -1, np.int64)      # face before the last crossing
    prev_edge = np.full(k, -1, np.int64)
    seg_faces = np.empty(len(pts), np.int64) if paths else None
    if paths:
        seg_faces[offs[:-1]] = cur
    ncross = counts - 2
    for j in range(1, int(ncross.max()) + 1 if k else 1):
        act = np.flatnonzero(ncross >= j)
        x = pts[offs[act] + j]
        f = cur[act]
        b12 = np.einsum("kij,kj->ki", M[f], x - V0[f])
        b = np.column_stack([1.0 - b12.sum(axis=1), b12])
        c = (np.argmin(b, axis=1) + 1) % 3
        g = nb[f, c]
        ok = g >= 0
        prev[act[ok]], prev_edge[act[ok]] = f[ok], c[ok]
        cur[act[ok]] = g[ok]
        if paths:
            seg_faces[offs[act] + j] = cur[act]

    end = pts[offs[1:] - 1]
    endb = mesh.barycentric(cur, end)
    # validate: the end point must lie in the final face; otherwise ask the AABB
    N = mesh.face_normals
    off_plane = np.abs(np.einsum("ij,ij->i", end - V0[cur], N[cur]))
    h = mesh.mean_edge_length
    bad = np.flatnonzero((endb.min(axis=1) < -1e-6) | (off_plane > 1e-6 * h))
    if len(bad):
        mid = 0.5 * (end[bad] + pts[offs[1:][bad] - 2])
        _, fb, _ = mesh.aabb.squared_distance(mesh.V, mesh.F, mid)
        cur[bad] = fb
        prev[bad] = -1
        endb[bad] = mesh.barycentric(cur[bad], end[bad])
    last = offs[1:] - 2                             # index of the last segment's start
    last_len = seglen[last]
    d_end = seg[last] / np.where(last_len > 0, last_len, 1.0)[:, None]
    tiny = last_len <= 1e-9 * h
    # a ~0 last segment right after a crossing: use the previous segment, hinged
    hing = np.flatnonzero(tiny & (counts >= 3) & (prev >= 0))
    if len(hing):
        pl = seglen[last[hing] - 1]
        dp = seg[last[hing] - 1] / np.where(pl > 0, pl, 1.0)[:, None]
        _, d_end[hing] = tangent.hinge(mesh, prev[hing], prev_edge[hing], dp)
    rest = np.flatnonzero(tiny & ~np.isin(np.arange(k), hing))
    d_end[rest] = dirs[rest]
    return _result(mesh, cur, endb, d_end, seglen, lengths, pts, offs, seg_faces)


def _result(mesh, endf, endb, d_end, seglen, lengths, pts, offs, seg_faces):
    """Shared end of both recoveries: clean barycentrics, keep the end
    direction in the end face's plane, length travelled, boundary flag, paths."""
    k = len(endf)
    h = mesh.mean_edge_length
    endb = np.clip(endb, 0.0, None)
    endb /= endb.sum(axis=1, keepdims=True)
    N = mesh.face_normals[endf]
    d_end = d_end - np.einsum("ij,ij->i", d_end, N)[:, None] * N
    d_end /= np.maximum(np.linalg.norm(d_end, axis=1, keepdims=True), 1e-300)
    travelled = np.add.reduceat(np.append(seglen, 0.0), offs[:-1])[:k] if k else np.zeros(0)
    hit = travelled < lengths * (1.0 - 1e-7) - 1e-12 * h
    res = Trace(endf, endb, d_end, travelled, hit)
    if seg_faces is not None:
        res.paths = [(pts[offs[i]:offs[i + 1]], seg_faces[offs[i]:offs[i + 1] - 1]) for i in range(k)]
    return res


def _recover_by_aabb(mesh, faces, dirs, lengths, pts, offs, counts, seg, seglen, paths):
    """End state of a few (possibly long) traces: one batched AABB query on
    segment midpoints instead of a sequential walk over many crossings."""
    k = len(faces)
    h = mesh.mean_edge_length
    within = np.ones(len(seg), bool)
    within[offs[1:-1] - 1] = False                 # between two polylines
    last = offs[1:] - 2
    # per trace, the last segment that is not ~0 (a ~0 one right after a
    # crossing has no face of its own)
    use = last.copy()
    for i in range(k):
        j = last[i]
        while j > offs[i] and seglen[j] <= 1e-9 * h:
            j -= 1
        use[i] = j
    want = np.flatnonzero(within) if paths else use
    mid = 0.5 * (pts[want] + pts[want + 1])
    _, fw, _ = mesh.aabb.squared_distance(mesh.V, mesh.F, mid)
    fw = fw.astype(np.int64)
    seg_faces = None
    if paths:
        seg_faces = np.empty(len(pts), np.int64)
        seg_faces[want] = fw
        endf = seg_faces[use]
    else:
        endf = fw
    endf = np.where((counts == 2) & (lengths <= 0), faces, endf)    # zero-length traces
    endb = mesh.barycentric(endf, pts[offs[1:] - 1])
    ul = seglen[use]
    d_end = np.where((ul > 1e-9 * h)[:, None], seg[use] / np.maximum(ul, 1e-300)[:, None], dirs)
    return _result(mesh, endf, endb, d_end, seglen, lengths, pts, offs, seg_faces)


# ---------------------------------------------------------------- shooting
def shoot(mesh, src_faces, src_bary, ref_dirs, dst_faces, dst_bary, r0=None, theta0=None,
          tol=1e-9, max_iter=30):
    """Newton shooting: find (r, theta) with exp_src(r, theta) = dst.

    theta is relative to ``ref_dirs`` (tangent directions at the sources).
    The Jacobian is the flat one (d/dr = end direction, d/dtheta = r N x t),
    refined by a per-point secant on theta.  Initial guess: given, or the
    chord projected into the source tangent plane.  ``tol`` is relative to h.
    Returns (r, theta, err) with err the final 3D miss distance (mesh units).
    """
    sf = np.asarray(src_faces, np.int64)
    sb = np.asarray(src_bary, float)
    ref = np.asarray(ref_dirs, float)
    target = mesh.positions(dst_faces, dst_bary)
    start = mesh.positions(sf, sb)
    h = mesh.mean_edge_length
    ref_angle = tangent.chart_angle(mesh, sf, sb, ref)
    if r0 is None or theta0 is None:
        chord = target - start
        r_e = np.linalg.norm(chord, axis=1)
        pf, pb, pdir = tangent.project_direction(mesh, sf, sb, np.where(r_e[:, None] > 0, chord, ref))
        th_e = tangent.chart_angle(mesh, pf, pb, pdir) - ref_angle
        r = r_e if r0 is None else np.asarray(r0, float).copy()
        th = th_e if theta0 is None else np.asarray(theta0, float).copy()
    else:
        r = np.asarray(r0, float).copy()
        th = np.asarray(theta0, float).copy()
    k = len(sf)
    best_err = np.full(k, np.inf)
    best_r, best_th = r.copy(), th.copy()
    gain = np.ones(k)                      # secant correction of the theta Jacobian
    last_lat = np.zeros(k)
    last_dth = np.zeros(k)
    active = np.arange(k)
    N = mesh.face_normals
    for it in range(max_iter):
        if not len(active):
            break
        a = active
        neg = r[a] < 0
        r[a[neg]] = -r[a[neg]]
        th[a[neg]] += np.pi
        f, b, d = tangent.chart_direction(mesh, sf[a], sb[a], ref_angle[a] + th[a])
        res = trace(mesh, f, b, d, r[a])
        end = mesh.positions(res.faces, res.bary)
        e = target[a] - end
        err = np.linalg.norm(e, axis=1)
        better = err < best_err[a]
        best_err[a[better]] = err[better]
        best_r[a[better]], best_th[a[better]] = r[a[better]], th[a[better]]
        done = err <= tol * h
        n = N[res.faces]
        t = res.dirs
        lat_dir = np.cross(n, t)
        e_r = np.einsum("ij,ij->i", e, t)
        e_l = np.einsum("ij,ij->i", e, lat_dir)
        if it > 0:    # secant: how much lateral miss did the last theta step remove?
            moved = last_lat[a] - e_l
            ok = (np.abs(last_dth[a]) > 1e-12) & (np.abs(moved) > 1e-14 * h)
            est = moved / np.where(ok, last_dth[a] * np.maximum(r[a], 1e-300), 1.0)
            gain[a[ok]] = np.clip(est[ok], 0.2, 5.0)
        dth = e_l / np.maximum(r[a] * gain[a], 1e-12 * h)
        dth = np.clip(dth, -0.6, 0.6)
        dr = np.clip(e_r, -0.5 * np.maximum(r[a], h), None)
        last_lat[a], last_dth[a] = e_l, dth
        upd = ~done
        r[a[upd]] += dr[upd]
        th[a[upd]] += dth[upd]
        zero = r[a] <= 1e-14 * h
        r[a[zero]] = 0.0
        active = a[upd & ~zero]
    th = (best_th + np.pi) % (2 * np.pi) - np.pi
    return best_r, th, best_err


# ---------------------------------------------------------------- logmap
def log_map(mesh, src_face, src_bary, ref_dir, faces, bary, refine=True, local=None,
            radius=None):
    """Logarithmic map from one surface point: (r, theta) of target surface points.

    theta is relative to ``ref_dir`` (a tangent direction at the source).  The
    VHM (AffineLocal) logmap of the nearest vertex is shifted to the source
    point; ``refine=True`` polishes it by Newton shooting so that
    exp(log p) = p to ~1e-9 h.  The VHM runs on a local submesh (``local``, or
    one built with ``radius``, default: reach every target + 4 h).
    """
    faces, bary = mesh.check_points(faces, bary)
    sf = np.array([int(src_face)])
    sb = np.asarray(src_bary, float).reshape(1, 3)
    ref = np.asarray(ref_dir, float).reshape(1, 3)
    v = int(mesh.nearest_vertices(sf, sb)[0])
    if local is None:
        if radius is None:
            d = np.linalg.norm(mesh.positions(faces, bary) - mesh.positions(sf, sb), axis=1)
            radius = 2.0 * float(d.max(initial=0.0)) + 4.0 * mesh.mean_edge_length
        local = LocalSurface(mesh, [v], radius)
    r, th = _vhm_guess(mesh, local, v, sf, sb, ref, faces, bary)
    if refine:
        k = len(faces)
        r, th, _ = shoot(mesh, np.repeat(sf, k), np.repeat(sb, k, axis=0), np.repeat(ref, k, axis=0),
                         faces, bary, r, th)
    return r, th


def _vhm_guess(mesh, local, v, sf, sb, ref, faces, bary):
    """Initial (r, theta) from the VHM logmap at vertex v, shifted to the source."""
    logv = local.log_map(v)
    _, _, Nl = local.frames
    lv = local.local_vertex[v]
    n = Nl[lv]
    u = local.interpolate(logv, faces, bary)
    shift = mesh.positions(sf, sb)[0] - mesh.V[v]
    u = u - (shift - (shift @ n) * n)
    # within ~2 h of the source, interpolating the log vectors is poor (the
    # field is radial there); the chord projected into the tangent plane is
    # accurate to O(r^3 curvature)
    chord = mesh.positions(faces, bary) - mesh.positions(sf, sb)[0]
    near = np.linalg.norm(chord, axis=1) < 2.0 * mesh.mean_edge_length
    u[near] = chord[near]
    r = np.linalg.norm(u, axis=1)
    k = len(faces)
    pf, pb, pd = tangent.project_direction(mesh, np.repeat(sf, k), np.repeat(sb, k, axis=0),
                                           np.where(r[:, None] > 0, u, ref))
    r[near] = np.linalg.norm(chord[near], axis=1)
    th = tangent.chart_angle(mesh, pf, pb, pd) - tangent.chart_angle(mesh, sf, sb, ref)[0]
    return r, th


# ---------------------------------------------------------------- paths
@dataclass
class GeodesicPath:
    """A traced shortest geodesic between two surface points."""
    points: np.ndarray      # (p,3) polyline: start, edge crossings, end
    seg_faces: np.ndarray   # (p-1,) face of each segment
    length: float
    start_dir: tuple        # (face, bary, dir) at the start, traceable
    end_dir: np.ndarray     # direction of travel at the end (in the end face)
    end_face: int
    error: float            # miss distance at the end (mesh units)


def shortest_path(mesh, a, b, tol=0.05):
    """Shortest geodesic between surface points a=(face, bary) and b.

    A flip geodesic between the nearest vertices (on a local submesh, potpourri3d)
    gives the guess; Newton shooting from a makes it end exactly at b, and the
    final trace gives the edge crossings.
    """
    fa, ba = mesh.check_points([a[0]], [a[1]])
    fb, bb = mesh.check_points([b[0]], [b[1]])
    comp = mesh.components
    if comp[fa[0]] != comp[fb[0]]:
        raise ContactEditError("The two points are on separate pieces of the mesh: "
                               "no geodesic connects them")
    h = mesh.mean_edge_length
    pa, pb = mesh.positions(fa, ba)[0], mesh.positions(fb, bb)[0]
    if np.linalg.norm(pa - pb) <= 1e-9 * h:
        raise ContactEditError("The two points coincide: pick two different points")
    va, vb = mesh.nearest_vertices(fa, ba)[0], mesh.nearest_vertices(fb, bb)[0]
    # ellipse-shaped region around the edge-graph path
    g = mesh.edge_graph
    da = dijkstra(g, directed=False, indices=[va], limit=np.inf)[0] if mesh.n_vertices < 20000 else None
    if da is None:
        # grow the radius until vb is reached
        rad = 4.0 * np.linalg.norm(pa - pb) + 4 * h
        while True:
            da = dijkstra(g, directed=False, indices=[va], limit=rad)[0]
            if np.isfinite(da[vb]):
                break
            rad *= 2
    D = float(da[vb])
    if not np.isfinite(D):
        raise ContactEditError("No path over the surface connects the two points")
    db = dijkstra(g, directed=False, indices=[vb], limit=1.3 * D + 6 * h)[0]
    seeds = np.flatnonzero(np.isfinite(da) & np.isfinite(db) & (da + db <= 1.3 * D + 6 * h))
    region = LocalSurface(mesh, seeds, 2 * h)
    X, Y, _ = mesh.face_frames
    if va != vb:
        poly = region.flip_path(va, vb)
        seglen = np.linalg.norm(np.diff(poly, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seglen)])
        look = min(3 * h, 0.5 * cum[-1])
        j = min(int(np.searchsorted(cum, look)), len(poly) - 1)
        aim = poly[j] - pa
        r0 = float(cum[-1] - cum[j] + np.linalg.norm(poly[j] - pa) + np.linalg.norm(pb - poly[-1]))
    else:
        aim = pb - pa
        r0 = float(np.linalg.norm(aim))
    sf, sb, sd = tangent.project_direction(mesh, fa, ba, aim[None])
    r, th, err = shoot(mesh, sf, sb, sd, fb, bb, np.array([r0]), np.array([0.0]))
    if err[0] > tol * h:
        r2, th2, err2 = shoot(mesh, sf, sb, sd, fb, bb)    # retry from the chord
        if err2[0] < err[0]:
            r, th, err = r2, th2, err2
    if err[0] > tol * h:
        r, th, err = _sweep(mesh, sf, sb, sd, fb, bb, r0, (r, th, err))
    if err[0] > tol * h:
        raise ContactEditError(
            f"Could not trace a geodesic between the points (missed by {err[0] / h:.2f} edge lengths)")
    f0, b0, d0 = tangent.rotate(mesh, sf, sb, sd, th)
    res = trace(mesh, f0, b0, d0, r, paths=True)
    pts, segf = res.paths[0]
    return GeodesicPath(pts, segf, float(res.length[0]), (int(f0[0]), b0[0], d0[0]),
                        res.dirs[0], int(res.faces[0]), float(err[0]))


def _sweep(mesh, sf, sb, sd, fb, bb, r0, best, angles=(0.15, 0.35, 0.7, 1.2)):
    """Shoot from a fan of start angles around the guess (both sides) and
    from 0.8 / 1.2 x its length: the shot that lands closest.  For the pairs
    one Newton shot from the flip-path direction misses (saddles, coarse or
    strongly curved meshes)."""
    th0 = np.concatenate([[a, -a] for a in angles] + [[0.0, 0.0]])
    rr = np.full(len(th0), float(r0))
    rr[-2:] *= (0.8, 1.2)
    k = len(th0)
    r, th, err = shoot(mesh, np.repeat(sf, k), np.repeat(sb, k, axis=0), np.repeat(sd, k, axis=0),
                       np.repeat(fb, k), np.repeat(bb, k, axis=0), rr, th0)
    j = int(np.argmin(err))
    if err[j] < best[2][0]:
        return r[j:j + 1], th[j:j + 1], err[j:j + 1]
    return best


def transport(mesh, src, direction, dst):
    """Parallel-transport a tangent direction from surface point src to dst
    along the shortest geodesic.  ``src``/``dst`` are (face, bary); returns
    (face, bary, dir) at dst with dir traceable (in the face it points into).
    A long path that one shot cannot hit (e.g. from one finger to the next)
    is split at waypoints of the edge-flip geodesic and transported leg by leg."""
    try:
        return _transport_leg(mesh, src, direction, dst)
    except ContactEditError:
        pts = _waypoints(mesh, src, dst)
    f, b, d = src[0], np.asarray(src[1], float), np.asarray(direction, float)
    for w in pts[1:]:
        f, b, d = _transport_leg(mesh, (f, b), d, w, tol=0.5)   # a leg may end a hair off
    return f, b, d


def _waypoints(mesh, a, b, legs=10):
    """Surface points along the edge-flip geodesic a -> b (a and b included)."""
    fa, ba = mesh.check_points([a[0]], [a[1]])
    fb, bb = mesh.check_points([b[0]], [b[1]])
    va, vb = mesh.nearest_vertices(fa, ba)[0], mesh.nearest_vertices(fb, bb)[0]
    d = dijkstra(mesh.edge_graph, directed=False, indices=[va], limit=np.inf)[0]
    db = dijkstra(mesh.edge_graph, directed=False, indices=[vb], limit=np.inf)[0]
    D = float(d[vb])
    if not np.isfinite(D):
        raise ContactEditError("No path over the surface connects the two points")
    h = mesh.mean_edge_length
    seeds = np.flatnonzero(d + db <= 1.3 * D + 6 * h)
    poly = LocalSurface(mesh, seeds, 2 * h).flip_path(va, vb)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poly, axis=0), axis=1))])
    ts = np.linspace(0, cum[-1], legs + 1)[1:-1]
    idx = np.searchsorted(cum, ts)
    wf, wb = mesh.closest_points(poly[np.clip(idx, 0, len(poly) - 1)])
    return [(int(fa[0]), ba[0])] + [(int(x), y) for x, y in zip(wf, wb)] + [(int(fb[0]), bb[0])]


def _transport_leg(mesh, src, direction, dst, tol=0.05):
    path = shortest_path(mesh, src, dst, tol=tol)
    f0, b0, d0 = path.start_dir
    sf = np.array([src[0]])
    sb = np.asarray(src[1], float).reshape(1, 3)
    psi = tangent.signed_angle(mesh, np.array([f0]), b0[None], d0[None], sf,
                               np.asarray(direction, float).reshape(1, 3))
    ef = np.array([path.end_face])
    eb = np.clip(mesh.barycentric(ef, path.points[-1:]), 0, None)
    eb /= eb.sum()
    return tuple(x[0] for x in tangent.rotate(mesh, ef, eb, path.end_dir[None], psi))
