# SPDX-License-Identifier: GPL-3.0-or-later
"""Axis-Embedded (AE) contact patches (thesis 4.4) and hierarchical groups.

Each contact point p stores its closest axis point k and the logmap
coordinates (r, theta) of p seen from a_k: r in mesh units, theta in radians
relative to a_k's outgoing direction (the incoming one at the last point).
Reconstruction traces exp_{a_k}(r, theta).  Packing finds the closest axis
point by the VHM logmap distance over candidates, then Newton shooting makes
exp(log p) = p to ~1e-9 h.
"""
import numpy as np
from scipy.spatial import cKDTree

from . import tangent
from .axis import Axis
from .errors import ContactEditError
from .geodesics import shoot, trace, _vhm_guess
from .local import LocalSurface
from .mesh import SurfaceMesh
from .models import ContactModel, check_dict
from .paths import shortest_path, transport

SCHEMA_VERSION = 1
MODEL = "AE"


def _check_component(mesh, faces):
    comp = np.unique(mesh.components[faces])
    if len(comp) > 1:
        raise ContactEditError(
            "The patch spans separate pieces of the mesh; an AE patch must lie on one connected piece")


def default_axis_points(mesh, faces, bary, local=None):
    """Farthest pair of patch points by heat distance (double sweep)."""
    if local is None:
        local = _patch_region(mesh, faces, bary)
    nv = mesh.nearest_vertices(faces, bary)
    d0 = local.interpolate(local.distance(nv[0]), faces, bary)
    i = int(np.argmax(d0))
    d1 = local.interpolate(local.distance(nv[i]), faces, bary)
    j = int(np.argmax(d1))
    if i == j or d1[j] <= 1e-9 * mesh.mean_edge_length:
        raise ContactEditError("The patch is a single point: paint a larger area")
    return i, j


def _patch_region(mesh, faces, bary, margin=4.0):
    """Local region covering the patch with a margin of ``margin`` h; the
    patch must be one island (its points within reach of each other)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    nv = np.unique(mesh.nearest_vertices(faces, bary))
    # every patch vertex seeds the region; the margin keeps the VHM off its border
    local = LocalSurface(mesh, nv, margin * mesh.mean_edge_length)
    F = local.F
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = len(local.vertices)
    k, _ = connected_components(coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n)),
                                directed=False)
    if k > 1:
        raise ContactEditError(
            "The patch has separate islands (for example two fingertips): make one patch per "
            "island and group them")
    return local


def axis_through(mesh, points):
    """Axis along shortest geodesics through a list of surface points."""
    if len(points) < 2:
        raise ContactEditError("An axis needs at least two points")
    polys, segs, joints = [], [], []
    n = 0
    for a, b in zip(points[:-1], points[1:]):
        path = shortest_path(mesh, a, b)
        pts, sf = path.points, path.seg_faces
        if polys:
            pts = pts[1:]
            joints.append(n - 1)
        polys.append(pts)
        segs.append(sf)
        n += len(pts)
    return Axis.from_polyline(mesh, np.vstack(polys), np.concatenate(segs), joints=joints)


class AEPatch(ContactModel):
    """An Axis-Embedded contact patch on a :class:`SurfaceMesh`."""
    MODEL = MODEL

    @property
    def surface(self):
        return self.mesh

    def __init__(self, mesh, axis, point_axis, point_r, point_theta, name="Patch"):
        self.mesh = mesh
        self.axis = axis
        self.point_axis = np.asarray(point_axis, np.int64).copy()
        self.point_r = np.asarray(point_r, float).copy()
        self.point_theta = np.asarray(point_theta, float).copy()
        self.name = name
        self.pairing = None
        self.hit_boundary = np.zeros(len(self.point_r), bool)
        if len(self.point_axis) and (self.point_axis.min() < 0 or self.point_axis.max() >= axis.count):
            raise ContactEditError("Contact point refers to an axis point that does not exist")

    @property
    def count(self):
        return len(self.point_r)

    def copy(self):
        p = AEPatch(self.mesh, self.axis.copy(), self.point_axis, self.point_r, self.point_theta, self.name)
        p.pairing = None if self.pairing is None else tuple(x.copy() for x in self.pairing)
        return p

    # ------------------------------------------------------------ packing
    @classmethod
    def from_points(cls, mesh, faces, bary, axis=None, name="Patch"):
        """Pack surface points into an AE patch.

        ``axis=None``: default axis between the farthest pair (heat distance);
        ``axis=[(f0, b0), (f1, b1), ...]``: shortest geodesics through them.
        """
        faces, bary = mesh.check_points(faces, bary)
        if len(faces) < 2:
            raise ContactEditError("A patch needs at least two contact points")
        _check_component(mesh, faces)
        local = _patch_region(mesh, faces, bary)
        if axis is None:
            i, j = default_axis_points(mesh, faces, bary, local)
            ax = axis_through(mesh, [(faces[i], bary[i]), (faces[j], bary[j])])
        elif isinstance(axis, Axis):
            ax = axis
        else:
            pts = [(int(f), np.asarray(b, float)) for f, b in axis]
            _check_component(mesh, np.array([f for f, _ in pts] + [faces[0]]))
            ax = axis_through(mesh, pts)
        k, r, th = _embed(mesh, ax, faces, bary, local)
        return cls(mesh, ax, k, r, th, name)

    # ------------------------------------------------------------ reconstruction
    def axis_state(self, mesh=None, axis_scale=1.0, mirror=False):
        return self.axis.walk(axis_scale=axis_scale, mirror=mirror, mesh=mesh)

    def axis_points(self):
        """(faces, bary) of the walked axis points a_1..a_m."""
        st = self.axis_state()
        return st.faces, st.bary

    def reconstruct(self):
        """(faces, bary) of every contact point; ``hit_boundary`` flags traces
        that a mesh boundary stopped short."""
        st = self.axis_state()
        return self._trace_points(self.mesh, st, self.point_r, self.point_theta)

    def _trace_points(self, mesh, st, r, theta):
        k = self.point_axis
        f, b, d = tangent.rotate(mesh, st.faces[k], st.bary[k], st.dirs[k], theta)
        res = trace(mesh, f, b, d, r)
        self.hit_boundary = res.hit_boundary
        zero = r <= 0
        res.faces[zero], res.bary[zero] = st.faces[k[zero]], st.bary[k[zero]]
        return res.faces, res.bary

    # ------------------------------------------------------------ operations
    def translate(self, face, bary):
        """Move a_1 to the surface point, parallel-transporting its direction
        along the shortest geodesic (thesis 4.4.4 translation)."""
        f, b = self.mesh.check_points([face], [bary])
        ax = self.axis
        src = (ax.start_face, ax.start_bary)
        if np.linalg.norm(self.mesh.positions(f, b)[0] - self.mesh.positions([src[0]], src[1][None])[0]) \
                <= 1e-12 * self.mesh.mean_edge_length:
            return self
        nf, nb, nd = transport(self.mesh, src, ax.start_dir, (int(f[0]), b[0]))
        self.axis = ax.copy(start_face=int(nf), start_bary=nb, start_dir=nd)
        return self

    def place(self, face, bary, direction):
        """Move a_1 to the surface point (face, bary) with its direction set to
        the 3D vector ``direction`` (mesh frame) projected onto the tangent
        plane there - no transport, so the patch keeps its orientation however
        far it jumps (e.g. across the gap between two fingers)."""
        f, b = self.mesh.check_points([face], [bary])
        d = np.asarray(direction, float).reshape(-1)
        size = float(np.linalg.norm(d)) if d.shape == (3,) else 0.0
        if not (np.isfinite(d).all() and size > 0):
            raise ContactEditError(f"The direction must be a finite, non-zero 3D vector, got {direction!r}")
        n = self.mesh.face_normals[tangent.projection_faces(self.mesh, f, b, d[None])[0][0]]
        if np.linalg.norm(d - (d @ n) * n) < 1e-6 * size:
            raise ContactEditError("The direction is along the surface normal there: "
                                   "give a direction along the surface")
        nf, nb, nd = tangent.project_direction(self.mesh, f, b, d[None])
        self.axis = self.axis.copy(start_face=int(nf[0]), start_bary=nb[0], start_dir=nd[0])
        return self

    def start_direction(self):
        """a_1's direction: a unit 3D vector (mesh frame) in the tangent plane."""
        d = np.asarray(self.axis.start_dir, float)
        return d / np.linalg.norm(d)

    def rotate(self, angle):
        """Rotate the patch about a_1 by ``angle`` radians (CCW about the normal)."""
        ax = self.axis
        f, b, d = tangent.rotate(self.mesh, [ax.start_face], ax.start_bary[None], ax.start_dir[None],
                                 np.array([float(angle)]))
        self.axis = ax.copy(start_face=int(f[0]), start_bary=b[0], start_dir=d[0])
        return self

    def bend(self, k, angle):
        """Add ``angle`` radians to the turning angle of axis point k
        (0-based, 1 <= k <= m-2): an isometric-as-possible deformation."""
        k = int(k)
        if not 1 <= k <= self.axis.count - 2:
            raise ContactEditError(
                f"Axis point {k} cannot bend: choose an intermediate point 1..{self.axis.count - 2}")
        t = self.axis.turning.copy()
        t[k - 1] += float(angle)
        self.axis = self.axis.copy(turning=t)
        return self

    def set_axis(self, a, b):
        """Replace the axis by the shortest geodesic from a to b (two surface
        points) and re-parameterize the contact points on it."""
        faces, bary = self.reconstruct()
        new = AEPatch.from_points(self.mesh, faces, bary, axis=[a, b], name=self.name)
        self.axis, self.point_axis, self.point_r, self.point_theta = (
            new.axis, new.point_axis, new.point_r, new.point_theta)
        return self

    def transfer(self, target, start, toward, mirror=True, radial_scale=1.0, axis_scale=1.0):
        """Embed this patch on ``target`` (thesis 4.1.7, 5.3.3, 6.2.3).

        a_1 goes to ``start``; its direction points along the geodesic toward
        ``toward``.  ``mirror`` reflects the patch (contact and turning angles
        negated), as for a hand patch landing on the object it touches.
        ``radial_scale`` (lambda_s) scales every r, ``axis_scale`` (lambda_a)
        every axis segment.  The result's ``pairing`` = (source, target) indices.
        """
        if not isinstance(target, SurfaceMesh):
            raise ContactEditError("Transfer target must be a SurfaceMesh")
        for name, val in (("radial_scale", radial_scale), ("axis_scale", axis_scale)):
            if not (np.isfinite(val) and val > 0):
                raise ContactEditError(f"{name} must be a positive number, got {val}")
        sf, sb = target.check_points([start[0]], [start[1]])
        tf, tb = target.check_points([toward[0]], [toward[1]])
        h = target.mean_edge_length
        ps, pt = target.positions(sf, sb)[0], target.positions(tf, tb)[0]
        if np.linalg.norm(pt - ps) <= 1e-9 * h:
            raise ContactEditError("Transfer needs two different clicks: start point and direction")
        # direction: initial direction of the geodesic start -> toward
        f0, b0, d0 = tangent.project_direction(target, sf, sb, (pt - ps)[None])
        r, th, err = shoot(target, f0, b0, d0, tf, tb)
        if err[0] < 1e-3 * max(np.linalg.norm(pt - ps), h):
            f0, b0, d0 = tangent.rotate(target, f0, b0, d0, th)
        ax = self.axis.copy(mesh=target, start_face=int(f0[0]), start_bary=b0[0], start_dir=d0[0],
                            lengths=self.axis.lengths * float(axis_scale),
                            turning=-self.axis.turning if mirror else self.axis.turning.copy())
        out = AEPatch(target, ax, self.point_axis, self.point_r * float(radial_scale),
                      -self.point_theta if mirror else self.point_theta, self.name)
        out.reconstruct()
        ok = np.flatnonzero(~out.hit_boundary)
        out.pairing = (ok.copy(), ok.copy())
        return out

    @staticmethod
    def interpolate(a, b, t):
        """'Linear' interpolation between two states of one patch (same mesh,
        same axis and point counts): a_1 along the geodesic a.a_1 -> b.a_1 with
        its direction transported and rotated by t x the difference; turning
        angles, lengths and (r, theta) linear.  Exact at t = 0 and t = 1."""
        if a.mesh is not b.mesh and a.mesh.fingerprint != b.mesh.fingerprint:
            raise ContactEditError("Interpolation needs two states of a patch on the same mesh")
        if a.axis.count != b.axis.count or a.count != b.count or not np.array_equal(a.point_axis, b.point_axis):
            raise ContactEditError("Interpolation needs two states of the same patch "
                                   "(same axis points and contact points)")
        t = float(t)
        if t == 0.0:
            return a.copy()
        if t == 1.0:
            return b.copy()
        mesh = a.mesh
        A, B = a.axis, b.axis
        src = (A.start_face, A.start_bary)
        dst = (B.start_face, B.start_bary)
        pa = mesh.positions([src[0]], src[1][None])[0]
        pb = mesh.positions([dst[0]], dst[1][None])[0]
        if np.linalg.norm(pa - pb) > 1e-9 * mesh.mean_edge_length:
            path = shortest_path(mesh, src, dst)
            f0, b0, d0 = path.start_dir
            psi = tangent.signed_angle(mesh, np.array([f0]), b0[None], d0[None],
                                       np.array([A.start_face]), A.start_dir[None])
            res = trace(mesh, [f0], b0[None], d0[None], [t * path.length])
            ef, eb, ed = res.faces, res.bary, res.dirs
            fB, bB, dB = (x[0] for x in tangent.rotate(
                mesh, np.array([path.end_face]),
                np.clip(mesh.barycentric([path.end_face], path.points[-1:]), 0, None), path.end_dir[None], psi))
            delta = tangent.signed_angle(mesh, np.array([fB]), bB[None], dB[None],
                                         np.array([B.start_face]), B.start_dir[None])
            nf, nb, nd = tangent.rotate(mesh, ef, eb, ed, psi + t * delta)
        else:
            delta = tangent.signed_angle(mesh, np.array([A.start_face]), A.start_bary[None], A.start_dir[None],
                                         np.array([B.start_face]), B.start_dir[None])
            nf, nb, nd = tangent.rotate(mesh, [A.start_face], A.start_bary[None], A.start_dir[None], t * delta)
        lerp = lambda x, y: (1 - t) * x + t * y
        dth = (b.point_theta - a.point_theta + np.pi) % (2 * np.pi) - np.pi
        ax = A.copy(start_face=int(nf[0]), start_bary=nb[0], start_dir=nd[0],
                    lengths=lerp(A.lengths, B.lengths), turning=lerp(A.turning, B.turning))
        return AEPatch(mesh, ax, a.point_axis, lerp(a.point_r, b.point_r), a.point_theta + t * dth, a.name)

    # ------------------------------------------------------------ persistence
    def to_dict(self):
        """JSON-safe dict (schema version, model, mesh fingerprint)."""
        d = {
            "schema": SCHEMA_VERSION,
            "model": MODEL,
            "name": self.name,
            "mesh": self.mesh.fingerprint,
            "axis": self.axis.to_dict(),
            "points": {
                "axis_index": self.point_axis.tolist(),
                "r": self.point_r.tolist(),
                "theta": self.point_theta.tolist(),
            },
        }
        if self.pairing is not None:
            d["pairing"] = [self.pairing[0].tolist(), self.pairing[1].tolist()]
        return d

    @classmethod
    def from_dict(cls, d, mesh):
        """Rebuild a patch from :meth:`to_dict` output on the same topology."""
        try:
            check_dict(d, MODEL, SCHEMA_VERSION, mesh)
            p = d["points"]
            patch = cls(mesh, Axis.from_dict(d["axis"], mesh), p["axis_index"], p["r"], p["theta"],
                        d.get("name", "Patch"))
        except (KeyError, TypeError, ValueError) as exc:
            if isinstance(exc, ContactEditError):
                raise
            raise ContactEditError(f"Patch data is incomplete or malformed: {exc!r}") from None
        if "pairing" in d:
            patch.pairing = tuple(np.asarray(x, np.int64) for x in d["pairing"])
        return patch

    def __repr__(self):
        return f"AEPatch({self.name!r}, {self.count} points, {self.axis.count} axis points)"


def _embed(mesh, ax, faces, bary, local):
    """(axis index, r, theta) of every contact point for axis ``ax``."""
    st = ax.walk()
    h = mesh.mean_edge_length
    P = mesh.positions(faces, bary)
    A = mesh.positions(st.faces, st.bary)
    # local region must reach the axis too (an artist's axis may leave the patch)
    if not local.contains_faces(st.faces).all():
        seeds = np.concatenate([mesh.nearest_vertices(faces, bary), mesh.nearest_vertices(st.faces, st.bary)])
        local = LocalSurface(mesh, seeds, 4 * h)
    # candidates by Euclidean distance, decided by VHM logmap length
    kc = min(8, st.count)
    _, cand = cKDTree(A).query(P, k=kc)
    cand = np.asarray(cand).reshape(len(P), kc)
    need = np.unique(cand)
    R = np.full((len(P), kc), np.inf)
    TH = np.zeros((len(P), kc))
    for a in need:
        rows, cols = np.nonzero(cand == a)
        v = int(mesh.nearest_vertices(st.faces[a:a + 1], st.bary[a:a + 1])[0])
        r, th = _vhm_guess(mesh, local, v, st.faces[a:a + 1], st.bary[a:a + 1], st.dirs[a:a + 1],
                           faces[rows], bary[rows])
        R[rows, cols], TH[rows, cols] = r, th
    best = np.argmin(R, axis=1)
    rows = np.arange(len(P))
    k = cand[rows, best]
    r0, th0 = R[rows, best], TH[rows, best]
    r, th, err = shoot(mesh, st.faces[k], st.bary[k], st.dirs[k], faces, bary, r0, th0)
    # points where the shot missed: retry from the chord guess, keep the better
    miss = np.flatnonzero(err > 1e-6 * h)
    if len(miss):
        r2, th2, err2 = shoot(mesh, st.faces[k[miss]], st.bary[k[miss]], st.dirs[k[miss]],
                              faces[miss], bary[miss])
        better = err2 < err[miss]
        r[miss[better]], th[miss[better]] = r2[better], th2[better]
    return k, r, th
