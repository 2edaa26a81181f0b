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
local region around the origin (the two domains: :mod:`.domains`).  Units:
the surface's; angles in radians.

Foldover (Fig. 4.8): points whose stored coordinates cross the logmap's
angular discontinuity on the source, whose reconstruction lies past the
target's reliable radius, or whose nearest candidate is far in logmap space
are flagged in ``foldover`` after ``reconstruct()`` (never silently moved).
"""
import numpy as np
from scipy.spatial import cKDTree

from . import args
from .ae import MISS_H, _bools
from .domains import _MeshDomain, _domain, _points
from .errors import ContactEditError
from .pointargs import direction
from .models import ContactModel, check_dict, read_pairing, reading_dict

SCHEMA_VERSION = 1
MODEL = "SPE"
MAX_MISSED = 0.005      # a pack with more missed points than this fraction is refused (the 0.5 %)


class SPEPatch(ContactModel):
    """A Single-Point-Embedded contact patch (origin, reference direction,
    logmap coordinates of every point)."""
    MODEL = MODEL

    def __init__(self, surface, origin, ref_dir, r, theta, name="Patch", crossing=None, pack_error=None,
                 missed=None):
        self.surface = surface
        self._d = _domain(surface)
        self.origin = self._d.point(origin)
        self.ref_dir = self._d.project(self.origin, direction("ref_dir", ref_dir))
        self.r = args.array("r", r, (None,)).copy()
        n = len(self.r)
        self.theta = args.array("theta", theta, (n,)).copy()
        if (self.r < 0).any():
            raise ContactEditError("r must be >= 0 (geodesic distances)")
        self._d.check_radius(self.r)
        self.name = name if isinstance(name, str) else str(name)
        self.crossing = np.zeros(n, bool) if crossing is None else _bools("crossing", crossing, n)
        self.pack_error = np.zeros(n) if pack_error is None else args.array("pack_error", pack_error, (n,)).copy()
        self.missed = np.zeros(n, bool) if missed is None else _bools("missed", missed, n)
        self.foldover = self.crossing.copy()
        self.pairing = None
        self.toward = None

    @property
    def count(self):
        return len(self.r)

    def copy(self):
        p = SPEPatch(self.surface, self.origin, self.ref_dir, self.r, self.theta, self.name, self.crossing,
                     self.pack_error, self.missed)
        p.pairing = None if self.pairing is None else tuple(x.copy() for x in self.pairing)
        p.toward = self.toward
        return p

    # ------------------------------------------------------------ packing
    @classmethod
    def from_points(cls, surface, *points, origin=None, toward=None, name="Patch"):
        """Pack contact points: ``(faces, bary)`` on a mesh, ``(indices,)`` on
        a cloud.  ``origin``/``toward``: surface points (None: the patch's
        centre, and the point farthest from it); the reference direction is
        the geodesic origin -> toward.

        The patch must fit one unfolded logmap chart around its origin: if
        more than ``MAX_MISSED`` of the points (any point, below 200 points)
        cannot be embedded (``missed``), the pack is refused with the cause
        (:func:`_refuse`); fewer are kept, flagged.  With no ``origin``, the
        centre on the edge graph (least eccentric patch point) is tried
        first, then the point nearest the 3D centroid; the better is kept."""
        d = _domain(surface)
        pts = _points(d, points)
        n = len(pts[0])
        if n < 1:
            raise ContactEditError("A patch needs at least one contact point")
        P = d.s.positions(*pts)
        if origin is None:
            origins = [(pts[0][i], pts[1][i]) if len(pts) == 2 else int(pts[0][i]) for i in d.centres(pts, P)]
        else:
            origins = [origin]
        allowed = int(np.floor(MAX_MISSED * n))
        best = None
        for o in origins:
            patch = cls._pack(d, surface, pts, P, d.point(o), toward, name)
            if best is None or patch.missed.sum() < best.missed.sum():
                best = patch
            if best.missed.sum() <= allowed:
                return best
        _refuse(best, n)

    @classmethod
    def _pack(cls, d, surface, pts, P, origin, toward, name):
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
        if not (np.isfinite(r).all() and np.isfinite(th).all()):
            raise ContactEditError("The patch has separate islands (for example two fingertips, or a dab "
                                   "reaching the next finger): make one patch per island and group them")
        patch = cls(surface, origin, ref, r, th, name, crossing=_crossings(P, r, th, d.h))
        patch.toward = toward
        patch.pack_error = _pack_error(d, pts, patch.reconstruct())
        patch.missed = patch.pack_error > MISS_H
        return patch

    # ------------------------------------------------------------ reconstruction
    def reconstruct(self, report=None):
        """Contact points by nearest logmap coordinates (Eq. 4.1, KD-tree):
        (faces, bary) one-hot at vertices on a mesh, indices on a cloud.
        ``foldover`` flags unreliable points (module doc); ``report`` (a dict)
        receives the match distances and the reliable radius."""
        d = self._d
        rmax = float(self.r.max(initial=0.0))
        cand, ids, C, dist, sound = d.coords(self.origin, self.ref_dir, d.reach(rmax))
        q = np.column_stack([self.r * np.cos(self.theta), self.r * np.sin(self.theta)])
        # the search runs over the sound candidates only (the unfolded chart)
        good = np.flatnonzero(sound) if sound.any() else np.arange(len(C))
        gap, j = cKDTree(C[good]).query(q)
        j = good[j]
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
        self.ref_dir = self._d.rotate(self.origin, self.ref_dir, args.number("angle", angle))
        return self

    def transfer(self, target, start, toward, mirror=True, radial_scale=1.0):
        """The same stored coordinates on ``target`` (mesh or cloud): the
        origin goes to ``start``, the reference direction points along the
        geodesic toward ``toward``; ``mirror`` negates every theta (hand <->
        object); ``radial_scale`` scales every r.  ``pairing`` = identity."""
        radial_scale = args.scale("radial_scale", radial_scale)
        mirror = args.flag("mirror", mirror)
        d = _domain(target)
        s, t = d.point(start), d.point(toward)
        if d.same(s, t):
            raise ContactEditError("Transfer needs two different clicks: start point and direction")
        ref = d.direction_toward(s, t)
        out = SPEPatch(target, s, ref, self.r * float(radial_scale),
                       -self.theta if mirror else self.theta, self.name, self.crossing, self.pack_error,
                       self.missed)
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
        if not (isinstance(a, SPEPatch) and isinstance(b, SPEPatch)):
            raise ContactEditError("Interpolation needs two SPE patches")
        d = a._d
        t = args.number("t", t, lo=0.0, hi=1.0)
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
               "crossing": np.flatnonzero(self.crossing).tolist(),
               "pack_error": self.pack_error.tolist(), "missed": self.missed.tolist()}
        if self.pairing is not None:
            out["pairing"] = [self.pairing[0].tolist(), self.pairing[1].tolist()]
        return out

    @classmethod
    def from_dict(cls, dd, surface):
        with reading_dict():
            check_dict(dd, MODEL, SCHEMA_VERSION, surface, key="surface")
            d = _domain(surface)
            r = args.array("r", dd["r"], (None,))
            crossing = np.zeros(len(r), bool)
            crossing[args.indices("crossing", dd.get("crossing", []), max(len(r), 1), "points")] = True
            p = cls(surface, d.from_json(dd["origin"]), dd["ref_dir"], r, dd["theta"],
                    dd.get("name", "Patch"), crossing, dd.get("pack_error"), dd.get("missed"))
            p.pairing = read_pairing(dd, p.count)
        return p

    def __repr__(self):
        return f"SPEPatch({self.name!r}, {self.count} points, origin {self.origin})"


def _pack_error(d, pts, rec):
    """Per point, how far (in h) the reconstruction lands beyond the model's
    resolution: on a mesh, beyond the point's neighbourhood - its nearest
    corner plus half its face's longest edge (reconstruction picks a vertex,
    Eq. 4.1; any vertex about as near as the nearest one is exact); on a
    cloud, the distance to the point."""
    P = d.s.positions(*pts)
    Q = d.s.positions(*rec) if isinstance(rec, tuple) else d.s.positions(rec)
    gap = np.linalg.norm(Q - P, axis=1)
    if isinstance(d, _MeshDomain):
        T = d.s.V[d.s.F[pts[0]]]
        near = np.linalg.norm(T - P[:, None], axis=2).min(axis=1)
        longest = np.linalg.norm(T - np.roll(T, 1, axis=1), axis=2).max(axis=1)
        gap = np.maximum(gap - near - 0.5 * longest, 0.0)
    return gap / d.h


def _refuse(patch, n):
    """Refuse a pack whose points do not fit one unfolded chart, in an
    artist's words, with the numbers."""
    k = int(patch.missed.sum())
    raise ContactEditError(
        f"{k} of {n} points ({100 * k / n:.2f} %, more than the {100 * MAX_MISSED:g} % allowed) cannot be "
        "embedded in an SPE patch: the patch wraps "
        "around past where one chart from its centre unfolds (around a finger, across a gap or over a "
        "rim). Use an AE patch, which follows an axis, or paint a smaller patch")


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
