# SPDX-License-Identifier: GPL-3.0-or-later
"""The Boundary contact model (thesis 4.2), for areas of any topology.

A Boundary patch is a set of closed, oriented loops of boundary surface
points (one for a disk; two for a ring around a finger or a band around a
handle; one more per hole of the area or per mesh hole inside it) plus one
interior "root".  The points of all loops are concatenated in ``faces`` /
``bary``; ``offsets`` (CSR, n_loops + 1) delimits the loops and
``loop_kinds`` names each ("outer", "inner", "mesh"; :mod:`.loops`).  Every
loop has the area on its left seen from outside the surface.

Packing clamps contact points to vertices, fills the painting's gaps but
keeps its real holes and drops specks (the hole rule, ``noise``: :mod:`.loops`), extracts
every oriented boundary loop, optionally keeps every k-th point of each and
picks the area vertex farthest from the loops as the root.  Reconstruction
densifies each loop with shortest vertex paths (Dijkstra) and fills by the
loops' orientation (winding numbers, :mod:`.regions`): never past a loop.

Operations (4.2.4): translation (the root's displacement transported to every
boundary point of every loop by the Vector Heat Method, then traced),
non-isometric deformation (``deform``, ``move_point``, ``scale``), "linear"
interpolation S -> T (loops matched one to one, each pair resampled by arc
length to equal counts), and making/breaking contacts over time
(:class:`BoundaryTrack`).  Meshes only (needs connectivity).  Units: the
mesh's; surface points (faces, bary).
"""
import numpy as np
from scipy.sparse.csgraph import dijkstra

from . import args, tangent
from .errors import ContactEditError
from .geodesics import log_map, shoot, trace
from .loops import KINDS, NOISE, _default_root, boundary_loops, clean_area
from .mesh import SurfaceMesh
from .loop_ops import loop_length, loop_polylines, match_loops, parse_dict, transport_field
from .models import ContactModel
from .polyline import resample
from .regions import area_faces, dense_loops, split

SCHEMA_VERSION = 2        # 2: several loops ("offsets", "kinds"); 1 (one loop) is still read
MODEL = "Boundary"


def _offsets(offsets, n):
    if offsets is None:
        return np.array([0, n], np.int64)
    o = args.indices("offsets", offsets, n + 1, "boundary points").reshape(-1)
    if len(o) < 2 or o[0] != 0 or o[-1] != n:
        raise ContactEditError(f"offsets must start at 0 and end at the point count {n}, got {o.tolist()}")
    if (np.diff(o) < 3).any():
        raise ContactEditError("Every boundary loop needs at least three points")
    return o


class BoundaryPatch(ContactModel):
    """Oriented boundary loops (surface points) and an interior root."""
    MODEL = MODEL

    def __init__(self, mesh, faces, bary, root, name="Patch", step=1, offsets=None, kinds=None):
        if not isinstance(mesh, SurfaceMesh):
            raise ContactEditError(f"mesh must be a SurfaceMesh, got {type(mesh).__name__}")
        self.mesh = mesh
        self.faces, self.bary = mesh.check_points(faces, bary)
        if len(self.faces) < 3:
            raise ContactEditError("A boundary needs at least three points")
        self.offsets = _offsets(offsets, len(self.faces))
        n = len(self.offsets) - 1
        kinds = ["outer"] + ["inner"] * (n - 1) if kinds is None else list(kinds)
        if len(kinds) != n or any(k not in KINDS for k in kinds):
            raise ContactEditError(f"kinds must be {n} of {', '.join(KINDS)}, got {kinds!r}")
        self.loop_kinds = kinds
        try:
            rf, rb = mesh.check_points([root[0]], [root[1]])
        except (TypeError, IndexError, KeyError) as exc:
            raise ContactEditError(f"root must be (face, bary), got {root!r}") from exc
        self.root = (int(rf[0]), rb[0])
        self.name = name if isinstance(name, str) else str(name)
        self.step = args.number("step", step, lo=1, integer=True)
        self.pairing = None

    @property
    def surface(self):
        return self.mesh

    @property
    def count(self):
        """Boundary points over all loops."""
        return len(self.faces)

    @property
    def n_loops(self):
        return len(self.offsets) - 1

    @property
    def loops(self):
        """[(faces, bary)] of each loop."""
        return list(zip(split(self.offsets, self.faces), split(self.offsets, self.bary)))

    def copy(self):
        return BoundaryPatch(self.mesh, self.faces.copy(), self.bary.copy(), self.root, self.name,
                             self.step, self.offsets.copy(), list(self.loop_kinds))

    # ------------------------------------------------------------ packing
    @classmethod
    def from_points(cls, mesh, faces, bary, step=1, root=None, name="Patch", noise=NOISE):
        """Pack surface points: clamp to vertices, fill gaps and drop islands
        (holes and islands of area at most ``noise`` × the painted area, and
        one-vertex gaps; larger holes stay holes: :mod:`.loops`), extract
        every boundary loop, keep every ``step``-th point of each, pick the
        root (or use the given surface point)."""
        faces, bary = mesh.check_points(faces, bary)
        inside = np.zeros(mesh.n_vertices, bool)
        inside[mesh.nearest_vertices(faces, bary)] = True
        return cls._from_mask(mesh, inside, step, root, name, noise)

    @classmethod
    def fit(cls, mesh, vertex_mask, step=1, root=None, name="Patch", noise=NOISE):
        """A captured or painted contact map (a boolean vertex mask, e.g.
        thresholded vertex colours) as a Boundary patch."""
        mask = np.asarray(vertex_mask).reshape(-1)
        if mask.shape != (mesh.n_vertices,):
            raise ContactEditError(f"The vertex mask needs one value per vertex ({mesh.n_vertices})")
        return cls._from_mask(mesh, mask.astype(bool), step, root, name, noise)

    @classmethod
    def _from_mask(cls, mesh, inside, step, root, name, noise):
        step = args.number("step", step, lo=1, integer=True)
        if not (isinstance(noise, (int, float, np.floating)) and noise == np.inf):
            noise = args.number("noise", noise, lo=0.0)
        if not inside.any():
            raise ContactEditError("The contact area is empty")
        filled = clean_area(mesh, inside, noise)
        verts, offs, kinds = boundary_loops(mesh, filled)
        keep, offsets = [], [0]
        for loop in split(offs, verts):
            k = loop[::step] if len(loop[::step]) >= 3 else loop[:: max(1, len(loop) // 3)]
            keep.append(k)
            offsets.append(offsets[-1] + len(k))
        bf, bb = mesh.vertex_points(np.concatenate(keep))
        if root is None:
            root = _default_root(mesh, filled, verts)
        return cls(mesh, bf, bb, root, name, step, offsets, kinds)

    # ------------------------------------------------------------ reconstruction
    def moving(self):
        """Boolean (count,): points of the area's own loops ("outer",
        "inner"); False on "mesh" loops, the rims of the mesh's own holes
        inside the area at packing, which belong to the surface: operations
        leave them in place and reconstruction needs no loop there."""
        kind = np.repeat(np.array(self.loop_kinds), np.diff(self.offsets))
        return kind != "mesh"

    def _shape(self):
        """(faces, bary, offsets) of the area's own loops."""
        keep = [i for i, k in enumerate(self.loop_kinds) if k != "mesh"]
        idx = [np.arange(self.offsets[i], self.offsets[i + 1]) for i in keep]
        idx = np.concatenate(idx) if idx else np.zeros(0, np.int64)
        offs = np.r_[0, np.cumsum([self.offsets[i + 1] - self.offsets[i] for i in keep])].astype(np.int64)
        return self.faces[idx], self.bary[idx], offs

    def dense_loops(self):
        """The dense, watertight loops of the area's own loops (not the
        "mesh" ones): shortest vertex paths (Dijkstra) between consecutive
        stored points of each loop (list of int64)."""
        return dense_loops(self.mesh, *self._shape())

    def boundary_vertices(self):
        """Every dense loop's vertices, concatenated."""
        d = self.dense_loops()
        return np.concatenate(d) if d else np.zeros(0, np.int64)

    def region_faces(self):
        """Boolean (m,) faces of the area: winding number >= 1 of the dense
        loops (the root's piece is inside on a closed mesh)."""
        return area_faces(self.mesh, self.dense_loops(), self.root[0])

    def region_vertices(self):
        """Vertices of the reconstructed area: its faces' vertices and every
        dense loop vertex."""
        mesh = self.mesh
        cycles = self.dense_loops()
        faces = area_faces(mesh, cycles, self.root[0])
        if not faces.any():
            raise ContactEditError("The boundary loops enclose no area (each loop must have the area "
                                   "on its left, seen from outside the surface)")
        region = np.zeros(mesh.n_vertices, bool)
        region[mesh.F[faces].reshape(-1)] = True
        if cycles:
            region[np.concatenate(cycles)] = True
        return np.flatnonzero(region)

    def reconstruct(self):
        """(faces, bary) of the area's vertices (one-hot barycentric)."""
        return self.mesh.vertex_points(self.region_vertices())

    # ------------------------------------------------------------ operations
    def _radial(self, faces, bary):
        """(r, theta) of points from the root, theta against the root face's X axis."""
        mesh = self.mesh
        X = mesh.face_frames[0][self.root[0]]
        return log_map(mesh, self.root[0], self.root[1], X, faces, bary, refine=True,
                       radius=self._reach(faces, bary))

    def _reach(self, faces, bary):
        """Radius of the logmap's local surface: every target within reach
        over the surface (a point 1 h away across a gap between two fingers
        can be 10 h away over the skin), not only in straight lines."""
        mesh = self.mesh
        h = mesh.mean_edge_length
        P = mesh.positions(faces, bary)
        src = mesh.positions([self.root[0]], self.root[1][None])[0]
        radius = 2.0 * float(np.linalg.norm(P - src, axis=1).max(initial=0.0)) + 4.0 * h
        rv = int(mesh.nearest_vertices([self.root[0]], self.root[1][None])[0])
        tv = mesh.nearest_vertices(faces, bary)
        d = dijkstra(mesh.edge_graph, directed=False, indices=rv, limit=10.0 * radius)[tv]
        if not np.isfinite(d).all():
            raise ContactEditError(f"A target point is more than {10 * radius / h:.3g} edge lengths from the "
                                   f"root over the surface (or on another piece of the mesh)")
        return max(radius, 1.2 * float(d.max(initial=0.0)) + 4.0 * h)

    def _exp_root(self, r, theta):
        X = self.mesh.face_frames[0][self.root[0]]
        k = len(r)
        args.check_trace_lengths(self.mesh, r, f"Patch {self.name!r}")
        f, b, d = tangent.rotate(self.mesh, np.full(k, self.root[0]), np.repeat(self.root[1][None], k, 0),
                                 np.repeat(X[None], k, 0), np.asarray(theta, float))
        res = trace(self.mesh, f, b, d, np.asarray(r, float))
        zero = np.asarray(r) <= 0
        res.faces[zero], res.bary[zero] = self.root[0], self.root[1]
        return res.faces, res.bary

    def translate(self, face, bary):
        """Move the root to (face, bary): the displacement (a tangent vector at
        the root) is parallel-transported to every boundary point of every
        loop by the Vector Heat Method (one solve, the mesh's holes capped:
        :mod:`.loop_ops`) and traced from there (4.2.4 translation).
        "mesh" loops stay where the mesh's holes are."""
        mesh = self.mesh
        tf, tb = mesh.check_points([face], [bary])
        r, th = self._radial(tf, tb)
        if r[0] <= 1e-12 * mesh.mean_edge_length:
            return self
        args.check_trace_lengths(mesh, r, f"Patch {self.name!r}")
        mv = self.moving()
        if mv.any():
            faces, bary = self.faces[mv], self.bary[mv]
            X = mesh.face_frames[0][self.root[0]]
            _, _, disp = tangent.rotate(mesh, [self.root[0]], self.root[1][None], X[None], th)
            rv = int(mesh.nearest_vertices([self.root[0]], self.root[1][None])[0])
            # reach over the surface: pads on two fingers are joined through the hand
            vec = transport_field(mesh, rv, mesh.nearest_vertices(faces, bary), disp[0],
                                  self._reach(faces, bary))
            f, b, d = tangent.project_direction(mesh, faces, bary, vec)
            res = trace(mesh, f, b, d, np.full(len(f), r[0]))
            self.faces[mv], self.bary[mv] = res.faces, res.bary
        self.root = (int(tf[0]), tb[0])
        return self

    def deform(self, faces, bary, offsets=None, kinds=None):
        """Non-isometric deformation: replace the loops by any surface points
        (``offsets`` delimits several loops; None: one loop; counts may
        change; ``kinds`` as :attr:`loop_kinds`, default the first "outer",
        the others "inner").  Each loop must have the area on its left seen
        from outside the surface, as :attr:`loops` returns them (a single
        loop given clockwise encloses the rest of the surface).  Loops that
        bound no area are refused and the patch is left as it was."""
        f, b = self.mesh.check_points(faces, bary)
        if len(f) < 3:
            raise ContactEditError("A boundary needs at least three points")
        new = BoundaryPatch(self.mesh, f, b, self.root, self.name, self.step, _offsets(offsets, len(f)), kinds)
        new.region_vertices()                       # refuse loops that bound nothing, before any change
        self.faces, self.bary, self.offsets, self.loop_kinds = new.faces, new.bary, new.offsets, new.loop_kinds
        return self

    def move_point(self, i, face, bary):
        """Non-isometric deformation of one boundary point (index over all loops)."""
        f, b = self.mesh.check_points([face], [bary])
        try:
            k = args.number("i", i, integer=True)
        except ContactEditError:
            k = -1
        if not 0 <= k < self.count:
            raise ContactEditError(f"Boundary point {i!r} does not exist (0..{self.count - 1})")
        i = k
        self.faces[i], self.bary[i] = f[0], b[0]
        return self

    def scale(self, s):
        """Grow (s > 1) or shrink (s < 1) the area about its root: every
        boundary point of every loop moves along its geodesic from the root
        (non-isometric)."""
        s = args.scale("s", s)
        mv = self.moving()
        if mv.any():
            r, th = self._radial(self.faces[mv], self.bary[mv])
            self.faces[mv], self.bary[mv] = self._exp_root(r * float(s), th)
        return self

    @staticmethod
    def interpolate(a, b, t, count=None, align=True):
        """'Linear' interpolation S = a -> T = b (4.2.4): the loops are
        matched one to one (with ``align``, by least squares on each loop's
        centroid about the patch's centroid and its length; else by index),
        each pair resampled by arc length to a common count (the larger of
        the two; ``count``: the total over all loops, split by length), each
        point and the root moved a fraction t along its geodesic S_i -> T_i.
        With ``align`` (default) each T loop is cyclically shifted to the
        best match (least squares about the centroids), for captures whose
        loops start anywhere.  Different loop counts raise ContactEditError."""
        if not (isinstance(a, BoundaryPatch) and isinstance(b, BoundaryPatch)):
            raise ContactEditError("Interpolation needs two BoundaryPatch states")
        if a.mesh is not b.mesh and a.mesh.fingerprint != b.mesh.fingerprint:
            raise ContactEditError("Interpolation needs two boundary states on the same mesh")
        if a.n_loops != b.n_loops:
            raise ContactEditError(f"Interpolation needs the same number of boundary loops in both "
                                   f"states ({a.n_loops} vs {b.n_loops})")
        mesh = a.mesh
        t = args.number("t", t)
        pa, pb = loop_polylines(a), loop_polylines(b)
        perm = match_loops(pa, pb, a.loop_kinds, b.loop_kinds) if align else np.arange(a.n_loops)
        pb = [pb[j] for j in perm]
        kinds = list(a.loop_kinds)
        counts = [max(len(p), len(q)) for p, q in zip(pa, pb)]
        if count is not None:
            count = args.number("count", count, lo=3 * a.n_loops, hi=args.MAX_POINTS, integer=True)
            lengths = np.array([loop_length(p) for p in pa])
            counts = np.maximum(3, np.round(count * lengths / lengths.sum()).astype(int)).tolist()
        SA, SB = [], []
        for p, q, n in zip(pa, pb, counts):
            A, B = resample(p, n, closed=True), resample(q, n, closed=True)
            if align:
                A0, B0 = A - A.mean(axis=0), B - B.mean(axis=0)
                cost = [np.sum((A0 - np.roll(B0, -k, axis=0)) ** 2) for k in range(n)]
                B = np.roll(B, -int(np.argmin(cost)), axis=0)
            SA.append(A)
            SB.append(B)
        offsets = np.r_[0, np.cumsum(counts)]
        sa = mesh.closest_points(np.vstack(SA))
        sb_ = mesh.closest_points(np.vstack(SB))
        if t <= 0.0:
            return BoundaryPatch(mesh, *sa, a.root, a.name, offsets=offsets, kinds=kinds)
        if t >= 1.0:
            return BoundaryPatch(mesh, *sb_, b.root, b.name, offsets=offsets, kinds=kinds)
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
        return BoundaryPatch(mesh, res.faces[:-1], res.bary[:-1], (res.faces[-1], res.bary[-1]), a.name,
                             offsets=offsets, kinds=kinds)

    def grown(self, u):
        """The area made at fraction u in [0, 1] — contact making/breaking
        (4.2.4).  One loop: boundary points a fraction u of the way from the
        root (u = 0: a point at the root; the shape is kept).  Several loops
        (a ring, a band around a tube: radial scaling about the root would
        fold them): the part of the area within edge-graph distance u·R of
        the root inside the area (R: its farthest vertex), packed again with
        this patch's step and root (at least the root's one-ring)."""
        u = float(np.clip(args.number("u", u), 0.0, 1.0))
        out = self.copy()
        if u >= 1.0:
            return out
        if self.n_loops == 1 and self.loop_kinds[0] != "mesh":
            r, th = self._radial(self.faces, self.bary)
            out.faces, out.bary = self._exp_root(u * r, th)
            return out
        return self._grown_area(u)

    def _grown_area(self, u):
        mesh = self.mesh
        area = np.zeros(mesh.n_vertices, bool)
        area[self.region_vertices()] = True
        sub = np.flatnonzero(area)
        rv = int(mesh.nearest_vertices([self.root[0]], self.root[1][None])[0])
        if not area[rv]:
            raise ContactEditError("The root lies outside the area: it cannot grow from there")
        pos = np.full(mesh.n_vertices, -1, np.int64)
        pos[sub] = np.arange(len(sub))
        d = dijkstra(mesh.edge_graph[sub][:, sub], directed=False, indices=int(pos[rv]))
        d = np.where(np.isfinite(d), d, np.inf)
        reach = float(d[np.isfinite(d)].max())
        mask = np.zeros(mesh.n_vertices, bool)
        mask[sub[d <= u * reach]] = True
        offs, vf = mesh.vertex_faces
        star = vf[offs[rv]:offs[rv + 1]]
        star = star[area[mesh.F[star]].all(axis=1)]
        mask[mesh.F[star].reshape(-1)] = True
        return BoundaryPatch._from_mask(mesh, mask, self.step, self.root, self.name, 0.0)

    # ------------------------------------------------------------ persistence
    def to_dict(self):
        return {"schema": SCHEMA_VERSION, "model": MODEL, "name": self.name,
                "mesh": self.mesh.fingerprint, "faces": self.faces.tolist(),
                "bary": self.bary.tolist(), "root": [self.root[0], self.root[1].tolist()],
                "step": self.step, "offsets": self.offsets.tolist(), "kinds": list(self.loop_kinds)}

    @classmethod
    def from_dict(cls, d, mesh):
        """Rebuild a patch from :meth:`to_dict` output (schema 2, or schema 1
        with one loop) on the same topology; malformed data raises
        ContactEditError naming the field."""
        faces, bary, root, name, step, offsets, kinds = parse_dict(d, mesh, MODEL, SCHEMA_VERSION, KINDS)
        return cls(mesh, faces, bary, root, name, step, offsets, kinds)

    def __repr__(self):
        return f"BoundaryPatch({self.name!r}, {self.count} boundary points, {self.n_loops} loop(s))"
