# SPDX-License-Identifier: GPL-3.0-or-later
"""Convex decomposition of non-convex objects for the MuJoCo colliders.

MuJoCo collides meshes as their convex hulls, so a mug is simulated with
its cavity and the space inside its handle filled (the default mug: 277 g
as one hull, 115 g from its parts), and the rings of a pair of scissors are
disks.  :func:`convex_parts` splits a mesh into approximately convex parts
with CoACD (Wei et al. 2022, the ``coacd`` package, bundled): each part's
points become one hull collider (``SimObject.parts``).

CoACD is slow (the default mug, 25k faces: ~30 s; the scissors ~7 s), so
the Blender side caches the parts on the object (``operators/sim/scene``,
keyed by :func:`fingerprint`: the mesh in its own frame and the settings),
and the default scene ships with its objects' parts cached.
:func:`needs_decomposition` tells a convex mesh (box, sphere, cylinder:
one hull is exact) from a non-convex one.  Metres, any frame (the parts
are in the frame of the input vertices).  No bpy.
"""
import hashlib

import numpy as np

from ...contact_edit.errors import ContactEditError

THRESHOLD = 0.05          # CoACD's concavity threshold (its default; 0.1: fewer, coarser parts)
MAX_PARTS = 16            # at most this many parts per object
SEED = 0                  # CoACD's random seed: the same parts every run
CONVEX_RATIO = 1.05       # a mesh whose hull is this much larger than itself is non-convex
MODES = ("OFF", "AUTO", "ON")


def mesh_volume(V, F):
    """Volume (m^3) enclosed by the closed triangle mesh (V, F), from the
    signed tetrahedra to the origin (the absolute value: either orientation)."""
    V = np.asarray(V, float)
    a, b, c = (V[np.asarray(F, np.int64)[:, k]] for k in range(3))
    return abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0)


def needs_decomposition(V, F, ratio=CONVEX_RATIO):
    """True when the convex hull of (V, F) is more than ``ratio`` times
    the mesh's own volume (a cup's cavity, a ring's hole, a handle)."""
    from scipy.spatial import ConvexHull
    vol = mesh_volume(V, F)
    try:
        hull = ConvexHull(np.asarray(V, float)).volume
    except Exception:                         # flat or degenerate: nothing to decompose
        return False
    return vol > 0 and hull > ratio * vol


def fingerprint(V, F, threshold=THRESHOLD, max_parts=MAX_PARTS):
    """A hex digest of the mesh (vertices rounded to 0.1 um) and the
    decomposition settings: the key of a cached decomposition."""
    h = hashlib.sha1()
    h.update(np.round(np.asarray(V, float) * 1e7).astype(np.int64).tobytes())
    h.update(np.asarray(F, np.int64).tobytes())
    h.update(f"{float(threshold):.6g}/{int(max_parts)}/{SEED}".encode())
    return h.hexdigest()


def convex_parts(V, F, threshold=THRESHOLD, max_parts=MAX_PARTS):
    """The approximately convex parts of the mesh (V (n, 3), F (m, 3)):
    a list of (k_i, 3) point sets in the frame of V (CoACD with
    ``threshold`` concavity, at most ``max_parts`` parts, seed 0)."""
    try:
        import coacd
    except ImportError:
        raise ContactEditError("Convex decomposition needs the coacd package (bundled with the extension); "
                               "set the MuJoCo panel's Decompose to Off to simulate single hulls") from None
    V = np.ascontiguousarray(V, float)
    F = np.ascontiguousarray(F, np.int64)
    if V.ndim != 2 or V.shape[1] != 3 or len(V) < 4 or F.ndim != 2 or F.shape[1] != 3 or not len(F):
        raise ContactEditError("Convex decomposition needs a triangle mesh with at least 4 vertices")
    if not np.isfinite(V).all():
        raise ContactEditError("Convex decomposition: the mesh has NaN or infinite vertices")
    if not (0.0 < float(threshold) <= 1.0) or int(max_parts) < 1:
        raise ContactEditError(f"Convex decomposition needs 0 < threshold <= 1 and max_parts >= 1, "
                               f"got {threshold!r}, {max_parts!r}")
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(V, F), threshold=float(threshold), max_convex_hull=int(max_parts),
                            seed=SEED)
    out = [np.asarray(p[0], float).reshape(-1, 3) for p in parts]
    out = [p for p in out if len(p) >= 4]
    if not out:
        raise ContactEditError("Convex decomposition found no solid part in the mesh")
    return out


def pack(parts):
    """(counts (P,) int, points (sum k_i * 3,) float) of a part list: the
    flat form an ID property stores."""
    return [int(len(p)) for p in parts], np.concatenate([np.asarray(p, float).ravel() for p in parts])


def unpack(counts, points):
    """The part list of :func:`pack`'s output."""
    P = np.asarray(points, float).reshape(-1)
    ends = np.cumsum(np.asarray(counts, np.int64))
    if len(ends) == 0 or len(P) % 3 or ends[-1] != len(P) // 3:
        raise ContactEditError("The cached convex decomposition is damaged; it will be computed again")
    return np.split(P.reshape(-1, 3), ends[:-1])
