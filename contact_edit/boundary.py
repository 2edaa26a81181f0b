# SPDX-License-Identifier: GPL-3.0-or-later
"""The Boundary contact model (thesis 4.2).

A Boundary patch is an ordered loop of boundary surface points plus one
interior "root".  Packing clamps contact points to vertices, fills holes (a
flood fill from outside), extracts the oriented boundary loop of the region
(the boundary half-edges of the region's faces, with a branched search
where the loop touches itself), optionally keeps every k-th point and picks
the interior vertex farthest from the boundary as the root (:mod:`.loops`).
Reconstruction densifies the loop with shortest vertex paths (Dijkstra) and
flood-fills from the root, so it never has interior holes.

Operations (4.2.4): translation (the root's displacement transported to every
boundary point by the Vector Heat Method, then traced), non-isometric
deformation (any edit of the boundary: ``deform``, ``scale``), "linear"
interpolation S -> T (both loops resampled by arc length to equal counts,
index correspondence), and making/breaking contacts over time
(:class:`BoundaryTrack`, a time-indexed indicator with growth from the root).
Meshes only (needs connectivity).  Units: the mesh's; surface points
(faces, bary).
"""
import numpy as np
from scipy.sparse.csgraph import breadth_first_order, dijkstra

from . import tangent
from .errors import ContactEditError
from .geodesics import log_map, shoot, trace
from .local import LocalSurface
from .loops import _default_root, _graph_without, boundary_loop, fill_holes
from .models import ContactModel, check_dict
from .polyline import resample

SCHEMA_VERSION = 1
MODEL = "Boundary"


class BoundaryPatch(ContactModel):
    """An ordered boundary loop (surface points) and an interior root."""
    MODEL = MODEL

    def __init__(self, mesh, faces, bary, root, name="Patch", step=1):
        self.mesh = mesh
        self.faces, self.bary = mesh.check_points(faces, bary)
        if len(self.faces) < 3:
            raise ContactEditError("A boundary needs at least three points")
        rf, rb = mesh.check_points([root[0]], [root[1]])
        self.root = (int(rf[0]), rb[0])
        self.name = name
        self.step = int(step)
        self.pairing = None

    @property
    def surface(self):
        return self.mesh

    @property
    def count(self):
        return len(self.faces)

    def copy(self):
        return BoundaryPatch(self.mesh, self.faces.copy(), self.bary.copy(), self.root, self.name, self.step)

    # ------------------------------------------------------------ packing
    @classmethod
    def from_points(cls, mesh, faces, bary, step=1, root=None, name="Patch"):
        """Pack surface points: clamp to vertices, fill holes, extract the
        boundary loop, keep every ``step``-th point, pick the root (or use
        the given surface point)."""
        faces, bary = mesh.check_points(faces, bary)
        inside = np.zeros(mesh.n_vertices, bool)
        inside[mesh.nearest_vertices(faces, bary)] = True
        return cls._from_mask(mesh, inside, step, root, name)

    @classmethod
    def fit(cls, mesh, vertex_mask, step=1, root=None, name="Patch"):
        """A captured or painted contact map (a boolean vertex mask, e.g.
        thresholded vertex colours) as a Boundary patch."""
        mask = np.asarray(vertex_mask).reshape(-1)
        if mask.shape != (mesh.n_vertices,):
            raise ContactEditError(f"The vertex mask needs one value per vertex ({mesh.n_vertices})")
        return cls._from_mask(mesh, mask.astype(bool), step, root, name)

    @classmethod
    def _from_mask(cls, mesh, inside, step, root, name):
        if not inside.any():
            raise ContactEditError("The contact area is empty")
        if step < 1:
            raise ContactEditError("The boundary step must be 1 or more")
        filled = fill_holes(mesh, inside)
        loop = boundary_loop(mesh, filled)
        if len(loop) < 3:
            raise ContactEditError("The contact area is too small for a boundary")
        keep = loop[::int(step)]
        if len(keep) < 3:
            keep = loop[:: max(1, len(loop) // 3)]
        bf, bb = mesh.vertex_points(keep)
        if root is None:
            root = _default_root(mesh, filled, loop)
        return cls(mesh, bf, bb, root, name, step)

    # ------------------------------------------------------------ reconstruction
    def boundary_vertices(self):
        """The dense, watertight boundary: shortest vertex paths (Dijkstra)
        between consecutive stored points."""
        mesh = self.mesh
        b = mesh.nearest_vertices(self.faces, self.bary)
        b = b[np.r_[True, b[1:] != b[:-1]]]
        if len(b) > 1 and b[0] == b[-1]:
            b = b[:-1]
        # one local subgraph around the stored points: each Dijkstra stays small
        gaps = np.linalg.norm(mesh.V[b] - mesh.V[np.roll(b, -1)], axis=1)
        lim = 3.0 * float(gaps.max(initial=0.0)) + 10.0 * mesh.mean_edge_length
        near = np.isfinite(dijkstra(mesh.edge_graph, directed=False, indices=b, min_only=True, limit=lim))
        sub = np.flatnonzero(near)
        pos = np.full(mesh.n_vertices, -1, np.int64)
        pos[sub] = np.arange(len(sub))
        g = mesh.edge_graph[sub][:, sub]
        dense = []
        for u, v in zip(b, np.roll(b, -1)):
            if u == v:
                continue
            _, pred = dijkstra(g, directed=False, indices=int(pos[u]), return_predecessors=True,
                               limit=_limit(mesh, u, v))
            path = [int(pos[v])]
            while path[-1] != pos[u]:
                p = pred[path[-1]]
                if p < 0:
                    raise ContactEditError("Two boundary points are not connected over the surface")
                path.append(int(p))
            dense.extend(sub[np.array(path[::-1][:-1], np.int64)].tolist())
        return np.array(dense, np.int64)

    def region_vertices(self):
        """Vertices of the reconstructed area: flood fill from the root,
        stopped by the dense boundary (which belongs to the area)."""
        mesh = self.mesh
        barrier = np.zeros(mesh.n_vertices, bool)
        barrier[self.boundary_vertices()] = True
        rv = int(mesh.nearest_vertices([self.root[0]], self.root[1][None])[0])
        if barrier[rv]:
            raise ContactEditError("The root lies on the boundary: choose an interior root")
        g = _graph_without(mesh, barrier)
        order = breadth_first_order(g, rv, directed=False, return_predecessors=False)
        region = np.zeros(mesh.n_vertices, bool)
        region[order] = True
        if region.sum() > 0.5 * mesh.n_vertices:
            raise ContactEditError("The boundary does not enclose the root: the area leaks over the "
                                   "whole mesh (the loop is broken or the root is outside)")
        # boundary vertices adjacent to the filled interior, plus all of them
        region |= barrier
        return np.flatnonzero(region)

    def reconstruct(self):
        """(faces, bary) of the area's vertices (one-hot barycentric)."""
        return self.mesh.vertex_points(self.region_vertices())

    # ------------------------------------------------------------ operations
    def _radial(self, faces, bary):
        """(r, theta) of points from the root, theta against the root face's X axis."""
        X = self.mesh.face_frames[0][self.root[0]]
        return log_map(self.mesh, self.root[0], self.root[1], X, faces, bary, refine=True)

    def _exp_root(self, r, theta):
        X = self.mesh.face_frames[0][self.root[0]]
        k = len(r)
        f, b, d = tangent.rotate(self.mesh, np.full(k, self.root[0]), np.repeat(self.root[1][None], k, 0),
                                 np.repeat(X[None], k, 0), np.asarray(theta, float))
        res = trace(self.mesh, f, b, d, np.asarray(r, float))
        zero = np.asarray(r) <= 0
        res.faces[zero], res.bary[zero] = self.root[0], self.root[1]
        return res.faces, res.bary

    def translate(self, face, bary):
        """Move the root to (face, bary): the displacement (a tangent vector at
        the root) is parallel-transported to every boundary point (Vector
        Heat Method) and traced from there (4.2.4 translation)."""
        mesh = self.mesh
        tf, tb = mesh.check_points([face], [bary])
        r, th = self._radial(tf, tb)
        if r[0] <= 1e-12 * mesh.mean_edge_length:
            return self
        X = mesh.face_frames[0][self.root[0]]
        _, _, disp = tangent.rotate(mesh, [self.root[0]], self.root[1][None], X[None], th)
        rv = int(mesh.nearest_vertices([self.root[0]], self.root[1][None])[0])
        bv = mesh.nearest_vertices(self.faces, self.bary)
        P = mesh.positions(self.faces, self.bary)
        reach = float(np.linalg.norm(P - mesh.positions([self.root[0]], self.root[1][None]), axis=1).max())
        local = LocalSurface(mesh, np.concatenate([[rv], bv]), reach + 4 * mesh.mean_edge_length)
        Xl, Yl, Nl = local.frames
        lr = local.local_vertex[rv]
        v2 = [disp[0] @ Xl[lr], disp[0] @ Yl[lr]]
        field = local.vhm.transport_tangent_vector(int(lr), v2)
        lb = local.local_vertex[bv]
        vec = field[lb, :1] * Xl[lb] + field[lb, 1:2] * Yl[lb]
        f, b, d = tangent.project_direction(mesh, self.faces, self.bary, vec)
        res = trace(mesh, f, b, d, np.full(len(f), r[0]))
        self.faces, self.bary = res.faces, res.bary
        self.root = (int(tf[0]), tb[0])
        return self

    def deform(self, faces, bary):
        """Non-isometric deformation: replace the boundary by any loop of
        surface points (same orientation; the count may change)."""
        f, b = self.mesh.check_points(faces, bary)
        if len(f) < 3:
            raise ContactEditError("A boundary needs at least three points")
        self.faces, self.bary = f, b
        return self

    def move_point(self, i, face, bary):
        """Non-isometric deformation of one boundary point."""
        f, b = self.mesh.check_points([face], [bary])
        if not 0 <= int(i) < self.count:
            raise ContactEditError(f"Boundary point {i} does not exist (0..{self.count - 1})")
        self.faces[int(i)], self.bary[int(i)] = f[0], b[0]
        return self

    def scale(self, s):
        """Grow (s > 1) or shrink (s < 1) the area about its root: every
        boundary point moves along its geodesic from the root (non-isometric)."""
        if not (np.isfinite(s) and s > 0):
            raise ContactEditError("The scale must be a positive number")
        r, th = self._radial(self.faces, self.bary)
        self.faces, self.bary = self._exp_root(r * float(s), th)
        return self

    @staticmethod
    def interpolate(a, b, t, count=None, align=True):
        """'Linear' interpolation S = a -> T = b (4.2.4): both loops resampled
        by arc length to ``count`` points (default the larger count), each
        point and the root moved a fraction t along its geodesic S_i -> T_i.
        The correspondence is index to index from the first points; with
        ``align`` (default) T's loop is first cyclically shifted to the best
        match (least squares about the centroids), for captures whose loops
        start anywhere."""
        if a.mesh is not b.mesh and a.mesh.fingerprint != b.mesh.fingerprint:
            raise ContactEditError("Interpolation needs two boundary states on the same mesh")
        mesh = a.mesh
        n = int(count or max(a.count, b.count))
        sa, sb_ = _resample(a, n), _resample(b, n)
        if align:
            A, B = mesh.positions(*sa), mesh.positions(*sb_)
            A, B = A - A.mean(axis=0), B - B.mean(axis=0)
            cost = [np.sum((A - np.roll(B, -k, axis=0)) ** 2) for k in range(n)]
            k = int(np.argmin(cost))
            sb_ = (np.roll(sb_[0], -k), np.roll(sb_[1], -k, axis=0))
        t = float(t)
        if t <= 0.0:
            return BoundaryPatch(mesh, *sa, a.root, a.name)
        if t >= 1.0:
            return BoundaryPatch(mesh, *sb_, b.root, b.name)
        F = np.concatenate([sa[0], [a.root[0]]])
        B = np.vstack([sa[1], a.root[1][None]])
        TF = np.concatenate([sb_[0], [b.root[0]]])
        TB = np.vstack([sb_[1], b.root[1][None]])
        P, Q = mesh.positions(F, B), mesh.positions(TF, TB)
        still = np.linalg.norm(Q - P, axis=1) <= 1e-12 * mesh.mean_edge_length
        chord = np.where(still[:, None], mesh.face_frames[0][F], Q - P)
        f0, b0, d0 = tangent.project_direction(mesh, F, B, chord)
        r, th, _ = shoot(mesh, f0, b0, d0, TF, TB)
        r[still] = 0.0
        f1, b1, d1 = tangent.rotate(mesh, f0, b0, d0, th)
        res = trace(mesh, f1, b1, d1, t * r)
        res.faces[still], res.bary[still] = F[still], B[still]
        return BoundaryPatch(mesh, res.faces[:-1], res.bary[:-1], (res.faces[-1], res.bary[-1]), a.name)

    def grown(self, u):
        """The area made at fraction u in [0, 1]: boundary points a fraction u
        of the way from the root (u = 0: a point at the root) — contact
        making/breaking (4.2.4)."""
        u = float(np.clip(u, 0.0, 1.0))
        out = self.copy()
        if u >= 1.0:
            return out
        r, th = self._radial(self.faces, self.bary)
        out.faces, out.bary = self._exp_root(u * r, th)
        return out

    # ------------------------------------------------------------ persistence
    def to_dict(self):
        return {"schema": SCHEMA_VERSION, "model": MODEL, "name": self.name,
                "mesh": self.mesh.fingerprint, "faces": self.faces.tolist(),
                "bary": self.bary.tolist(), "root": [self.root[0], self.root[1].tolist()],
                "step": self.step}

    @classmethod
    def from_dict(cls, d, mesh):
        check_dict(d, MODEL, SCHEMA_VERSION, mesh)
        return cls(mesh, d["faces"], d["bary"], (d["root"][0], np.asarray(d["root"][1], float)),
                   d.get("name", "Patch"), d.get("step", 1))

    def __repr__(self):
        return f"BoundaryPatch({self.name!r}, {self.count} boundary points)"


def _limit(mesh, u, v):
    d = np.linalg.norm(mesh.V[u] - mesh.V[v])
    return 6.0 * d + 10.0 * mesh.mean_edge_length


def _resample(p, n):
    """n surface points evenly spaced by arc length along the closed loop
    of ``p``'s boundary points, starting at its first point."""
    mesh = p.mesh
    return mesh.closest_points(resample(mesh.positions(p.faces, p.bary), n, closed=True))


class BoundaryTrack:
    """Contact making and breaking over time (4.2.4): keyframes
    [(time, BoundaryPatch)], a time-indexed indicator (on from ``make`` to
    ``break_``), growth from the root before the first key and shrinking
    toward the root after the last one."""

    def __init__(self, keys, make=None, break_=None):
        if not keys:
            raise ContactEditError("A contact track needs at least one keyframe")
        self.keys = sorted(((float(t), p) for t, p in keys), key=lambda kv: kv[0])
        self.make = self.keys[0][0] if make is None else float(make)
        self.break_ = self.keys[-1][0] if break_ is None else float(break_)
        if not self.make <= self.keys[0][0] <= self.keys[-1][0] <= self.break_:
            raise ContactEditError("make <= first key <= last key <= break is required")

    def active(self, t):
        """The indicator: is the contact present at time t?"""
        return self.make <= float(t) <= self.break_ and not (
            float(t) == self.break_ and self.break_ > self.keys[-1][0])

    def at(self, t):
        """The area at time t (None when the indicator is off)."""
        t = float(t)
        if not self.active(t):
            return None
        (t0, p0), (t1, p1) = self.keys[0], self.keys[-1]
        if t < t0:
            return p0.grown((t - self.make) / (t0 - self.make))
        if t > t1:
            return p1.grown((self.break_ - t) / (self.break_ - t1))
        for (ta, pa), (tb, pb) in zip(self.keys[:-1], self.keys[1:]):
            if ta <= t <= tb:
                return BoundaryPatch.interpolate(pa, pb, 0.0 if tb == ta else (t - ta) / (tb - ta))
        return p1.copy()
