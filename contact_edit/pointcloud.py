# SPDX-License-Identifier: GPL-3.0-or-later
"""Point clouds as surfaces for the SPE model (thesis 4.3, Fig. 4.7).

A surface point on a :class:`PointCloud` is a point index.  Logmaps and
vector transport come from potpourri3d's point-cloud heat solver (Sharp &
Crane 2020), run on a local sub-cloud (a KD-tree ball) so large clouds never
factor a global system.  Units: the cloud's.
"""
import hashlib

import numpy as np
from scipy.spatial import cKDTree

from . import args
from .errors import ContactEditError


class PointCloud:
    """Points P (n, 3) sampling a surface; ``spacing`` = median distance to
    the nearest neighbour (the cloud's "h")."""

    def __init__(self, P):
        if isinstance(P, PointCloud):
            raise ContactEditError("PointCloud() takes positions (n, 3), got a PointCloud: use it as it is")
        try:
            P = np.asarray(P, dtype=np.float64)
        except (TypeError, ValueError):
            raise ContactEditError(f"A point cloud needs an (n, 3) array of positions, got "
                                   f"{type(P).__name__}") from None
        if P.ndim != 2 or P.shape[1] != 3:
            raise ContactEditError(f"A point cloud needs an (n, 3) array of positions, got shape {P.shape}")
        if len(P) < 8:
            raise ContactEditError("A point cloud needs at least 8 points")
        if not np.isfinite(P).all():
            bad = int(np.flatnonzero(~np.isfinite(P).all(axis=1))[0])
            raise ContactEditError(f"Point {bad} of the cloud has NaN or infinite coordinates")
        self.P = P
        self.P.flags.writeable = False
        self.tree = cKDTree(P)
        d, _ = self.tree.query(P, k=2)
        if (d[:, 1] <= 0).any():
            dup = int(np.flatnonzero(d[:, 1] <= 0)[0])
            raise ContactEditError(f"Point {dup} of the cloud is duplicated; remove duplicates first")
        self.spacing = float(np.median(d[:, 1]))
        self._solvers = {}

    @classmethod
    def from_mesh(cls, V, F=None):
        """The vertices of a (possibly non-manifold, disconnected) mesh as a
        cloud: SPE works on scans that SurfaceMesh refuses (Fig. 4.7 a).
        Duplicate vertices are merged; ``F`` is not used (only checked)."""
        V = args.array("V", V, (None, 3), finite=False)      # non-finite: refused by __init__, naming the point
        if F is not None:
            F = np.asarray(F)
            if F.ndim != 2 or F.size and not np.issubdtype(F.dtype, np.integer):
                raise ContactEditError(f"F must be integer faces (m, k), got {F.dtype} of shape {F.shape}")
        _, first = np.unique(np.round(V, 12), axis=0, return_index=True)
        return cls(V[np.sort(first)])

    @property
    def n_points(self):
        return len(self.P)

    @property
    def fingerprint(self):
        h = hashlib.sha1(np.ascontiguousarray(np.round(self.P, 9)).tobytes()).hexdigest()[:16]
        return f"cloud-{self.n_points}-{h}"

    def check_points(self, indices):
        """Point indices (k,) int64 in 0..n-1; negative (wrapping), fractional
        or boolean indices are refused."""
        if isinstance(indices, tuple) and len(indices) == 2:
            raise ContactEditError("Points on a point cloud are point indices, not (faces, bary): "
                                   "this patch lives on a PointCloud")
        return args.indices("point indices", indices, self.n_points, "cloud points").reshape(-1)

    def positions(self, indices):
        return self.P[self.check_points(indices)]

    def local(self, center, radius):
        """(indices, PointCloudHeatSolver) of the sub-cloud within ``radius``
        of point ``center`` (cached)."""
        center = int(args.indices("center", center, self.n_points, "cloud points").reshape(-1)[0]) \
            if np.ndim(center) == 0 else self.check_points(center)[0]
        radius = args.positive("radius", radius)
        key = (int(center), round(float(radius) / self.spacing, 1))
        hit = self._solvers.get(key)
        if hit is None:
            import potpourri3d as pp3d
            idx = np.asarray(self.tree.query_ball_point(self.P[int(center)], float(radius)), np.int64)
            idx.sort()
            if len(idx) < 8:
                raise ContactEditError("Too few cloud points around the patch origin")
            hit = (idx, pp3d.PointCloudHeatSolver(np.ascontiguousarray(self.P[idx])))
            if len(self._solvers) > 8:
                self._solvers.clear()
            self._solvers[key] = hit
        return hit

    def __repr__(self):
        return f"PointCloud({self.n_points} points, spacing {self.spacing:.3g})"
