# SPDX-License-Identifier: GPL-3.0-or-later
"""Geodesic tracing with the end state potpourri3d does not return, Newton
shooting and the logarithmic map built on it.

potpourri3d's ``GeodesicTracer.trace_geodesic_from_face`` gives only a 3D
polyline (start, one point per edge crossing, end).  :func:`trace` recovers the
end face and barycentric coordinates by walking the crossings through the face
adjacency (vectorized over all traces; an AABB query on the last segment's
midpoint is the fallback), the final direction from the last segment (hinged
into the end face when that segment is ~0), the length travelled and whether a
boundary stopped the trace.  :func:`shoot` solves exp_a(r, theta) = b,
:func:`log_map` gives (r, theta) from one point.  Shortest geodesics between
two points and parallel transport along them: :mod:`.paths`.  Lengths are in
mesh units, angles in radians.
"""
from dataclasses import dataclass

import numpy as np

from . import args, tangent
from .errors import ContactEditError
from .pointargs import surface_point, surface_points
from .local import LocalSurface


@dataclass
class Trace:
    """Result of tracing k geodesics (all arrays have k rows)."""
    faces: np.ndarray       # (k,) end face
    bary: np.ndarray        # (k,3) end barycentric coordinates
    dirs: np.ndarray        # (k,3) unit direction of travel at the end, in the end face
    length: np.ndarray      # (k,) length actually travelled
    hit_boundary: np.ndarray  # (k,) bool: stopped short at a mesh boundary
    paths: list = None      # optional: per trace (points (p,3), segment faces (p-1,))


def max_iterations(mesh):
    """Face crossings one trace may make: a trace of args.max_trace_length
    (4x the total edge length, ~6 n_faces h) crosses ~1.5 edges per h, so
    16 n_faces + 1024 is never reached by a legal trace; it only stops a
    trace that would loop (a safety net behind the length check)."""
    return 16 * mesh.n_faces + 1024


def _polylines(mesh, faces, bary, dirs, lengths):
    # the bound C++ tracer directly: potpourri3d's wrapper only re-wraps arrays
    tr = mesh.tracer.bound_tracer
    vec = dirs * lengths[:, None]
    cap = max_iterations(mesh)
    out = []
    for f, b, d, L in zip(faces.tolist(), bary, vec, lengths.tolist()):
        out.append(None if L <= 0.0 else tr.trace_geodesic_from_face(f, b, d, cap))
    return out


def trace(mesh, faces, bary, dirs, lengths, paths=False):
    """Trace straightest geodesics from surface points.

    ``dirs`` are unit 3D directions in the start faces' planes (use
    :mod:`tangent` to get them), ``lengths`` the distances to travel.
    With ``paths=True`` each trace also returns its polyline and the face of
    every segment.
    """
    faces = args.indices("faces", faces, mesh.n_faces, "mesh faces").reshape(-1)
    k = len(faces)
    bary = args.array("bary", bary, (k, 3))
    dirs = args.array("dirs", dirs, (k, 3))
    L = args.array("lengths", lengths, (k,) if np.ndim(lengths) else ())
    if (L < 0).any():
        raise ContactEditError("lengths must be >= 0 (mesh units)")
    lengths = np.broadcast_to(L, faces.shape).copy()
    args.check_trace_lengths(mesh, lengths, "A geodesic trace")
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
    sf, sb = surface_points(mesh, src_faces, src_bary, "src")
    dst_faces, dst_bary = surface_points(mesh, dst_faces, dst_bary, "dst")
    if len(dst_faces) != len(sf):
        raise ContactEditError(f"shoot needs one target per source, got {len(sf)} and {len(dst_faces)}")
    ref = args.array("ref_dirs", ref_dirs, (len(sf), 3))
    tol = args.positive("tol", tol)
    max_iter = args.number("max_iter", max_iter, lo=1, hi=1000, integer=True)
    if r0 is not None:
        r0 = args.array("r0", r0, (len(sf),))
    if theta0 is not None:
        theta0 = args.array("theta0", theta0, (len(sf),))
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
    stall = np.zeros(k, np.int64)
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
        # a point whose miss has not shrunk by 10 % in 4 steps is not converging
        # (e.g. behind a saddle vertex): stop spending traces on it
        stall[a] = np.where(err < 0.9 * best_err[a], 0, stall[a] + 1)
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
        active = a[upd & ~zero & (stall[a] < 4)]
    th = (best_th + np.pi) % (2 * np.pi) - np.pi
    return best_r, th, best_err


# ---------------------------------------------------------------- logmap
def log_map(mesh, src_face, src_bary, ref_dir, faces, bary, refine=True, local=None,
            radius=None, return_error=False):
    """Logarithmic map from one surface point: (r, theta) of target surface points.

    theta is relative to ``ref_dir`` (a tangent direction at the source).  The
    VHM (AffineLocal) logmap of the nearest vertex is shifted to the source
    point; ``refine=True`` polishes it by Newton shooting so that
    exp(log p) = p to ~1e-9 h.  The VHM runs on a local submesh (``local``, or
    one built with ``radius``, default: reach every target + 4 h).

    A target the first shot misses by more than 1e-6 h is shot again from the
    chord guess and from a fan of start angles about the best guess, keeping
    the best.  Some targets have no straightest geodesic from the source (a
    saddle vertex's shadow on a coarse mesh): ``return_error=True`` returns
    ``(r, theta, err)`` with ``err`` (k,) the miss of exp(r, theta) in h
    (measured by tracing, also with ``refine=False``), so callers can flag or
    reroute them (``paths.shortest_path`` gives the bent, exact path).
    """
    faces, bary = surface_points(mesh, faces, bary, "targets")
    f0, b0 = surface_point(mesh, (src_face, src_bary), "source")
    sf = np.array([f0])
    sb = b0.reshape(1, 3)
    ref = args.array("ref_dir", ref_dir, (3,)).reshape(1, 3)
    refine = args.flag("refine", refine)
    if radius is not None:
        radius = args.positive("radius", radius)
    v = int(mesh.nearest_vertices(sf, sb)[0])
    if local is None:
        if radius is None:
            d = np.linalg.norm(mesh.positions(faces, bary) - mesh.positions(sf, sb), axis=1)
            radius = 2.0 * float(d.max(initial=0.0)) + 4.0 * mesh.mean_edge_length
        local = LocalSurface(mesh, [v], radius)
    r, th = _vhm_guess(mesh, local, v, sf, sb, ref, faces, bary)
    return_error = args.flag("return_error", return_error)
    k = len(faces)
    src = (np.repeat(sf, k), np.repeat(sb, k, axis=0), np.repeat(ref, k, axis=0))
    h = mesh.mean_edge_length
    if refine:
        r, th, err = shoot(mesh, *src, faces, bary, r, th)
        r, th, err = _retry_misses(mesh, src, faces, bary, r, th, err)
    elif return_error:
        f, b, d = tangent.rotate(mesh, *src, th)
        res = trace(mesh, f, b, d, r)
        err = np.linalg.norm(mesh.positions(res.faces, res.bary) - mesh.positions(faces, bary), axis=1)
    if return_error:
        return r, th, err / h
    return r, th


RETRY_H = 1e-6                                   # shots missing by more than this (in h) are retried
FAN = np.array([-0.3, -0.1, -0.03, 0.03, 0.1, 0.3])   # fan of start-angle offsets (radians)


def _retry_misses(mesh, src, faces, bary, r, th, err):
    """Shoot the targets missed by > RETRY_H h again, from the chord guess
    (r0=theta0=None) and from the fan FAN about the best angle; keep the best
    shot per target.  Vectorised: one shoot call per guess."""
    h = mesh.mean_edge_length
    miss = np.flatnonzero(err > RETRY_H * h)
    if not len(miss):
        return r, th, err
    best_r, best_th = r[miss], th[miss]          # the fan turns about the first shot's best
    for a in [None] + list(FAN):
        sub = tuple(x[miss] for x in src)
        r0, t0 = (None, None) if a is None else (best_r, best_th + a)
        rr, tt, ee = shoot(mesh, *sub, faces[miss], bary[miss], r0, t0)
        better = ee < err[miss]
        idx = miss[better]
        r[idx], th[idx], err[idx] = rr[better], tt[better], ee[better]
        keep = err[miss] > RETRY_H * h
        miss, best_r, best_th = miss[keep], best_r[keep], best_th[keep]
        if not len(miss):
            break
    return r, th, err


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
