# SPDX-License-Identifier: GPL-3.0-or-later
"""Axis-Embedded (AE) contact patches (thesis 4.4) and hierarchical groups.

Each contact point p stores its closest axis point k and the logmap
coordinates (r, theta) of p seen from a_k: r in mesh units, theta in radians
relative to a_k's outgoing direction (the incoming one at the last point).
Reconstruction traces exp_{a_k}(r, theta).  Packing (:mod:`.embedding`)
finds the closest axis point by the VHM logmap distance over candidates, then
Newton shooting makes exp(log p) = p to ~1e-9 h; points it cannot reach are
flagged (``missed``, ``pack_error`` in h).
"""
import numpy as np

from . import args, tangent
from .axis import Axis
from .errors import ContactEditError
from .embedding import MISS_H, _check_component, _embed, _patch_region, axis_through, default_axis_points
from .geodesics import shoot, trace
from .mesh import SurfaceMesh
from .models import ContactModel, check_dict, read_pairing, reading_dict
from .paths import shortest_path, transport
from .pointargs import direction as _direction, surface_point, surface_points

SCHEMA_VERSION = 1
MODEL = "AE"


def _bools(name, value, n):
    """A bool array of n entries (0/1 integers accepted, nothing else)."""
    a = np.asarray(value)
    if a.shape != (n,) or not (a.dtype == bool or (np.issubdtype(a.dtype, np.integer) and np.isin(a, (0, 1)).all())):
        raise ContactEditError(f"{name} must be {n} booleans, got {a.dtype} of shape {a.shape}")
    return a.astype(bool)


TOWARD_TOL_H = 1e-6      # a shot toward ``toward`` is accepted when it hits it this close (in h)


def _toward_direction(mesh, sf, sb, tf, tb):
    """Start direction (faces, bary, dirs; one row) of the geodesic from the
    start point (sf, sb) toward (tf, tb): the exact Newton shot (to 1e-9 h)
    when it converges to TOWARD_TOL_H; else the first leg of the robust
    shortest path (a target in a saddle's shadow); else the chord projected
    into the tangent plane.  Exact to the shot's precision, so a transfer of
    a patch onto itself toward a point on its own start geodesic keeps its
    direction to ~1e-9 rad (a looser acceptance let 2e-6 rad through, which
    the axis walk amplified past a vertex to 0.36 h)."""
    h = mesh.mean_edge_length
    ps, pt = mesh.positions(sf, sb)[0], mesh.positions(tf, tb)[0]
    f0, b0, d0 = tangent.project_direction(mesh, sf, sb, (pt - ps)[None])
    _, th, err = shoot(mesh, f0, b0, d0, tf, tb)
    if err[0] <= TOWARD_TOL_H * h:
        return tangent.rotate(mesh, f0, b0, d0, th)
    try:
        pf, pb, pd = shortest_path(mesh, (int(sf[0]), sb[0]), (int(tf[0]), tb[0])).start_dir
    except ContactEditError:
        return f0, b0, d0
    return np.array([pf]), np.asarray(pb, float)[None], np.asarray(pd, float)[None]


class AEPatch(ContactModel):
    """An Axis-Embedded contact patch on a :class:`SurfaceMesh`."""
    MODEL = MODEL

    @property
    def surface(self):
        return self.mesh

    def __init__(self, mesh, axis, point_axis, point_r, point_theta, name="Patch", pack_error=None,
                 missed=None):
        if not isinstance(mesh, SurfaceMesh):
            raise ContactEditError(f"mesh must be a SurfaceMesh, got {type(mesh).__name__}")
        if not isinstance(axis, Axis):
            raise ContactEditError(f"axis must be an Axis, got {type(axis).__name__}")
        self.mesh = mesh
        self.axis = axis
        self.point_r = args.array("point_r", point_r, (None,)).copy()
        n = len(self.point_r)
        self.point_axis = args.indices("point_axis", point_axis, axis.count, "axis points").reshape(-1).copy()
        self.point_theta = args.array("point_theta", point_theta, (n,)).copy()
        if len(self.point_axis) != n:
            raise ContactEditError(f"point_axis must have {n} entries (one per point), got {len(self.point_axis)}")
        if (self.point_r < 0).any():
            raise ContactEditError("point_r must be >= 0 (geodesic distances)")
        self.pack_error = np.zeros(n) if pack_error is None else args.array("pack_error", pack_error, (n,)).copy()
        self.missed = np.zeros(n, bool) if missed is None else _bools("missed", missed, n)
        self.name = name if isinstance(name, str) else str(name)
        self.pairing = None
        self.hit_boundary = np.zeros(n, bool)
        # bounded work: refuse traces far longer than the mesh before running them
        args.check_trace_lengths(mesh, np.concatenate([[axis.lengths.sum()], self.point_r]),
                                 f"Patch {self.name!r}")

    @property
    def count(self):
        return len(self.point_r)

    def copy(self):
        p = AEPatch(self.mesh, self.axis.copy(), self.point_axis, self.point_r, self.point_theta, self.name,
                    self.pack_error, self.missed)
        p.pairing = None if self.pairing is None else tuple(x.copy() for x in self.pairing)
        return p

    # ------------------------------------------------------------ packing
    @classmethod
    def from_points(cls, mesh, faces, bary, axis=None, name="Patch"):
        """Pack surface points into an AE patch.

        ``axis=None``: default axis between the farthest pair (heat distance);
        ``axis=[(f0, b0), (f1, b1), ...]``: shortest geodesics through them.
        """
        if not isinstance(mesh, SurfaceMesh):
            raise ContactEditError(f"mesh must be a SurfaceMesh, got {type(mesh).__name__}")
        faces, bary = surface_points(mesh, faces, bary)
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
            if isinstance(axis, (str, bytes)) or not hasattr(axis, "__len__"):
                raise ContactEditError(f"axis must be None, an Axis or a list of surface points, got {axis!r}")
            pts = [surface_point(mesh, p, f"axis point {i}") for i, p in enumerate(axis)]
            _check_component(mesh, np.array([f for f, _ in pts] + [faces[0]]))
            ax = axis_through(mesh, pts)
        k, r, th, err, missed = _embed(mesh, ax, faces, bary, local)
        return cls(mesh, ax, k, r, th, name, pack_error=err, missed=missed)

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
        f, b = surface_point(self.mesh, (face, bary))
        f, b = np.array([f]), b[None]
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
        f, b = surface_point(self.mesh, (face, bary))
        f, b = np.array([f]), b[None]
        d = _direction("direction", direction)
        size = float(np.linalg.norm(d))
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
        angle = args.number("angle", angle)
        ax = self.axis
        f, b, d = tangent.rotate(self.mesh, [ax.start_face], ax.start_bary[None], ax.start_dir[None],
                                 np.array([angle]))
        self.axis = ax.copy(start_face=int(f[0]), start_bary=b[0], start_dir=d[0])
        return self

    def bend(self, k, angle):
        """Add ``angle`` radians to the turning angle of axis point k
        (0-based, 1 <= k <= m-2): an isometric-as-possible deformation."""
        if self.axis.count < 3:
            raise ContactEditError("This axis has no intermediate point to bend at (only two axis points)")
        k = args.number("k (an intermediate axis point)", k, lo=1, hi=self.axis.count - 2, integer=True)
        angle = args.number("angle", angle)
        t = self.axis.turning.copy()
        t[k - 1] += angle
        self.axis = self.axis.copy(turning=t)
        return self

    def set_axis(self, a, b):
        """Replace the axis by the shortest geodesic from a to b (two surface
        points) and re-parameterize the contact points on it."""
        faces, bary = self.reconstruct()
        new = AEPatch.from_points(self.mesh, faces, bary, axis=[a, b], name=self.name)
        self.axis, self.point_axis, self.point_r, self.point_theta = (
            new.axis, new.point_axis, new.point_r, new.point_theta)
        self.pack_error, self.missed = new.pack_error, new.missed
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
        radial_scale = args.scale("radial_scale", radial_scale)
        axis_scale = args.scale("axis_scale", axis_scale)
        mirror = args.flag("mirror", mirror)
        # bounded work: refuse before tracing anything
        args.check_trace_lengths(target, np.concatenate([[self.axis.lengths.sum() * axis_scale],
                                                         self.point_r * radial_scale]),
                                 f"Patch {self.name!r} transferred with these scales")
        sf, sb = surface_point(target, start, "start")
        tf, tb = surface_point(target, toward, "toward")
        sf, sb, tf, tb = np.array([sf]), sb[None], np.array([tf]), tb[None]
        h = target.mean_edge_length
        ps, pt = target.positions(sf, sb)[0], target.positions(tf, tb)[0]
        if np.linalg.norm(pt - ps) <= 1e-9 * h:
            raise ContactEditError("Transfer needs two different clicks: start point and direction")
        f0, b0, d0 = _toward_direction(target, sf, sb, tf, tb)
        ax = self.axis.copy(mesh=target, start_face=int(f0[0]), start_bary=b0[0], start_dir=d0[0],
                            lengths=self.axis.lengths * float(axis_scale),
                            turning=-self.axis.turning if mirror else self.axis.turning.copy())
        out = AEPatch(target, ax, self.point_axis, self.point_r * float(radial_scale),
                      -self.point_theta if mirror else self.point_theta, self.name, self.pack_error,
                      self.missed)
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
        if not (isinstance(a, AEPatch) and isinstance(b, AEPatch)):
            raise ContactEditError("Interpolation needs two AE patches")
        t = args.number("t", t, lo=0.0, hi=1.0)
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
            ef, eb, ed, turned = path.at(mesh, t * path.length)
            ef, eb, ed = np.array([ef]), eb[None], ed[None]
            fB, bB, dB = (x[0] for x in tangent.rotate(
                mesh, np.array([path.end_face]),
                np.clip(mesh.barycentric([path.end_face], path.points[-1:]), 0, None), path.end_dir[None],
                psi - path.total_turning))
            delta = tangent.signed_angle(mesh, np.array([fB]), bB[None], dB[None],
                                         np.array([B.start_face]), B.start_dir[None])
            nf, nb, nd = tangent.rotate(mesh, ef, eb, ed, psi - turned + t * delta)
        else:
            delta = tangent.signed_angle(mesh, np.array([A.start_face]), A.start_bary[None], A.start_dir[None],
                                         np.array([B.start_face]), B.start_dir[None])
            nf, nb, nd = tangent.rotate(mesh, [A.start_face], A.start_bary[None], A.start_dir[None], t * delta)
        lerp = lambda x, y: (1 - t) * x + t * y
        dth = (b.point_theta - a.point_theta + np.pi) % (2 * np.pi) - np.pi
        ax = A.copy(start_face=int(nf[0]), start_bary=nb[0], start_dir=nd[0],
                    lengths=lerp(A.lengths, B.lengths), turning=lerp(A.turning, B.turning))
        return AEPatch(mesh, ax, a.point_axis, lerp(a.point_r, b.point_r), a.point_theta + t * dth, a.name,
                       np.maximum(a.pack_error, b.pack_error), a.missed | b.missed)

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
                "pack_error": self.pack_error.tolist(),
                "missed": self.missed.tolist(),
            },
        }
        if self.pairing is not None:
            d["pairing"] = [self.pairing[0].tolist(), self.pairing[1].tolist()]
        return d

    @classmethod
    def from_dict(cls, d, mesh):
        """Rebuild a patch from :meth:`to_dict` output on the same topology."""
        with reading_dict():
            check_dict(d, MODEL, SCHEMA_VERSION, mesh)
            p = d["points"]
            patch = cls(mesh, Axis.from_dict(d["axis"], mesh), p["axis_index"], p["r"], p["theta"],
                        d.get("name", "Patch"), p.get("pack_error"), p.get("missed"))
            patch.pairing = read_pairing(d, patch.count)
        return patch

    def __repr__(self):
        return f"AEPatch({self.name!r}, {self.count} points, {self.axis.count} axis points)"


__all__ = ["AEPatch", "MISS_H", "axis_through", "default_axis_points"]
