# SPDX-License-Identifier: GPL-3.0-or-later
"""The domains an SPE patch lives on (thesis 4.3, Fig. 4.7): what the SPE
model needs of a surface, behind one interface.

:class:`_MeshDomain` works on a :class:`SurfaceMesh` (a point is
(face, bary); logmaps by the Vector Heat Method, AffineLocal on a local
submesh; reference directions along exact geodesics, transport along the
shortest geodesic); :class:`_CloudDomain` on a :class:`PointCloud` (a point
is an index; potpourri3d's point-cloud heat solver on a local sub-cloud;
reference directions are chords projected into the tangent plane).
:func:`_domain` picks one for a surface.  Units: the surface's; angles in
radians.
"""
import numpy as np

from . import args, tangent
from .errors import ContactEditError
from .pointargs import surface_point
from .geodesics import trace, _vhm_guess
from .local import LocalSurface
from .mesh import SurfaceMesh
from .paths import shortest_path, transport
from .pointcloud import PointCloud


class _Domain:
    """What the SPE model needs of a surface (subclasses: mesh, cloud)."""

    def project(self, p, vec):
        """Tangent unit vector at p from a 3D vector."""
        n = self.normal(p)
        v = np.asarray(vec, float) - (np.asarray(vec, float) @ n) * n
        nv = np.linalg.norm(v)
        if nv < 1e-300:
            raise ContactEditError("The reference direction is perpendicular to the surface")
        return v / nv

    def centres(self, pts, P):
        """Candidate origins of a pack (indices into the points, best
        first): here the point nearest the 3D centroid."""
        return [_nearest_centroid(P)]

    def rotate(self, p, ref, angle):
        n = self.normal(p)
        c, s = np.cos(angle), np.sin(angle)
        return c * ref + s * np.cross(n, ref)


class _MeshDomain(_Domain):
    """SPE operations on a SurfaceMesh; a point is (face, bary)."""

    def __init__(self, mesh):
        self.s = mesh
        self.h = mesh.mean_edge_length

    def point(self, p):
        return surface_point(self.s, p)

    def check_radius(self, r):
        args.check_trace_lengths(self.s, r, "The SPE patch")

    def centres(self, pts, P, sweeps=6):
        """Candidate origins (indices into the points, best first): the
        patch's centre on the edge graph (the point of least eccentricity
        against ``sweeps`` farthest-point extremes, which keeps a patch round
        a hole's rim within the chart), then the point nearest the 3D
        centroid.  Raises if the patch has separate islands."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra
        from .embedding import _patch_region
        local = _patch_region(self.s, *pts)
        F = local.F
        e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
        w = np.linalg.norm(local.V[e[:, 0]] - local.V[e[:, 1]], axis=1)
        n = len(local.V)
        G = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(n, n)).tocsr()
        nv = local.local_vertex[self.s.nearest_vertices(*pts)]
        i0 = _nearest_centroid(P)
        src, lo, ecc = nv[i0], None, np.zeros(len(nv))
        for _ in range(sweeps):
            dv = dijkstra(G, directed=False, indices=int(src))[nv]
            ecc = np.maximum(ecc, dv)
            lo = dv if lo is None else np.minimum(lo, dv)
            src = nv[int(np.argmax(lo))]
        ic = int(np.argmin(ecc))
        return [ic] if nv[ic] == nv[i0] else [ic, i0]

    def xyz(self, p):
        return self.s.positions([p[0]], [p[1]])[0]

    def normal(self, p):
        return self.s.face_normals[p[0]]

    def direction_toward(self, p, q):
        """Initial direction of the geodesic p -> q (3D tangent at p)."""
        path = shortest_path(self.s, p, q)
        # the traceable direction may live in a neighbouring face: project it
        return self.project(p, path.start_dir[2])

    def _src(self, origin, ref):
        """(faces, bary, dirs) (1,) of the origin with a traceable reference."""
        sf = np.array([origin[0]])
        sb = np.asarray(origin[1], float).reshape(1, 3)
        return tangent.project_direction(self.s, sf, sb, np.asarray(ref, float)[None])

    def _local(self, v, radius):
        key = ("spe_local", int(v), round(radius / self.h))
        cache = self.s._cache
        if key not in cache:
            for k in [k for k in cache if isinstance(k, tuple) and k[0] == "spe_local"][:-3]:
                del cache[k]
            cache[key] = LocalSurface(self.s, [v], radius)
        return cache[key]

    def coords(self, origin, ref, radius):
        """(candidate surface points (faces, bary), their vertex ids, coords
        (n, 2), geodesic distance (n,), sound (n,) bool) of every vertex
        within ``radius``.  ``sound``: the vertex belongs to a face of the
        origin's unfolded chart (:func:`_unfolded`)."""
        mesh = self.s
        f_, b_, d_ = self._src(origin, ref)
        v = int(mesh.nearest_vertices(f_, b_)[0])
        local = self._local(v, radius + 3 * self.h)
        verts = local.vertices
        cf, cb = local.vertex_points()
        r, th = _vhm_guess(mesh, local, v, f_, b_, d_, cf, cb)
        dist = local.distance(v)[local.local_vertex[verts]]
        C = np.column_stack([r * np.cos(th), r * np.sin(th)])
        return (cf, cb), verts, C, dist, _unfolded(local.F, C, dist, int(local.local_vertex[v]), self.h)

    def reach(self, rmax):
        """Radius of the chart a patch reaching ``rmax`` is reconstructed on."""
        return 1.5 * rmax + 4 * self.h

    def log(self, origin, ref, points):
        """(r, theta) of surface points (faces, bary) from origin (VHM, the
        same map the reconstruction searches: the chart of radius
        ``reach(max r)``, found by iterating on max r, so that a packed patch
        is reconstructed on the very logmap it was packed with)."""
        faces, bary = points
        f_, b_, d_ = self._src(origin, ref)
        v = int(self.s.nearest_vertices(f_, b_)[0])
        far = float(np.linalg.norm(self.s.positions(faces, bary) - self.xyz(origin), axis=1).max(initial=0.0))
        radius, key = self.reach(far), None
        for _ in range(4):
            local = self._local(v, radius + 3 * self.h)
            if not local.contains_faces(faces).all():
                radius *= 1.5
                continue
            r, th = _vhm_guess(self.s, local, v, f_, b_, d_, faces, bary)
            key, radius = round((radius + 3 * self.h) / self.h), self.reach(float(r.max(initial=0.0)))
            if round((radius + 3 * self.h) / self.h) == key:
                return r, th
        if key is None:
            local = LocalSurface(self.s, np.concatenate([[v], self.s.nearest_vertices(faces, bary)]),
                                 4 * self.h)
        return _vhm_guess(self.s, local, v, f_, b_, d_, faces, bary)

    def transport(self, src, ref, dst):
        f, b, d = transport(self.s, src, ref, dst)
        return self.project(dst, d)

    def along(self, a, b, t):
        """Surface point at fraction t of the geodesic a -> b."""
        path = shortest_path(self.s, a, b)
        f, bary, _, _ = path.at(self.s, t * path.length)
        return (f, bary)

    def same(self, a, b):
        return np.linalg.norm(self.xyz(a) - self.xyz(b)) <= 1e-12 * self.h

    def to_json(self, p):
        return [int(p[0]), [float(x) for x in p[1]]]

    def from_json(self, j):
        return self.point((j[0], np.asarray(j[1], float)))

    def output(self, verts):
        return self.s.vertex_points(verts)


class _CloudDomain(_Domain):
    """SPE operations on a PointCloud; a point is an index."""

    def __init__(self, cloud):
        self.s = cloud
        self.h = cloud.spacing

    def point(self, p):
        if np.ndim(p) != 0:
            raise ContactEditError(f"A point-cloud point is one index, got {p!r}")
        return int(args.indices("point", p, self.s.n_points, "cloud points"))

    def check_radius(self, r):
        cap = args.MAX_TRACE_FACTOR * self.s.n_points * self.h
        if len(r) and float(np.max(r)) > cap:
            raise ContactEditError(f"The SPE patch reaches {float(np.max(r)) / self.h:.3g} spacings from its "
                                   f"origin, far beyond this cloud (check the scale)")

    def xyz(self, p):
        return self.s.P[p]

    def reach(self, rmax):
        """Radius of the sub-cloud a patch reaching ``rmax`` is reconstructed
        on: 1.5 rmax + 4 h rounded up to whole spacings (so that packing finds
        a radius whose logmap gives the same max r, :meth:`log`)."""
        return float(np.ceil(1.5 * rmax / self.h + 4.0)) * self.h

    def _frame(self, p, radius=None):
        idx, solver = self.s.local(p, radius or 12 * self.h)
        lp = int(np.searchsorted(idx, p))
        X, Y, N = solver.get_tangent_frames()
        return idx, solver, lp, X[lp], Y[lp], N[lp]

    def normal(self, p):
        return self._frame(p)[5]

    def direction_toward(self, p, q):
        # the chord projected into the tangent plane: on a cloud this is more
        # reliable than the heat logmap's angle at one far point (measured
        # 0.25 rad median angular error at r = 20 spacings on a sphere sample)
        return self.project(p, self.s.P[q] - self.s.P[p])

    def coords(self, origin, ref, radius):
        idx, solver, lp, X, Y, N = self._frame(origin, radius + 4 * self.h)
        L = solver.compute_log_map(lp)
        ref = self.project(origin, ref)
        a = np.arctan2(ref @ Y, ref @ X)
        c, s = np.cos(-a), np.sin(-a)
        C = np.column_stack([c * L[:, 0] - s * L[:, 1], s * L[:, 0] + c * L[:, 1]])
        dist = solver.compute_distance(lp)
        return idx, idx, C, dist, _consistent(C, dist, self.h)

    def log(self, origin, ref, points):
        """(r, theta) of cloud points from origin, on the very sub-cloud
        ``reconstruct()`` searches (radius ``reach(max r)``, found by
        iterating on max r, as on a mesh)."""
        (idx,) = points
        far = float(np.linalg.norm(self.s.P[idx] - self.s.P[origin], axis=1).max(initial=0.0))
        radius, got = 2 * far + 4 * self.h, None
        for _ in range(5):
            cand, _, C, _, _ = self.coords(origin, ref, radius)
            pos = np.searchsorted(cand, idx)
            if (pos >= len(cand)).any() or (cand[np.minimum(pos, len(cand) - 1)] != idx).any():
                radius *= 1.5
                continue
            c = C[pos]
            got = np.hypot(c[:, 0], c[:, 1]), np.arctan2(c[:, 1], c[:, 0])
            nxt = self.reach(float(got[0].max(initial=0.0)))
            if abs(nxt - radius) <= 1e-9 * self.h:
                break
            radius = nxt
        if got is None:
            raise ContactEditError("Internal: contact point outside the origin's neighbourhood")
        return got

    def transport(self, src, ref, dst):
        d = np.linalg.norm(self.s.P[dst] - self.s.P[src])
        idx, solver, lp, X, Y, N = self._frame(src, 2 * d + 8 * self.h)
        ld = np.searchsorted(idx, dst)
        if ld >= len(idx) or idx[ld] != dst:
            raise ContactEditError("The destination is too far from the origin")
        ref = self.project(src, ref)
        v = solver.transport_tangent_vector(lp, [ref @ X, ref @ Y])[ld]
        Xs, Ys, _ = solver.get_tangent_frames()[:3]
        return self.project(dst, v[0] * Xs[ld] + v[1] * Ys[ld])

    def along(self, a, b, t):
        raise ContactEditError("Interpolating a translation needs connectivity (a mesh): on a point "
                               "cloud, interpolate rotations only (same origin)")

    def same(self, a, b):
        return int(a) == int(b)

    def to_json(self, p):
        return int(p)

    def from_json(self, j):
        return self.point(int(j))

    def output(self, idx):
        return np.asarray(idx, np.int64)


def _nearest_centroid(P):
    return int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))


def _consistent(C, dist, h):
    """Chart points whose |log| agrees with the geodesic distance (within
    15 % + 3 h; the logmap breaks down where it does not)."""
    return np.abs(np.hypot(C[:, 0], C[:, 1]) - dist) <= 0.15 * dist + 3 * h


def _unfolded(F, C, dist, v0, h):
    """Vertices of the origin's unfolded chart (the candidates of the SPE
    search, Eq. 4.1, on a mesh).

    A face is sound where the chart keeps its orientation (its image
    triangle in logmap coordinates turns counter-clockwise, like the surface
    about its outward normal) and its corners are :func:`_consistent`.  The
    chart is the edge-connected set of sound faces around the origin vertex
    ``v0`` (local index); past a fold (the logmap wrapping around a rim or a
    hole, Fig. 4.8) vertices map onto coordinates already taken near the
    origin, so they are no candidates."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    ok_v = _consistent(C, dist, h)
    T = C[F]
    area = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    good = np.flatnonzero((area > 0) & ok_v[F].all(axis=1))
    seed = good[(F[good] == v0).any(axis=1)]
    if not len(seed):
        return ok_v
    # faces sharing an edge are connected
    e = np.sort(np.concatenate([F[good][:, [0, 1]], F[good][:, [1, 2]], F[good][:, [2, 0]]]), axis=1)
    fi = np.tile(np.arange(len(good)), 3)
    _, inv = np.unique(e[:, 0] * (len(C) + 1) + e[:, 1], return_inverse=True)
    order = np.argsort(inv, kind="stable")
    same = inv[order][1:] == inv[order][:-1]
    a, b = fi[order][:-1][same], fi[order][1:][same]
    n = len(good)
    _, lab = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(n, n)), directed=False)
    pos = np.searchsorted(good, seed)
    keep = good[np.isin(lab, np.unique(lab[pos]))]
    out = np.zeros(len(C), bool)
    out[F[keep].reshape(-1)] = True
    return out


def _domain(surface):
    if isinstance(surface, SurfaceMesh):
        return _MeshDomain(surface)
    if isinstance(surface, PointCloud):
        return _CloudDomain(surface)
    raise ContactEditError("SPE patches live on a SurfaceMesh or a PointCloud")


def _points(domain, pts):
    if isinstance(domain, _MeshDomain):
        if len(pts) != 2:
            raise ContactEditError("On a mesh, give contact points as (faces, bary)")
        return domain.s.check_points(*pts)
    if len(pts) != 1:
        raise ContactEditError("On a point cloud, give contact points as point indices")
    return (domain.s.check_points(pts[0]),)
