# SPDX-License-Identifier: GPL-3.0-or-later
"""Surface points as one value: ``faces (k,)`` int64 + ``bary (k, 3)`` float64.

:class:`SurfacePoints` drops in wherever ``(faces, bary)`` tuples travel
(``faces, bary = points`` unpacks it) and evaluates on raw arrays, so a caller
can read positions and normals on the *posed* vertex positions of a skinned
mesh with its rest triangulation.
"""
from dataclasses import dataclass

import numpy as np

from .errors import ContactEditError


def _faces_array(faces):
    try:
        a = np.asarray(faces)
    except (TypeError, ValueError) as exc:
        raise ContactEditError(f"Surface point faces are not numeric: {exc}") from None
    if a.ndim != 1:
        raise ContactEditError(f"Surface point faces must have shape (k,), got {a.shape}")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        raise ContactEditError(f"Surface point faces must be integers, got {a.dtype}")
    a = a.astype(np.int64)
    if a.size and a.min() < 0:
        raise ContactEditError(f"Surface point on face {int(a.min())}: face indices are >= 0")
    return a


def _bary_array(bary, k):
    try:
        b = np.asarray(bary, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ContactEditError(f"Barycentric coordinates are not numeric: {exc}") from None
    if b.size == 0 and k == 0:
        b = b.reshape(0, 3)
    if b.shape != (k, 3):
        raise ContactEditError(f"Barycentric coordinates must have shape ({k}, 3), got {b.shape}")
    if not np.isfinite(b).all():
        raise ContactEditError("Barycentric coordinates contain NaN or inf")
    if k and (b.min() < -1e-6 or np.abs(b.sum(axis=1) - 1.0).max() > 1e-6):
        raise ContactEditError("Barycentric coordinates must be >= 0 and sum to 1")
    return b


def _raw_mesh(V, F):
    if F is None:                  # a SurfaceMesh (or anything with .V and .F)
        if not (hasattr(V, "V") and hasattr(V, "F")):
            raise ContactEditError(f"Need a SurfaceMesh or vertices and triangles (V, F), got "
                                   f"{type(V).__name__}")
        V, F = V.V, V.F
    try:
        V = np.asarray(V, float)
        F = np.asarray(F)
    except (TypeError, ValueError):
        raise ContactEditError("Vertices and triangles must be numeric arrays") from None
    if F.size and not np.issubdtype(F.dtype, np.integer):
        raise ContactEditError(f"Triangles must be integer vertex indices, got {F.dtype}")
    F = F.astype(np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or F.ndim != 2 or F.shape[1] != 3:
        raise ContactEditError(f"Need vertices (n, 3) and triangles (m, 3), got {V.shape} and {F.shape}")
    if F.size and (F.min() < 0 or F.max() >= len(V)):
        raise ContactEditError(f"Triangles refer to vertices outside 0..{len(V) - 1}")
    return V, F


@dataclass(frozen=True, eq=False)
class SurfacePoints:
    """k points on a triangle mesh: face index and barycentric coordinates.

    The arrays are read-only copies.  ``len(sp)`` is k; ``faces, bary = sp``
    unpacks; ``sp[i]`` is ``(face, bary (3,))``; ``sp[mask]``, ``sp[idx]`` and
    ``sp[a:b]`` are SurfacePoints.
    """
    faces: np.ndarray
    bary: np.ndarray

    def __post_init__(self):
        faces = _faces_array(self.faces).copy()
        bary = _bary_array(self.bary, len(faces)).copy()
        faces.setflags(write=False)
        bary.setflags(write=False)
        object.__setattr__(self, "faces", faces)
        object.__setattr__(self, "bary", bary)

    @classmethod
    def empty(cls):
        return cls(np.zeros(0, np.int64), np.zeros((0, 3)))

    def __len__(self):
        return len(self.faces)

    def __iter__(self):
        """Unpacking as the (faces, bary) pair it replaces."""
        yield self.faces
        yield self.bary

    def __getitem__(self, i):
        if isinstance(i, (int, np.integer)):
            k = len(self.faces)
            if not -k <= i < k:
                raise IndexError(f"surface point {i} out of range for {k} points")
            return int(self.faces[i]), self.bary[i].copy()
        return SurfacePoints(self.faces[i], self.bary[i])

    def __repr__(self):
        return f"SurfacePoints({len(self)} points)"

    def _check_faces(self, F):
        if len(self.faces) and self.faces.max() >= len(F):
            raise ContactEditError(f"Surface point on face {int(self.faces.max())}, "
                                   f"but the mesh has {len(F)} faces")

    def positions(self, V, F=None):
        """Positions (k, 3): the bary-weighted corners V[F[faces]].  ``V`` may be
        posed positions of the mesh these points were made on (same F)."""
        V, F = _raw_mesh(V, F)
        self._check_faces(F)
        return np.einsum("ki,kij->kj", self.bary, V[F[self.faces]])

    def normals(self, V, F=None):
        """Unit face normals (k, 3) of the triangles the points lie on, for the
        positions ``V`` (zero for a triangle collapsed to zero area)."""
        V, F = _raw_mesh(V, F)
        self._check_faces(F)
        T = V[F[self.faces]]
        n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
        ln = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(ln > 0, ln, 1.0)
