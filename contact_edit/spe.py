# SPDX-License-Identifier: GPL-3.0-or-later
"""The Single-Point-Embedded (SPE) contact model (thesis 4.3).

An SPE patch stores one origin surface point, one reference tangent
direction there, and the logmap coordinates (r, theta) of every contact
point, theta measured counter-clockwise (about the outward normal) from the
reference direction.  Reconstruction is a search (Eq. 4.1): the candidate
element (mesh vertex or cloud point) whose logmap coordinates are nearest,
found with a KD-tree over the candidates' coordinates.

Surfaces: a :class:`SurfaceMesh` (points = (faces, bary)) or a
:class:`PointCloud` (points = indices).  Logmaps are the Vector Heat Method
(AffineLocal on meshes, potpourri3d's point-cloud solver on clouds), on a
local region around the origin.  Units: the surface's; angles in radians.

Foldover (Fig. 4.8): points whose stored coordinates cross the logmap's
angular discontinuity on the source, whose reconstruction lies past the
target's reliable radius, or whose nearest candidate is far in logmap space
are flagged in ``foldover`` after ``reconstruct()`` (never silently moved).
"""
import numpy as np
from scipy.spatial import cKDTree

from . import tangent
from .errors import ContactEditError
from .geodesics import shortest_path, trace, transport, _vhm_guess
from .local import LocalSurface
from .mesh import SurfaceMesh
from .models import ContactModel, check_dict
from .pointcloud import PointCloud

SCHEMA_VERSION = 1
MODEL = "SPE"


# ---------------------------------------------------------------- domains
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
        f, b = self.s.check_points([p[0]], [p[1]])
        return (int(f[0]), b[0])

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
        (n, 2), geodesic distance (n,)) of every vertex within ``radius``."""
        mesh = self.s
        f_, b_, d_ = self._src(origin, ref)
        v = int(mesh.nearest_vertices(f_, b_)[0])
        local = self._local(v, radius + 3 * self.h)
        verts = local.vertices
        cf, cb = local.vertex_points()
        r, th = _vhm_guess(mesh, local, v, f_, b_, d_, cf, cb)
        dist = local.distance(v)[local.local_vertex[verts]]
        return (cf, cb), verts, np.column_stack([r * np.cos(th), r * np.sin(th)]), dist

    def log(self, origin, ref, points):
        """(r, theta) of surface points (faces, bary) from origin (VHM, the
        same map the reconstruction searches)."""
        faces, bary = points
        f_, b_, d_ = self._src(origin, ref)
        v = int(self.s.nearest_vertices(f_, b_)[0])
        far = float(np.linalg.norm(self.s.positions(faces, bary) - self.xyz(origin), axis=1).max(initial=0.0))
        local = self._local(v, 2.0 * far + 4 * self.h)
        if not local.contains_faces(faces).all():
            local = LocalSurface(self.s, np.concatenate([[v], self.s.nearest_vertices(faces, bary)]),
                                 4 * self.h)
        return _vhm_guess(self.s, local, v, f_, b_, d_, faces, bary)

    def transport(self, src, ref, dst):
        f, b, d = transport(self.s, src, ref, dst)
        return self.project(dst, d)

    def along(self, a, b, t):
        """Surface point at fraction t of the geodesic a -> b."""
        path = shortest_path(self.s, a, b)
        f0, b0, d0 = path.start_dir
        res = trace(self.s, [f0], b0[None], d0[None], [t * path.length])
        return (int(res.faces[0]), res.bary[0])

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
        return int(self.s.check_points([p])[0])

    def xyz(self, p):
        return self.s.P[p]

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
        return idx, idx, C, dist

    def log(self, origin, ref, points):
        (idx,) = points
        far = float(np.linalg.norm(self.s.P[idx] - self.s.P[origin], axis=1).max(initial=0.0))
        cand, _, C, _ = self.coords(origin, ref, 2 * far + 4 * self.h)
        pos = np.searchsorted(cand, idx)
        if (pos >= len(cand)).any() or (cand[np.minimum(pos, len(cand) - 1)] != idx).any():
            raise ContactEditError("Internal: contact point outside the origin's neighbourhood")
        c = C[pos]
        return np.hypot(c[:, 0], c[:, 1]), np.arctan2(c[:, 1], c[:, 0])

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


class SPEPatch(ContactModel):
    """A Single-Point-Embedded contact patch (origin, reference direction,
    logmap coordinates of every point)."""
    MODEL = MODEL

    def __init__(self, surface, origin, ref_dir, r, theta, name="Patch", crossing=None):
        self.surface = surface
        self._d = _domain(surface)
        self.origin = self._d.point(origin)
        self.ref_dir = self._d.project(self.origin, ref_dir)
        self.r = np.asarray(r, float).copy()
        self.theta = np.asarray(theta, float).copy()
        self.name = name
        self.crossing = np.zeros(len(self.r), bool) if crossing is None else np.asarray(crossing, bool)
        self.foldover = self.crossing.copy()
        self.pairing = None
        self.toward = None

    @property
    def count(self):
        return len(self.r)

    def copy(self):
        p = SPEPatch(self.surface, self.origin, self.ref_dir, self.r, self.theta, self.name, self.crossing)
        p.pairing = None if self.pairing is None else tuple(x.copy() for x in self.pairing)
        p.toward = self.toward
        return p

    # ------------------------------------------------------------ packing
    @classmethod
    def from_points(cls, surface, *points, origin=None, toward=None, name="Patch"):
        """Pack contact points: ``(faces, bary)`` on a mesh, ``(indices,)`` on
        a cloud.  ``origin``/``toward``: surface points (None: the contact
        point nearest the centroid, and the point farthest from it); the
        reference direction is the geodesic origin -> toward."""
        d = _domain(surface)
        pts = _points(d, points)
        n = len(pts[0])
        if n < 1:
            raise ContactEditError("A patch needs at least one contact point")
        P = d.s.positions(*pts)
        if origin is None:
            i = int(np.argmin(np.linalg.norm(P - P.mean(axis=0), axis=1)))
            origin = (pts[0][i], pts[1][i]) if len(pts) == 2 else int(pts[0][i])
        origin = d.point(origin)
        po = d.xyz(origin)
        if toward is None:
            j = int(np.argmax(np.linalg.norm(P - po, axis=1)))
            if np.linalg.norm(P[j] - po) <= 1e-9 * d.h:
                raise ContactEditError("The patch is a single point: give a direction point (toward)")
            toward = (pts[0][j], pts[1][j]) if len(pts) == 2 else int(pts[0][j])
        toward = d.point(toward)
        if d.same(origin, toward):
            raise ContactEditError("The origin and the direction point coincide")
        ref = d.direction_toward(origin, toward)
        r, th = d.log(origin, ref, pts)
        patch = cls(surface, origin, ref, r, th, name, crossing=_crossings(P, r, th, d.h))
        patch.toward = toward
        return patch

    # ------------------------------------------------------------ reconstruction
    def reconstruct(self, report=None):
        """Contact points by nearest logmap coordinates (Eq. 4.1, KD-tree):
        (faces, bary) one-hot at vertices on a mesh, indices on a cloud.
        ``foldover`` flags unreliable points (module doc); ``report`` (a dict)
        receives the match distances and the reliable radius."""
        d = self._d
        rmax = float(self.r.max(initial=0.0))
        cand, ids, C, dist = d.coords(self.origin, self.ref_dir, 1.5 * rmax + 4 * d.h)
        q = np.column_stack([self.r * np.cos(self.theta), self.r * np.sin(self.theta)])
        gap, j = cKDTree(C).query(q)
        # reliable radius: where |log| stops agreeing with the geodesic distance
        rl = np.hypot(C[:, 0], C[:, 1])
        bad = np.abs(rl - dist) > 0.15 * dist + 3 * d.h
        reliable = float(dist[bad].min()) if bad.any() else float(dist.max(initial=0.0))
        self.foldover = self.crossing | (self.r > reliable) | (gap > 3 * d.h) | bad[j]
        if report is not None:
            report.update(match_distance=gap, reliable_radius=reliable)
        return d.output(ids[j])

    # ------------------------------------------------------------ operations
    def translate(self, point):
        """Move the origin to ``point`` (a surface point), parallel-transporting
        the reference direction along the geodesic (4.3.4)."""
        d = self._d
        dst = d.point(point)
        if d.same(dst, self.origin):
            return self
        self.ref_dir = d.transport(self.origin, self.ref_dir, dst)
        self.origin = dst
        return self

    def rotate(self, angle):
        """Rotate the patch about its origin by ``angle`` radians (CCW)."""
        self.ref_dir = self._d.rotate(self.origin, self.ref_dir, float(angle))
        return self

    def transfer(self, target, start, toward, mirror=True, radial_scale=1.0):
        """The same stored coordinates on ``target`` (mesh or cloud): the
        origin goes to ``start``, the reference direction points along the
        geodesic toward ``toward``; ``mirror`` negates every theta (hand <->
        object); ``radial_scale`` scales every r.  ``pairing`` = identity."""
        if not (np.isfinite(radial_scale) and radial_scale > 0):
            raise ContactEditError(f"radial_scale must be a positive number, got {radial_scale}")
        d = _domain(target)
        s, t = d.point(start), d.point(toward)
        if d.same(s, t):
            raise ContactEditError("Transfer needs two different clicks: start point and direction")
        ref = d.direction_toward(s, t)
        out = SPEPatch(target, s, ref, self.r * float(radial_scale),
                       -self.theta if mirror else self.theta, self.name, self.crossing)
        out.toward = t
        idx = np.arange(self.count)
        out.pairing = (idx, idx.copy())
        return out

    @staticmethod
    def interpolate(a, b, t):
        """'Linear' interpolation of two states of one patch (same surface,
        same stored points): the origin along the geodesic a -> b (meshes
        only), the reference direction transported and rotated by t x the
        difference.  Exact at t = 0 and 1."""
        if a.surface is not b.surface and a.surface.fingerprint != b.surface.fingerprint:
            raise ContactEditError("Interpolation needs two states of a patch on the same surface")
        if a.count != b.count or not (np.allclose(a.r, b.r) and np.allclose(a.theta, b.theta)):
            raise ContactEditError("Interpolation needs two states of the same patch (equal stored points)")
        d = a._d
        t = float(t)
        if d.same(a.origin, b.origin):
            q, ref_a_at_b, ref_a_at_q = a.origin, a.ref_dir, a.ref_dir
        else:
            q = b.origin if t == 1.0 else (a.origin if t == 0.0 else d.along(a.origin, b.origin, t))
            ref_a_at_b = d.transport(a.origin, a.ref_dir, b.origin)
            ref_a_at_q = a.ref_dir if t == 0.0 else (ref_a_at_b if t == 1.0 else
                                                       d.transport(a.origin, a.ref_dir, q))
        n = d.normal(b.origin)
        delta = np.arctan2(np.cross(ref_a_at_b, b.ref_dir) @ n, ref_a_at_b @ b.ref_dir)
        out = a.copy()
        out.origin = q
        out.ref_dir = d.rotate(q, d.project(q, ref_a_at_q), t * delta)
        return out

    # ------------------------------------------------------------ persistence
    def to_dict(self):
        d = self._d
        out = {"schema": SCHEMA_VERSION, "model": MODEL, "name": self.name,
               "surface": self.surface.fingerprint, "origin": d.to_json(self.origin),
               "ref_dir": [float(x) for x in self.ref_dir],
               "r": self.r.tolist(), "theta": self.theta.tolist(),
               "crossing": np.flatnonzero(self.crossing).tolist()}
        if self.pairing is not None:
            out["pairing"] = [self.pairing[0].tolist(), self.pairing[1].tolist()]
        return out

    @classmethod
    def from_dict(cls, dd, surface):
        check_dict(dd, MODEL, SCHEMA_VERSION, surface, key="surface")
        d = _domain(surface)
        crossing = np.zeros(len(dd["r"]), bool)
        crossing[np.asarray(dd.get("crossing", []), np.int64)] = True
        p = cls(surface, d.from_json(dd["origin"]), dd["ref_dir"], dd["r"], dd["theta"],
                dd.get("name", "Patch"), crossing)
        if "pairing" in dd:
            p.pairing = tuple(np.asarray(x, np.int64) for x in dd["pairing"])
        return p

    def __repr__(self):
        return f"SPEPatch({self.name!r}, {self.count} points, origin {self.origin})"


def _crossings(P, r, th, h, k=8):
    """Points cut off from the origin by the logmap's angular discontinuity.

    Neighbouring contact points (3D k-NN) whose logmap coordinates jump far
    more than their distance straddle the discontinuity (the cut locus);
    removing those links splits the patch, and every point not connected to
    the point nearest the origin lies across it: the thesis' foldover."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    n = len(P)
    if n < 2:
        return np.zeros(n, bool)
    k = min(k, n - 1)
    dist, nb = cKDTree(P).query(P, k=k + 1)
    C = np.column_stack([r * np.cos(th), r * np.sin(th)])
    jump = np.linalg.norm(C[nb[:, 1:]] - C[:, None, :], axis=2)
    ok = jump <= 3.0 * dist[:, 1:] + 3.0 * h
    rows = np.repeat(np.arange(n), k)[ok.ravel()]
    cols = nb[:, 1:].ravel()[ok.ravel()]
    _, lab = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)),
                                  directed=False)
    return lab != lab[int(np.argmin(r))]


class SPEGroup:
    """Hierarchical composition of SPE patches (4.3.4): each child's origin
    becomes a pseudo contact point of the parent, its reference direction an
    angle relative to the parent's, transported to the child origin."""

    def __init__(self, parent, children):
        self.parent = parent
        self.children = list(children)
        d = parent._d
        for c in self.children:
            if c.surface is not parent.surface:
                raise ContactEditError("Grouped SPE patches must be on the same surface")
        pts = [c.origin for c in self.children]
        if isinstance(d, _MeshDomain):
            pf = np.array([p[0] for p in pts], np.int64).reshape(-1)
            pb = np.array([p[1] for p in pts], float).reshape(-1, 3)
            self._r, self._th = d.log(parent.origin, parent.ref_dir, (pf, pb)) if pts else ([], [])
        else:
            self._r, self._th = d.log(parent.origin, parent.ref_dir, (np.array(pts, np.int64),)) \
                if pts else ([], [])
        self._offset = []
        for c in self.children:
            ref_here = d.transport(parent.origin, parent.ref_dir, c.origin) \
                if not d.same(parent.origin, c.origin) else parent.ref_dir
            n = d.normal(c.origin)
            self._offset.append(np.arctan2(np.cross(ref_here, c.ref_dir) @ n, ref_here @ c.ref_dir))

    def translate(self, point):
        self.parent.translate(point)
        return self

    def rotate(self, angle):
        self.parent.rotate(angle)
        return self

    def _place_children(self):
        d = self.parent._d
        if not self.children:
            return []
        pseudo = SPEPatch(self.parent.surface, self.parent.origin, self.parent.ref_dir,
                          self._r, self._th)
        out = pseudo.reconstruct()
        out = out if isinstance(out, tuple) else (out,)
        placed = []
        for i, c in enumerate(self.children):
            o = (int(out[0][i]), out[1][i]) if len(out) == 2 else int(out[0][i])
            ref = d.transport(self.parent.origin, self.parent.ref_dir, o) \
                if not d.same(self.parent.origin, o) else self.parent.ref_dir
            cc = c.copy()
            cc.origin, cc.ref_dir = o, d.rotate(o, ref, self._offset[i])
            placed.append(cc)
        return placed

    def reconstruct(self):
        """[parent points, child 1 points, ...] at the group's current state."""
        return [self.parent.reconstruct()] + [c.reconstruct() for c in self._place_children()]

    def ungroup(self):
        """The member patches, moved with the group."""
        return [self.parent.copy()] + self._place_children()
