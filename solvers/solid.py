# SPDX-License-Identifier: GPL-3.0-or-later
"""What a hand must stay out of: solids with a penetration depth.

:class:`Solid` is a closed triangle mesh (world, metres) with optional
convex fills (:class:`Hull`, or anything with ``depth`` and
``transformed``: a cup's cavity, so a hand through its thin wall counts as
inside); ``depth(P)`` gives per point the penetration depth (m, > 0
inside) and the unit outward direction of the nearest way out, from a
libigl AABB built once.  The grasp solver's intersection term
(``solvers.grasp``, weight ``intersection``) and the source-motion
generator (``assets.motion.push_out``) use it.  No bpy.
"""
import numpy as np


class Hull:
    """A convex fill: the convex hull of points (k,3); ``depth`` as
    :meth:`Solid.depth` (exact inside, a lower bound of the distance out)."""

    def __init__(self, points=None, planes=None):
        from scipy.spatial import ConvexHull
        self.planes = ConvexHull(np.asarray(points, float)).equations if planes is None else planes

    def transformed(self, M):
        R, t = np.asarray(M, float)[:3, :3], np.asarray(M, float)[:3, 3]
        n = self.planes[:, :3] @ R.T
        return Hull(planes=np.column_stack([n, self.planes[:, 3] - n @ t]))

    def depth(self, Q):
        s = Q @ self.planes[:, :3].T + self.planes[:, 3]            # n.x + b <= 0 inside
        j = np.argmax(s, axis=1)
        return -s[np.arange(len(Q)), j], self.planes[j, :3]


class Solid:
    """What the hand must stay out of (world, metres): a closed triangle
    mesh ``V`` (n,3), ``F`` (m,3) (inside: the closest face's back side) and optional convex ``fills`` (lists of
    points whose convex hulls are solid too: a cup's cavity, so a hand that
    went through its thin wall counts as inside, not as out again).

    :meth:`depth` gives per point the penetration depth (m; > 0 inside,
    < 0 outside: minus the distance, a lower bound of it for the fills)
    and the unit outward direction of the nearest way out."""

    def __init__(self, V, F, fills=()):
        self._set(V, F, [f if hasattr(f, "depth") else Hull(f) for f in fills])

    def _set(self, V, F, planes):
        import igl
        self.V = np.ascontiguousarray(V, float)
        self.F = np.ascontiguousarray(F, np.int64)
        self.planes = planes
        self.lo, self.hi = self.V.min(axis=0), self.V.max(axis=0)
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)
        T = self.V[self.F]
        self.face_normals = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])

    def transformed(self, M):
        """The solid moved by the world rigid transform ``M`` (4,4)."""
        R, t = np.asarray(M, float)[:3, :3], np.asarray(M, float)[:3, 3]
        out = Solid.__new__(Solid)
        out._set(self.V @ R.T + t, self.F, [f.transformed(M) for f in self.planes])
        return out

    def with_fill(self, points):
        """This solid with the convex hull of ``points`` (k,3) solid too."""
        out = Solid.__new__(Solid)
        out.__dict__.update(self.__dict__)
        out.planes = self.planes + [Hull(points)]
        return out

    def depth(self, P, band=0.02):
        """(depth (k,), outward unit normals (k,3)) of the points P (k,3);
        points more than ``band`` m outside the bounding box get -band."""
        P = np.asarray(P, float)
        depth, normal = np.full(len(P), -band), np.zeros((len(P), 3))
        near = np.flatnonzero(((P >= self.lo - band) & (P <= self.hi + band)).all(axis=1))
        if not len(near):
            return depth, normal
        Q = np.ascontiguousarray(P[near])
        d2, face, C = self.tree.squared_distance(self.V, self.F, Q)
        behind = ((Q - C) * self.face_normals[face]).sum(axis=1) < 0          # the closest face's side
        S = np.sqrt(d2) * np.where(behind, -1.0, 1.0)
        d = -S
        u = (Q - C) * np.sign(S)[:, None]
        for fill in self.planes:
            dh, uh = fill.depth(Q)
            take = dh > d
            d[take], u[take] = dh[take], uh[take]
        depth[near] = d
        normal[near] = u / np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-12)
        return depth, normal
