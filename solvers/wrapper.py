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
        self.V = np.ascontiguousarray(V, float)
        self.F = np.ascontiguousarray(F, np.int64)
        self.bone = int(bone)
        if len(self.F) == 0:
            raise ContactEditError("A rigid part has no faces")
        self.face_normals = _face_normals(self.V, self.F)
        self._tree = None

    @property
    def tree(self):
        """libigl AABB of this part alone (built on first use)."""
        if self._tree is None:
            import igl
            self._tree = igl.AABB()
            self._tree.init(self.V, self.F)
        return self._tree

    def closest(self, P):
        d2, f, C = self.tree.squared_distance(self.V, self.F, np.ascontiguousarray(P, float))
        return d2, f.astype(np.int64), C


def _face_normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)


class PartsTree:
    """All parts in one libigl AABB tree (one closest-point query for every
    part instead of one per part): the parts' faces concatenated, with the
    bone and unit normal of each face.  World space, scene units."""

    def __init__(self, parts):
        import igl
        parts = list(parts)
        if not parts:
            raise ContactEditError("A rigid-parts rig needs at least one part")
        offs = np.cumsum([0] + [len(p.V) for p in parts])
        self.V = np.ascontiguousarray(np.vstack([p.V for p in parts]))
        self.F = np.ascontiguousarray(np.vstack([p.F + o for p, o in zip(parts, offs[:-1])]), np.int64)
        self.face_bone = np.concatenate([np.full(len(p.F), p.bone, np.int64) for p in parts])
        self.face_normals = np.vstack([p.face_normals for p in parts])
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)

    def closest(self, P):
        """(bone (k,), closest part point (k, 3), part normal (k, 3),
        distance (k,)) of world points P (k, 3)."""
        P = np.ascontiguousarray(np.atleast_2d(np.asarray(P, float)))
        d2, f, C = self.tree.squared_distance(self.V, self.F, P)
        f = f.astype(np.int64)
        return self.face_bone[f], np.asarray(C, float), self.face_normals[f], np.sqrt(np.maximum(d2, 0.0))


def bind_to_parts(P, parts):
    """For world points P (k,3): (bone (k,), closest part point (k,3), part
    normal (k,3), distance (k,)) of the nearest part (``parts``: a list of
    :class:`Part` or a prebuilt :class:`PartsTree`)."""
    tree = parts if isinstance(parts, PartsTree) else PartsTree(parts)
    return tree.closest(P)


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
        self.parts_tree = PartsTree(self.parts)
        self.wrapper_V = np.asarray(wrapper_V, float)
        bone, X, N, self.bind_distance = bind_to_parts(self.wrapper_V, self.parts_tree)
        W = np.zeros((len(X), len(names)))
        W[np.arange(len(X)), bone] = 1.0
        super().__init__(names, parent, rest, order, loc0, rot0, scale0, dofs, lower, upper,
                         rest_theta, arm_world, X, N, W, faces=wrapper_F)

    def binding(self, faces, bary):
        faces, bary = _check_points(faces, bary, len(self.faces), "wrapper")
        P = np.einsum("nc,ncd->nd", bary, self.wrapper_V[self.faces[faces]])
        bone, X, N, _ = bind_to_parts(P, self.parts_tree)
        W = np.zeros((len(P), len(self.names)))
        W[np.arange(len(P)), bone] = 1.0
        return Binding(X, N, W)
