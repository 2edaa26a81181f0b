# SPDX-License-Identifier: GPL-3.0-or-later
"""Checks for surface-point arguments (face index + barycentric coordinates)
on a :class:`SurfaceMesh`, built on :mod:`.args`: faces must be integral
indices in range (no wrapping of -1, no truncating of 0.7), barycentric
coordinates finite, of shape (3,) / (k, 3), >= 0 and summing to 1."""
import numpy as np

from . import args
from .errors import ContactEditError


def surface_points(mesh, faces, bary, name="points"):
    """(faces (k,) int64, bary (k,3)) validated on ``mesh``."""
    f = args.indices(f"{name} faces", faces, mesh.n_faces, "mesh faces").reshape(-1)
    b = np.asarray(args.array(f"{name} barycentric coordinates", np.atleast_2d(bary), (len(f), 3)))
    return mesh.check_points(f, b)


def surface_point(mesh, point, name="point"):
    """One surface point ``(face, bary)`` -> (face int, bary (3,))."""
    if isinstance(point, (str, bytes)) or not hasattr(point, "__len__") or len(point) != 2:
        raise ContactEditError(f"{name} must be a surface point (face, barycentric coordinates), "
                               f"got {args._fmt(point)}")
    face, bary = point
    if np.ndim(face) != 0:
        raise ContactEditError(f"{name} face must be one face index, got {args._fmt(face)}")
    b = args.array(f"{name} barycentric coordinates", bary, (3,))
    f, b = surface_points(mesh, [face], b[None], name)
    return int(f[0]), b[0]


def direction(name, value):
    """A finite, non-zero 3D vector (float64 (3,))."""
    try:
        d = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        d = None
    if d is None or d.shape != (3,) or not np.isfinite(d).all() or not np.linalg.norm(d) > 0:
        raise ContactEditError(f"{name} must be a finite, non-zero 3D vector, got {args._fmt(value)}")
    return d
