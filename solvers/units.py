# SPDX-License-Identifier: GPL-3.0-or-later
"""Linear blend skinning over *deform units* driven by control DOFs: the
forward model of production rigs (Rigify and other constraint-driven rigs).

A deform unit is a deforming bone, or one joint of a B-Bone (a B-Bone with s
segments has s + 1 joints; Blender blends the two joints around a vertex's
position along the rest bone).  A skin point is
``P = sum_u W_u (L_u X + t_u)`` with rest-only weights ``W`` (n, U) and the
world-space unit matrices ``K_u = [L_u | t_u]`` (U, 4, 4), which a *pose
model* gives as a function of the control DOFs theta:

* ``model.matrices(theta)`` -> K (U, 4, 4);
* ``model.derivatives(theta)`` -> dK/dtheta (D, U, 4, 4).

The model can be numpy kinematics or Blender measured through the depsgraph
(``operators.bridge.controls``); this module does not care.  :class:`UnitRig`
offers what the grasp solver uses of :class:`~.rig.Rig` (``binding``,
``skin``, ``skin_vjp``, ``jacobians`` ...).  World space, scene units;
theta holds radians for rotations and scene units for locations.
"""
import numpy as np

from ..contact_edit.errors import ContactEditError
from .binding import SkinnedRig, unit_normal_jacobian


def joint_weights(y_over_length, segments):
    """Blender's B-Bone joint blend for vertices at relative position
    ``y / bone length`` along the rest bone (its 'Straight' mapping): index
    of the first joint (n,) and the weight of the next one (n,)."""
    pre = np.asarray(y_over_length, float) * segments
    k = np.clip(np.floor(pre).astype(np.int64), 0, segments - 1)
    return k, np.clip(pre - k, 0.0, 1.0)


class UnitRig(SkinnedRig):
    """An LBS skin over deform units posed by control DOFs.

    Parameters: ``names`` control bone names, ``dofs`` (list of
    :class:`~.rig.Dof`, ``bone`` indexing ``names``), ``lower``/``upper``/
    ``rest_theta`` (D,), ``model`` (see the module docstring), rest skin
    ``X``/``N`` (V, 3) world space, ``weights`` (V, U) per unit (rows summing
    to 1; use :func:`normalize_weights`), ``faces`` (m, 3) of the skin.
    """

    def __init__(self, names, dofs, lower, upper, rest_theta, model, X, N, weights, faces=None,
                 unit_names=None, loc0=None, rot0=None, unit_bones=None):
        self.names = list(names)
        B = len(self.names)
        self.loc0 = np.zeros((B, 3)) if loc0 is None else np.asarray(loc0, float).copy()
        self.rot0 = np.zeros((B, 3)) if rot0 is None else np.asarray(rot0, float).copy()
        self.scale0 = np.ones((B, 3))
        self.dofs = list(dofs)
        self.D = len(self.dofs)
        self.lower = np.asarray(lower, float).copy()
        self.upper = np.asarray(upper, float).copy()
        self.rest_theta = np.asarray(rest_theta, float).copy()
        for a, what in ((self.lower, "lower bounds"), (self.upper, "upper bounds"),
                        (self.rest_theta, "rest pose")):
            if a.shape != (self.D,):
                raise ContactEditError(f"The {what} need one value per DOF ({self.D}), got {a.shape}")
        self.model = model
        self.X = np.asarray(X, float)
        self.N = np.asarray(N, float)
        self.W = np.asarray(weights, float)
        if self.W.shape[0] != len(self.X):
            raise ContactEditError("Skin weights must have one row per vertex")
        self.unit_names = list(unit_names) if unit_names is not None else None
        # the deform bone of each unit (B-Bone joints share their bone)
        ub = list(unit_bones) if unit_bones is not None else [str(u) for u in range(self.W.shape[1])]
        self.deform_names = list(dict.fromkeys(ub))
        self._unit_bone = np.array([self.deform_names.index(b) for b in ub], np.int64)
        self.faces = None if faces is None else np.asarray(faces, np.int64)

    def dominant_bone(self):
        """Index into ``deform_names`` of the deform bone with the largest
        weight (its joints summed), per skin vertex."""
        per_bone = np.zeros((len(self.W), len(self.deform_names)))
        np.add.at(per_bone.T, self._unit_bone, self.W.T)
        return np.argmax(per_bone, axis=1)

    # ------------------------------------------------------------ skinning
    @staticmethod
    def _apply(bnd, K):
        """Posed positions P and unnormalized normals M of a binding."""
        return bnd.pose(K)[1:]

    def skin(self, theta, binding=None):
        """Posed world positions and unit normals of bound points (default:
        all skin vertices)."""
        if binding is None:
            binding = self._all_vertices()
        P, M = self._apply(binding, self.model.matrices(self.check_theta(theta)))
        return P, M / np.linalg.norm(M, axis=1, keepdims=True)

    def _dense(self, bnd):
        if not bnd.dense:
            raise ContactEditError("Too many contact points for this rig's units: "
                                   f"{len(bnd)} points x {bnd.W.shape[1]} units")

    def skin_vjp(self, theta, bnd, loss_grad):
        """Value and gradient dL/dtheta (D,) of a loss of the posed points;
        ``loss_grad(P, U) -> (value, dL/dP, dL/dU)``."""
        self._dense(bnd)
        theta = self.check_theta(theta)
        K = self.model.matrices(theta)
        dK = self.model.derivatives(theta)
        P, M = self._apply(bnd, K)
        nrm = np.linalg.norm(M, axis=1)
        U = M / nrm[:, None]
        value, gP, gU = loss_grad(P, U)
        gM = (gU - U * (U * gU).sum(axis=1, keepdims=True)) / nrm[:, None]
        Un = bnd.W.shape[1]
        A = (gP.T @ bnd.WX + gM.T @ bnd.WN).reshape(3, Un, 3).transpose(1, 0, 2)   # (U,3,3)
        q = bnd.W.T @ gP                                                           # (U,3)
        g = np.einsum("kuij,uij->k", dK[:, :, :3, :3], A) + np.einsum("kui,ui->k", dK[:, :, :3, 3], q)
        return value, g

    def jacobians(self, theta, bnd):
        """P, unit normals U (n, 3) and their Jacobians JP, JU (n, D, 3)."""
        self._dense(bnd)
        theta = self.check_theta(theta)
        K = self.model.matrices(theta)
        dK = self.model.derivatives(theta)
        P, M = self._apply(bnd, K)
        D, Un = dK.shape[0], dK.shape[1]
        dLs = dK[:, :, :3, :3].transpose(1, 3, 0, 2).reshape(3 * Un, 3 * D)    # [(u,j), (k,i)]
        JP = (bnd.WX @ dLs).reshape(-1, D, 3) + np.einsum("nu,kui->nki", bnd.W, dK[:, :, :3, 3])
        JM = (bnd.WN @ dLs).reshape(-1, D, 3)
        U, JU = unit_normal_jacobian(M, JM)
        return P, U, JP, JU


def normalize_weights(W, min_total=1e-4):
    """Blender's armature normalization: rows divided by their total; a
    vertex whose total is below ``min_total`` is refused (Blender leaves it
    undeformed, which the contact solver cannot move)."""
    W = np.asarray(W, float)
    s = W.sum(axis=1)
    bad = np.flatnonzero(s <= min_total)
    if len(bad):
        raise ContactEditError(f"{len(bad)} skin vertices (first: {int(bad[0])}) have no weights on "
                               "a deforming bone: assign them to a deform bone's vertex group")
    return W / s[:, None]
