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
boundary point of every loop by the Vector Heat Method, then traced, in
~1 h sub-steps along the root's shortest geodesic), non-isometric
deformation (``deform``, ``move_point``, ``scale``), "linear" interpolation
S -> T (exact at t = 0 and 1; loops matched one to one, resampled by arc
length unless their counts agree), and making/breaking contacts over time
(:class:`BoundaryTrack`).  The area is always what the loops' orientation
bounds, and it holds the root: operations that would break this refuse
(ContactEditError) instead of returning the complement.  Meshes only (needs
connectivity).  Units: the mesh's; surface points (faces, bary).
"""
import numpy as np
from scipy.sparse.csgraph import dijkstra

from . import args, tangent
from .errors import ContactEditError
from .geodesics import log_map, trace
from .loops import KINDS, NOISE, _default_root, boundary_loops, clean_area
from .mesh import SurfaceMesh
from .loop_ops import area_root, grown_area, interpolate_points, parse_dict, slide
from .models import ContactModel
from .paths import shortest_path
from .regions import area_faces, dense_loops, region_area, split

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
        if not self._holds_root(faces):
            raise ContactEditError("The root lies outside the area its boundary loops bound (each loop "
                                   "must have the area on its left seen from outside the surface, and "
                                   "the root inside)")
        region = np.zeros(mesh.n_vertices, bool)
        region[mesh.F[faces].reshape(-1)] = True
        if cycles:
            region[np.concatenate(cycles)] = True
        return np.flatnonzero(region)

    def _holds_root(self, faces):
        """Is the root on an area face (its own, or one around its nearest vertex)?"""
        if faces[self.root[0]]:
            return True
        rv = int(self.mesh.nearest_vertices([self.root[0]], self.root[1][None])[0])
        offs, vf = self.mesh.vertex_faces
        return bool(faces[vf[offs[rv]:offs[rv + 1]]].any())

    def encloses_root(self):
        """Do the loops bound an area (consistently oriented) that holds the root?"""
        try:
            self.region_vertices()
        except ContactEditError:
            return False
        return True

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
        loop by the Vector Heat Method (the mesh's holes capped) and traced
        from there (4.2.4 translation), in sub-steps of ~1 h along the root's
        shortest geodesic to the target (:func:`.loop_ops.slide`: one long
        step mirrors the loops on a curved mesh).  "mesh" loops stay where
        the mesh's holes are.  The translated loops must still bound an area
        holding the root, of 1/3 to 3 times the area before (else finer
        sub-steps are tried, then ContactEditError; the patch is left as
        it was)."""
        mesh = self.mesh
        h = mesh.mean_edge_length
        tf, tb = mesh.check_points([face], [bary])
        P = mesh.positions([self.root[0], tf[0]], np.vstack([self.root[1], tb]))
        if np.linalg.norm(P[1] - P[0]) <= 1e-12 * h:
            return self
        path = shortest_path(mesh, self.root, (int(tf[0]), tb[0]))
        args.check_trace_lengths(mesh, [path.length], f"Patch {self.name!r}")
        mv = self.moving()
        new = self.copy()
        new.root = (int(tf[0]), tb[0])
        if mv.any():
            faces, bary = self.faces[mv], self.bary[mv]
            reach = self._reach(faces, bary)     # pads on two fingers are joined through the hand
            a0 = region_area(mesh, self.region_faces())
            for fine in (1, 4):
                new.faces[mv], new.bary[mv] = slide(mesh, path, faces, bary, reach, fine)
                if new.encloses_root() and 1 / 3 <= region_area(mesh, new.region_faces()) / a0 <= 3:
                    break
            else:
                raise ContactEditError(f"Translating patch {self.name!r} by {path.length / h:.3g} h turns "
                                       f"its boundary loops inside out on this curved part of the mesh "
                                       f"(a loop crosses itself or folds over): translate by shorter steps")
        self.faces, self.bary, self.root = new.faces, new.bary, new.root
        return self

    def deform(self, faces, bary, offsets=None, kinds=None, root=None):
        """Non-isometric deformation: replace the loops by any surface points
        (``offsets`` delimits several loops; None: one loop; counts may
        change; ``kinds`` as :attr:`loop_kinds`, default the first "outer",
        the others "inner"; ``root``: a new root (face, bary), default the
        current one).  The area is what the loops' orientation bounds: each
        loop has it on its left seen from outside the surface, as
        :attr:`loops` returns them (a single loop given clockwise encloses
        the rest of the surface).  If the current root lies outside that
        area a new one is picked in it (as in packing; a given ``root``
        must lie inside).  Loops that bound no area are refused and the
        patch is left as it was."""
        f, b = self.mesh.check_points(faces, bary)
        if len(f) < 3:
            raise ContactEditError("A boundary needs at least three points")
        new = BoundaryPatch(self.mesh, f, b, self.root if root is None else root, self.name, self.step,
                            _offsets(offsets, len(f)), kinds)
        if root is None and not new.encloses_root():
            new.root = area_root(new)               # the loops' own area (orientation), a root in it
        new.region_vertices()                       # refuse loops that bound nothing, before any change
        self.faces, self.bary, self.offsets, self.loop_kinds = new.faces, new.bary, new.offsets, new.loop_kinds
        self.root = new.root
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
        """'Linear' interpolation S = a -> T = b (4.2.4), exact at t = 0 and 1
        (copies of a and b).  The loops are matched one to one (with
        ``align``, by least squares on each loop's centroid about the
        patch's centroid and its length; else by index); two loops of the
        same count keep their points' correspondence (a translated, scaled
        or moved state), others are resampled by arc length to a common
        count (the larger; ``count``: the total over all loops, split by
        length); with ``align`` each T loop is cyclically shifted to the
        best match (least squares about the centroids).  Every point moves
        a fraction t along its geodesic S_i -> T_i, the root along its
        shortest geodesic (:func:`.loop_ops.interpolate_points`); a root
        that ends outside the intermediate area is picked again in it (as in
        packing).  Different loop counts, or intermediate loops that bound
        no area, raise ContactEditError."""
        if not (isinstance(a, BoundaryPatch) and isinstance(b, BoundaryPatch)):
            raise ContactEditError("Interpolation needs two BoundaryPatch states")
        if a.mesh is not b.mesh and a.mesh.fingerprint != b.mesh.fingerprint:
            raise ContactEditError("Interpolation needs two boundary states on the same mesh")
        if a.n_loops != b.n_loops:
            raise ContactEditError(f"Interpolation needs the same number of boundary loops in both "
                                   f"states ({a.n_loops} vs {b.n_loops})")
        t = args.number("t", t)
        if count is not None:
            count = args.number("count", count, lo=3 * a.n_loops, hi=args.MAX_POINTS, integer=True)
        align = args.flag("align", align)
        if t <= 0.0:
            return a.copy()
        if t >= 1.0:
            return b.copy()
        f, bb, root, offsets = interpolate_points(a, b, t, count, align)
        mid = BoundaryPatch(a.mesh, f, bb, root, a.name, offsets=offsets, kinds=list(a.loop_kinds))
        if not mid.encloses_root():                 # e.g. two rings' roots: the middle is in the hole
            mid.root = area_root(mid)
        if not mid.encloses_root():
            raise ContactEditError(f"The interpolated boundary loops at t = {t:.3g} do not bound an area "
                                   f"holding the root (they fold over on this part of the mesh)")
        return mid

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
        return grown_area(self, u)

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
