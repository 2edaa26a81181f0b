# SPDX-License-Identifier: GPL-3.0-or-later
"""Multi-part rigid hands (robot hands, rigid human-hand approximations).

Such hands are disconnected rigid parts, one per bone, so contact patches
live on a *manifold wrapper* around them (a voxel remesh of the joined
parts, thesis 5.4.1).  Every wrapper point is bound to the closest point of
the nearest part and moves rigidly with that part's bone:
:class:`RigidPartsRig` is a :class:`~.rig.Rig` whose skin is the wrapper and
whose binding snaps points onto the parts.  World space, scene units.
"""
import numpy as np

from ..contact_edit.errors import ContactEditError
from .rig import Binding, Rig, _check_points


class Part:
    """One rigid part: rest-pose world (V, F) and the index of its bone."""

    def __init__(self, V, F, bone):
        import igl
        self.V = np.ascontiguousarray(V, float)
        self.F = np.ascontiguousarray(F, np.int64)
        self.bone = int(bone)
        if len(self.F) == 0:
            raise ContactEditError("A rigid part has no faces")
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)
        e1 = self.V[self.F[:, 1]] - self.V[self.F[:, 0]]
        e2 = self.V[self.F[:, 2]] - self.V[self.F[:, 0]]
        n = np.cross(e1, e2)
        self.face_normals = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)

    def closest(self, P):
        d2, f, C = self.tree.squared_distance(self.V, self.F, np.ascontiguousarray(P, float))
        return d2, f.astype(np.int64), C


def bind_to_parts(P, parts):
    """For world points P (k,3): (bone (k,), closest part point (k,3), part
    normal (k,3), distance (k,)) of the nearest part."""
    P = np.atleast_2d(np.asarray(P, float))
    best = np.full(len(P), np.inf)
    bone = np.zeros(len(P), np.int64)
    X = np.zeros_like(P)
    N = np.zeros_like(P)
    for part in parts:
        d2, f, C = part.closest(P)
        better = d2 < best
        best[better] = d2[better]
        bone[better] = part.bone
        X[better] = C[better]
        N[better] = part.face_normals[f[better]]
    return bone, X, N, np.sqrt(best)


class RigidPartsRig(Rig):
    """A rig whose skin is the wrapper (V, F) and whose points ride on parts.

    Constructed like :class:`Rig` but with ``wrapper_V``/``wrapper_F`` and
    ``parts`` instead of skin arrays and weights; ``binding(faces, bary)``
    takes surface points of the wrapper."""

    def __init__(self, names, parent, rest, order, loc0, rot0, scale0, dofs, lower, upper,
                 rest_theta, arm_world, wrapper_V, wrapper_F, parts):
        if not parts:
            raise ContactEditError("A rigid-parts rig needs at least one part")
        self.parts = list(parts)
        self.wrapper_V = np.asarray(wrapper_V, float)
        bone, X, N, self.bind_distance = bind_to_parts(self.wrapper_V, self.parts)
        W = np.zeros((len(X), len(names)))
        W[np.arange(len(X)), bone] = 1.0
        super().__init__(names, parent, rest, order, loc0, rot0, scale0, dofs, lower, upper,
                         rest_theta, arm_world, X, N, W, faces=wrapper_F)

    def binding(self, faces, bary):
        faces, bary = _check_points(faces, bary, len(self.faces), "wrapper")
        P = np.einsum("nc,ncd->nd", bary, self.wrapper_V[self.faces[faces]])
        bone, X, N, _ = bind_to_parts(P, self.parts)
        W = np.zeros((len(P), len(self.names)))
        W[np.arange(len(P)), bone] = 1.0
        return Binding(X, N, W)
