# SPDX-License-Identifier: GPL-3.0-or-later
"""Default demo geometry, generated procedurally (numpy + trimesh, no bpy).

Units are metres.  ``finger()`` is a finger-like capsule along +Y with a
slightly flattened pad facing -Z; ``ball()`` a sphere the finger touches.
Both are watertight, manifold and consistently oriented (SurfaceMesh-valid).
"""
import numpy as np


def finger(length=0.07, radius=0.009, subdivisions=5):
    """Finger-like capsule: tip at +Y, pad toward -Z; about 20k faces."""
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=subdivisions)
    V = np.asarray(m.vertices, float).copy()
    F = np.asarray(m.faces, np.int64)
    half = 0.5 * length - radius
    # stretch the sphere into a capsule: the band |y| < 0.3 becomes the shaft
    y = V[:, 1]
    s = np.clip(y / 0.3, -1, 1)
    body = np.where(np.abs(y) <= 0.3, s * half, np.sign(y) * half + (y - np.sign(y) * 0.3) * radius / 0.7)
    P = np.column_stack([V[:, 0] * radius, body, V[:, 2] * radius])
    # flatten the pad a little and taper toward the tip
    P[:, 2] = np.where(P[:, 2] < 0, 0.85 * P[:, 2], P[:, 2])
    taper = 1.0 - 0.12 * (P[:, 1] + half) / (2 * half + radius)
    P[:, 0] *= taper
    P[:, 2] *= taper
    return P, F


def ball(radius=0.035, subdivisions=5):
    import trimesh
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
