# SPDX-License-Identifier: GPL-3.0-or-later
"""Shortest geodesics between two surface points and parallel transport
along them.

:func:`shortest_path` inserts both points as vertices of a local submesh and
joins them by an edge-flip geodesic (potpourri3d: the exact locally shortest
path on the polyhedral surface).  That path is straight except where it
passes through a mesh vertex (a saddle or boundary vertex, where a shortest
path may bend and no straightest geodesic from the start arrives: the
"shadow" of the vertex); it is split there into straight legs, and each leg
is made to end exactly at its end point by Newton shooting
(:func:`.geodesics.shoot`), with a fan of start angles and lengths, then
halving the leg, when one shot misses.  The traced legs give the edge
crossings (:class:`GeodesicPath`).  :func:`transport` carries a tangent
direction along that path (through the legs' joints in the vertex charts).
Lengths are in mesh units, angles in radians.
"""
from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from . import args, tangent
from .errors import ContactEditError
from .geodesics import shoot, trace
from .local import LocalSurface
from .pointargs import direction as _direction, surface_point


@dataclass
class GeodesicPath:
    """A traced shortest geodesic between two surface points: one straight
    leg, or several (``legs``) joined at mesh vertices where it bends by the
    turning angles ``turning`` (radians, in the vertex charts)."""
    points: np.ndarray      # (p,3) polyline: start, edge crossings (and joints), end
    seg_faces: np.ndarray   # (p-1,) face of each segment
    length: float
    start_dir: tuple        # (face, bary, dir) at the start, traceable
    end_dir: np.ndarray     # direction of travel at the end (in the end face)
    end_face: int
    error: float            # miss distance at the end (mesh units)
    legs: list = None       # straight legs (GeodesicPath each); None: this one is straight
    turning: np.ndarray = None   # (len(legs)-1,) turning angle at each joint

    @property
    def parts(self):
        return [self] if not self.legs else self.legs

    @property
    def total_turning(self):
        return 0.0 if self.turning is None else float(np.sum(self.turning))

    def at(self, mesh, s):
        """(face, bary, dir, turned) at arc length ``s`` along the path: the
        point, the path's direction there (traceable) and the sum of the
        turning angles passed before it."""
        parts = self.parts
        cum = np.concatenate([[0.0], np.cumsum([p.length for p in parts])])
        j = int(np.clip(np.searchsorted(cum, s, side="right") - 1, 0, len(parts) - 1))
        f0, b0, d0 = parts[j].start_dir
        turned = 0.0 if self.turning is None else float(np.sum(self.turning[:j]))
        res = trace(mesh, [f0], b0[None], d0[None], [max(float(s) - cum[j], 0.0)])
        return int(res.faces[0]), res.bary[0], res.dirs[0], turned


def shortest_path(mesh, a, b, tol=0.05):
    """Shortest geodesic between surface points a=(face, bary) and b.

    Raises ContactEditError only when no path over the surface connects the
    points (separate pieces of the mesh) or the legs cannot be traced to
    within ``tol`` h.
    """
    tol = args.number("tol", tol, lo=0.0, hi=10.0, lo_open=True)
    a, b = surface_point(mesh, a, "a"), surface_point(mesh, b, "b")
    fa, ba = np.array([a[0]]), a[1][None]
    fb, bb = np.array([b[0]]), b[1][None]
    comp = mesh.components
    if comp[fa[0]] != comp[fb[0]]:
        raise ContactEditError("The two points are on separate pieces of the mesh: "
                               "no geodesic connects them")
    h = mesh.mean_edge_length
    pa, pb = mesh.positions(fa, ba)[0], mesh.positions(fb, bb)[0]
    if np.linalg.norm(pa - pb) <= 1e-9 * h:
        raise ContactEditError("The two points coincide: pick two different points")
    va, vb = mesh.nearest_vertices(fa, ba)[0], mesh.nearest_vertices(fb, bb)[0]
    region = _region(mesh, va, vb, pa, pb)
    try:
        poly, at, verts = region.point_path((fa[0], ba[0]), (fb[0], bb[0]))
    except (ContactEditError, RuntimeError, ValueError):
        poly = None
    if poly is None:        # the old guess: flip geodesic between the nearest vertices
        poly = region.flip_path(va, vb) if va != vb else np.stack([pa, pb])
        poly = np.vstack([pa, poly[1:-1], pb]) if len(poly) > 2 else np.stack([pa, pb])
        at, verts = np.zeros(0, np.int64), np.zeros(0, np.int64)
    nodes = [(fa, ba)] + [mesh.vertex_points([v]) for v in verts] + [(fb, bb)]
    cuts = [0] + [int(i) for i in at] + [len(poly) - 1]
    legs = [_leg(mesh, nodes[i], nodes[i + 1], poly[cuts[i]:cuts[i + 1] + 1], tol)
            for i in range(len(nodes) - 1)]
    legs = [x for leg in legs for x in leg]
    if len(legs) == 1:
        return legs[0]
    return _join(mesh, legs)


def _region(mesh, va, vb, pa, pb):
    """Local submesh: an ellipse around the edge-graph path va -> vb."""
    h = mesh.mean_edge_length
    g = mesh.edge_graph
    da = dijkstra(g, directed=False, indices=[va], limit=np.inf)[0] if mesh.n_vertices < 20000 else None
    if da is None:
        # grow the radius until vb is reached
        rad = 4.0 * np.linalg.norm(pa - pb) + 4 * h
        while True:
            da = dijkstra(g, directed=False, indices=[va], limit=rad)[0]
            if np.isfinite(da[vb]) or rad > 4 * mesh.total_edge_length:
                break
            rad *= 2
    D = float(da[vb])
    if not np.isfinite(D):
        raise ContactEditError("No path over the surface connects the two points")
    db = dijkstra(g, directed=False, indices=[vb], limit=1.3 * D + 6 * h)[0]
    seeds = np.flatnonzero(np.isfinite(da) & np.isfinite(db) & (da + db <= 1.3 * D + 6 * h))
    return LocalSurface(mesh, seeds, 2 * h)


def _leg(mesh, a, b, piece, tol, depth=0):
    """Straight legs (usually one) from a to b, guessed from ``piece`` (the
    exact polyline a -> b): shot from the first segment's direction, then a
    fan of start angles and lengths, then halved at the polyline's middle."""
    h = mesh.mean_edge_length
    fa, ba = a
    fb, bb = b
    seglen = np.linalg.norm(np.diff(piece, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seglen)])
    j = min(int(np.searchsorted(cum, min(1e-3 * h, 0.5 * cum[-1]))), len(piece) - 1)
    j = max(j, 1)
    aim = piece[j] - piece[0]
    r0 = float(cum[-1])
    if np.linalg.norm(aim) <= 1e-12 * h:
        aim = piece[-1] - piece[0]
    sf, sb, sd = tangent.project_direction(mesh, fa, ba, aim[None])
    r, th, err = shoot(mesh, sf, sb, sd, fb, bb, np.array([r0]), np.array([0.0]))
    if err[0] > 1e-6 * h:
        r2, th2, err2 = shoot(mesh, sf, sb, sd, fb, bb)    # retry from the chord
        if err2[0] < err[0]:
            r, th, err = r2, th2, err2
    if err[0] > 1e-6 * h:
        r, th, err = _sweep(mesh, sf, sb, sd, fb, bb, r0, (r, th, err))
    if err[0] > tol * h:
        if depth < 3 and len(piece) > 2:          # halve the leg at an edge crossing
            k = int(np.clip(np.searchsorted(cum, 0.5 * cum[-1]), 1, len(piece) - 2))
            mf, mb = mesh.closest_points(piece[k:k + 1])
            mid = (mf, mb)
            return (_leg(mesh, a, mid, piece[:k + 1], tol, depth + 1)
                    + _leg(mesh, mid, b, piece[k:], tol, depth + 1))
        raise ContactEditError(
            f"Could not trace a geodesic between the points (missed by {err[0] / h:.2f} edge lengths)")
    f0, b0, d0 = tangent.rotate(mesh, sf, sb, sd, th)
    res = trace(mesh, f0, b0, d0, r, paths=True)
    pts, segf = res.paths[0]
    return [GeodesicPath(pts, segf, float(res.length[0]), (int(f0[0]), b0[0], d0[0]),
                         res.dirs[0], int(res.faces[0]), float(err[0]))]


def _join(mesh, legs):
    """One GeodesicPath from straight legs; turning angle at each joint =
    angle from the arriving to the leaving direction (joint's chart)."""
    turning = np.empty(len(legs) - 1)
    for i, (p, q) in enumerate(zip(legs[:-1], legs[1:])):
        f0, b0, d0 = q.start_dir
        turning[i] = -tangent.signed_angle(mesh, np.array([f0]), b0[None], d0[None],
                                           np.array([p.end_face]), p.end_dir[None])[0]
    pts = np.vstack([p.points[:-1] for p in legs[:-1]] + [legs[-1].points])
    segf = np.concatenate([p.seg_faces for p in legs])
    last = legs[-1]
    return GeodesicPath(pts, segf, float(sum(p.length for p in legs)), legs[0].start_dir,
                        last.end_dir, last.end_face, float(max(p.error for p in legs)),
                        legs=legs, turning=turning)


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
    src, dst = surface_point(mesh, src, "src"), surface_point(mesh, dst, "dst")
    direction = _direction("direction", direction)
    try:
        return _transport_leg(mesh, src, direction, dst)
    except ContactEditError as e:
        first = e

    def chain(pts):
        f, b, d = src[0], np.asarray(src[1], float), np.asarray(direction, float)
        for w in pts[1:]:
            f, b, d = _transport_leg(mesh, (f, b), d, w, tol=0.5)   # a leg may end a hair off
        return f, b, d
    return by_legs(mesh, src, dst, chain, first)


LEG_COUNTS = (10, 7, 13, 17)


def by_legs(mesh, a, b, run, error):
    """``run(waypoints)`` for the first split of the edge-flip geodesic a -> b
    into LEG_COUNTS legs that it succeeds on (a leg can end in a saddle's
    shadow, where no straightest geodesic arrives: other waypoints avoid it);
    ``error`` is raised when none does."""
    for legs in LEG_COUNTS:
        try:
            return run(_waypoints(mesh, a, b, legs=legs))
        except ContactEditError:
            continue
    raise error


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
    return tuple(x[0] for x in tangent.rotate(mesh, ef, eb, path.end_dir[None], psi - path.total_turning))
