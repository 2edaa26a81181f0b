# SPDX-License-Identifier: GPL-3.0-or-later
"""The AE model's axis: a start point, its direction, segment lengths and
turning angles (thesis 4.4.1).  Points a_2..a_m are derived by walking.

Lengths are geodesic (mesh units); turning angles phi_2..phi_{m-1} in radians,
CCW about the surface normal, 0 = continue straight.  Runs of zero turning
angles are walked with a single trace (20 chained traces equal one long trace
to ~1e-12 h), so a straight default axis costs one potpourri3d call.
"""
from dataclasses import dataclass

import numpy as np

from . import args, tangent
from .errors import ContactEditError
from .pointargs import direction, surface_point
from .geodesics import trace

STRAIGHT_EPS = 1e-9      # |phi| below this is stored as exactly 0 (straight)


@dataclass
class AxisState:
    """Walked axis: per axis point its surface point and reference direction
    (outgoing; incoming for the last point), all traceable."""
    faces: np.ndarray
    bary: np.ndarray
    dirs: np.ndarray
    hit_boundary: bool

    @property
    def count(self):
        return len(self.faces)


class Axis:
    """Axis of an AE patch on ``mesh``; ``start`` = (face, bary, dir)."""

    def __init__(self, mesh, start_face, start_bary, start_dir, lengths, turning):
        self.mesh = mesh
        f, b = surface_point(mesh, (start_face, start_bary), "axis start")
        d = direction("axis start direction", start_dir).reshape(1, 3)
        self.start_face, self.start_bary, self.start_dir = (
            x[0] for x in tangent.project_direction(mesh, np.array([f]), b[None], d))
        self.lengths = args.array("axis lengths", lengths, (None,)).copy()
        self.turning = args.array("axis turning angles", turning, (None,)).copy()
        if len(self.turning) != max(len(self.lengths) - 1, 0):
            raise ContactEditError("An axis needs one turning angle per intermediate point")
        if len(self.lengths) == 0:
            raise ContactEditError("An axis needs at least two points")
        if not (np.isfinite(self.lengths).all() and np.isfinite(self.turning).all()):
            raise ContactEditError("Axis lengths and angles must be finite numbers")
        if (self.lengths < 0).any():
            raise ContactEditError("Axis segment lengths must be positive")
        args.check_trace_lengths(mesh, [self.lengths.sum()], "The axis")

    @property
    def count(self):
        return len(self.lengths) + 1

    def copy(self, **kw):
        ax = Axis.__new__(Axis)
        ax.__dict__.update(self.__dict__)
        ax.lengths = self.lengths.copy()
        ax.turning = self.turning.copy()
        for k, v in kw.items():
            setattr(ax, k, v)
        return ax

    # ------------------------------------------------------------ build
    @classmethod
    def from_polyline(cls, mesh, points, seg_faces, joints=()):
        """Axis from a traced polyline (points on edge crossings, one face per
        segment).  Segments shorter than 1e-6 h are merged.  Turning angles are
        measured at every interior point; those at indices not in ``joints``
        (straight crossings of one geodesic) are snapped to exactly 0 when
        below STRAIGHT_EPS."""
        h = mesh.mean_edge_length
        points = np.asarray(points, float)
        seg_faces = np.asarray(seg_faces, np.int64)
        seg = np.diff(points, axis=0)
        L = np.linalg.norm(seg, axis=1)
        keep = np.flatnonzero(L > 1e-6 * h)
        if not len(keep):
            raise ContactEditError("The axis is too short: pick two points farther apart")
        pts = np.vstack([points[keep], points[keep[-1] + 1]])
        faces = seg_faces[keep]
        L = L[keep]
        dirs = seg[keep] / L[:, None]
        bary = np.clip(mesh.barycentric(faces, pts[:-1]), 0, None)
        bary /= bary.sum(axis=1, keepdims=True)
        # turning angle at interior point i: incoming (segment i-1) -> outgoing (segment i)
        phi = np.zeros(len(L) - 1)
        if len(phi):
            fin = faces[:-1]
            bin_ = np.clip(mesh.barycentric(fin, pts[1:-1]), 0, None)
            bin_ /= bin_.sum(axis=1, keepdims=True)
            phi = tangent.signed_angle(mesh, fin, bin_, dirs[:-1], faces[1:], dirs[1:])
        jset = set(int(j) for j in joints)
        for i in range(len(phi)):
            if abs(phi[i]) < STRAIGHT_EPS and (i + 1) not in jset:
                phi[i] = 0.0
        return cls(mesh, faces[0], bary[0], dirs[0], L, phi)

    # ------------------------------------------------------------ walking
    def walk(self, axis_scale=1.0, mirror=False, mesh=None):
        """Derive all axis points.  ``axis_scale`` multiplies every segment
        (lambda_a), ``mirror`` negates the turning angles (a reflection)."""
        mesh = self.mesh if mesh is None else mesh
        axis_scale = args.scale("axis_scale", axis_scale)
        args.check_trace_lengths(mesh, [self.lengths.sum() * axis_scale], "The axis")
        m = self.count
        L = self.lengths * float(axis_scale)
        phi = -self.turning if mirror else self.turning
        faces = np.empty(m, np.int64)
        bary = np.empty((m, 3))
        dirs = np.empty((m, 3))
        faces[0], bary[0], dirs[0] = self.start_face, self.start_bary, self.start_dir
        hit = False
        breaks = [0] + [i + 1 for i in np.flatnonzero(phi != 0.0)] + [m - 1]
        breaks = sorted(set(breaks))
        h = mesh.mean_edge_length
        for s, e in zip(breaks[:-1], breaks[1:]):
            total = float(L[s:e].sum())
            res = trace(mesh, faces[s:s + 1], bary[s:s + 1], dirs[s:s + 1], [total], paths=True)
            hit |= bool(res.hit_boundary[0])
            if e - s > 1:
                pts, segf = res.paths[0]
                self._place(mesh, pts, segf, np.cumsum(L[s:e - 1]), faces, bary, dirs, s + 1, h)
            faces[e], bary[e], dirs[e] = res.faces[0], res.bary[0], res.dirs[0]
            if e < m - 1:
                f2, b2, d2 = tangent.rotate(mesh, faces[e:e + 1], bary[e:e + 1], dirs[e:e + 1],
                                            np.array([phi[e - 1]]))
                faces[e], bary[e], dirs[e] = f2[0], b2[0], d2[0]
        return AxisState(faces, bary, dirs, hit)

    @staticmethod
    def _place(mesh, pts, segf, cum, faces, bary, dirs, first, h):
        """Axis points at arc lengths ``cum`` along a traced polyline."""
        seg = np.diff(pts, axis=0)
        sl = np.linalg.norm(seg, axis=1)
        good = np.flatnonzero(sl > 1e-9 * h)
        if not len(good):
            good = np.array([0])
        starts = np.concatenate([[0.0], np.cumsum(sl)])[:-1]
        gs = starts[good]
        j = np.clip(np.searchsorted(gs, cum, side="right") - 1, 0, len(good) - 1)
        si = good[j]
        u = seg[si] / np.maximum(sl[si], 1e-300)[:, None]
        t = np.clip(cum - starts[si], 0.0, sl[si])
        x = pts[si] + t[:, None] * u
        f = segf[si]
        b = np.clip(mesh.barycentric(f, x), 0, None)
        b /= b.sum(axis=1, keepdims=True)
        n = len(cum)
        faces[first:first + n] = f
        bary[first:first + n] = b
        dirs[first:first + n] = u

    # ------------------------------------------------------------ persistence
    def to_dict(self):
        return {
            "start_face": int(self.start_face),
            "start_bary": [float(x) for x in self.start_bary],
            "start_angle": self._start_angle(),
            "lengths": [float(x) for x in self.lengths],
            "turning": [float(x) for x in self.turning],
        }

    def _start_angle(self):
        """a_1's direction as an angle in its face's frame; the angle an axis
        was read with while its start is unchanged (angle -> direction ->
        angle can drift by an ulp, and a stored axis must write back bit-exact)."""
        read = self.__dict__.get("_read_start")
        if read is not None and read[0] == self.start_face and np.array_equal(read[1], self.start_dir):
            return read[2]
        return float(tangent.face_angle(self.mesh, [self.start_face], self.start_dir[None])[0])

    @classmethod
    def from_dict(cls, d, mesh):
        f = int(d["start_face"])
        angle = float(d["start_angle"])
        direction = tangent.face_direction(mesh, [f], [angle])[0]
        ax = cls(mesh, f, d["start_bary"], direction, d["lengths"], d["turning"])
        ax._read_start = (ax.start_face, ax.start_dir.copy(), angle)
        return ax
