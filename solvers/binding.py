# SPDX-License-Identifier: GPL-3.0-or-later
"""Skin bindings of surface points for linear blend skinning (``solvers.rig``):
a :class:`Binding` holds n points' rest positions and normals (world space,
scene units) and their bone weights, and poses them under the world-space
skinning matrices K (B, 4, 4) of a rig; it also accumulates the per-bone
moments the rig's gradient needs.
"""
import numpy as np

from ..contact_edit.errors import ContactEditError


def _check_points(faces, bary, n_faces, what):
    """(faces (k,) int64, bary (k, 3)) of surface points; fractional face
    indices are refused, never truncated."""
    f = np.asarray(faces)
    if f.size and (f.dtype == bool or not np.issubdtype(f.dtype, np.number)
                   or (np.issubdtype(f.dtype, np.floating) and not (np.mod(f, 1) == 0).all())):
        raise ContactEditError(f"Contact point faces must be integer face indices, got {f.dtype}")
    f = f.astype(np.int64).reshape(-1)
    b = np.asarray(bary, float).reshape(-1, 3)
    if len(b) != len(f):
        raise ContactEditError(f"{len(f)} contact point faces but {len(b)} barycentric rows")
    if len(f) and (f.min() < 0 or f.max() >= n_faces):
        raise ContactEditError(f"A contact point refers to a face the {what} does not have")
    return f, b


class Binding:
    """Skin binding of n points: rest positions X, rest normals N (world),
    weights W (n, B).  Small bindings (contact points) keep the weighted rest
    data as dense (n, 3B) matrices, so posing and the gradient are a handful
    of matrix products; large ones (whole skins) keep the sparse (point,
    bone) entries grouped by bone."""

    DENSE_LIMIT = 400_000        # n x B entries

    def __init__(self, X, N, W):
        self.X, self.N, self.W = (np.asarray(a, float) for a in (X, N, W))
        n, B = self.W.shape
        self.dense = n * B <= self.DENSE_LIMIT
        if self.dense:
            self.WX = (self.W[:, :, None] * self.X[:, None, :]).reshape(n, 3 * B)
            self.WN = (self.W[:, :, None] * self.N[:, None, :]).reshape(n, 3 * B)
            return
        import scipy.sparse as sp
        rows, bones = np.nonzero(self.W)
        order = np.lexsort((rows, bones))
        self.rows, self.bones = rows[order], bones[order]
        self.w = self.W[self.rows, self.bones]
        self.present, self.starts = np.unique(self.bones, return_index=True)
        self.ends = np.append(self.starts[1:], len(self.rows))
        E = len(self.rows)
        self.S = sp.csr_matrix((self.w, (self.rows, np.arange(E))), shape=(n, E))
        # [X | N] per entry: one (E_b, 6) @ (6, 6) product poses both
        self.XNe = np.hstack([self.X[self.rows], self.N[self.rows]])

    def __len__(self):
        return len(self.X)

    def pose(self, K):
        """Posed points under the world-space skinning matrices K (B, 4, 4):
        (YR, P, M) with P (n, 3) positions, M (n, 3) unnormalised normals and
        YR the per-entry posed [position | normal] (E, 6) grouped by bone
        (None on the dense path, which needs no per-entry data)."""
        if self.dense:
            Ls = K[:, :3, :3].transpose(0, 2, 1).reshape(-1, 3)       # rows 3b..3b+2 = L_b^T
            P = self.WX @ Ls + self.W @ K[:, :3, 3]
            M = self.WN @ Ls
            return None, P, M
        YR = np.empty_like(self.XNe)
        T = np.zeros((6, 6))
        for b, s0, s1 in zip(self.present, self.starts, self.ends):
            LT = K[b, :3, :3].T
            T[:3, :3] = LT
            T[3:, 3:] = LT
            np.matmul(self.XNe[s0:s1], T, out=YR[s0:s1])
            YR[s0:s1, :3] += K[b, :3, 3]
        PM = self.S @ YR
        return YR, PM[:, :3], PM[:, 3:]

    def moments(self, K, YR, gP, gM):
        """Per-bone Q_b = sum_n w_nb (gP_n Y_nb^T + gM_n R_nb^T) (B, 9) and
        q_b = sum_n w_nb gP_n (B, 3), from the loss gradients gP, gM (n, 3)
        with respect to the posed positions and unnormalised normals (``YR``
        from :meth:`pose`)."""
        B = len(K)
        if self.dense:
            L = K[:, :3, :3]
            A = (gP.T @ self.WX + gM.T @ self.WN).reshape(3, B, 3).transpose(1, 0, 2)
            q = self.W.T @ gP
            Q = A @ L.transpose(0, 2, 1) + q[:, :, None] * K[:, None, :3, 3]
            return Q.reshape(B, 9), q
        gPM = self.w[:, None] * np.hstack([gP, gM])[self.rows]          # (E, 6)
        Q = np.zeros((B, 3, 3))
        for b, s0, s1 in zip(self.present, self.starts, self.ends):
            Q6 = gPM[s0:s1].T @ YR[s0:s1]
            Q[b] = Q6[:3, :3] + Q6[3:, 3:]
        q = np.zeros((B, 3))
        q[self.present] = np.add.reduceat(gPM[:, :3], self.starts, axis=0)
        return Q.reshape(B, 9), q


def unit_normal_jacobian(M, JM):
    """Unit normals U = M/|M| (n, 3) and their Jacobian (n, D, 3) from the
    unnormalised normals M and their Jacobian JM."""
    nrm = np.linalg.norm(M, axis=1)
    U = M / nrm[:, None]
    JU = (JM - U[:, None, :] * (JM * U[:, None, :]).sum(axis=2)[:, :, None]) / nrm[:, None, None]
    return U, JU


class SkinnedRig:
    """What every rig shares (:class:`~.rig.Rig`, :class:`~.units.UnitRig`):
    the DOF bookkeeping and the binding of rest-skin points.  Needs
    ``names``, ``dofs``, ``D``, ``loc0``/``rot0``/``scale0`` (B, 3), the rest
    skin ``X``/``N``/``W``/``faces`` and a ``skin(theta, binding)``."""

    @property
    def n_dofs(self):
        return self.D

    def dof_names(self):
        return [d.name for d in self.dofs]

    def check_theta(self, theta):
        try:
            theta = np.asarray(theta, float).reshape(-1)
        except (TypeError, ValueError):
            raise ContactEditError(f"Pose vector must be {self.D} numbers, got {theta!r:.40}") from None
        if theta.shape != (self.D,):
            raise ContactEditError(f"Pose vector has {theta.size} values, the rig has {self.D} DOFs")
        if not np.isfinite(theta).all():
            raise ContactEditError("Pose vector contains NaN or infinite values")
        return theta

    def channels(self, theta):
        """(loc, rot, scale) pose channels (B, 3) for theta."""
        loc, rot = self.loc0.copy(), self.rot0.copy()
        for d, v in zip(self.dofs, theta):
            (loc if d.kind == "loc" else rot)[d.bone, d.axis] = v
        return loc, rot, self.scale0

    def binding(self, faces, bary):
        """:class:`Binding` of surface points (faces, bary) of the rest mesh,
        by barycentric interpolation of positions, normals and weights (exact
        for positions, LBS being linear)."""
        if self.faces is None:
            raise ContactEditError("This rig has no skin faces; bind points by vertex instead")
        faces, bary = _check_points(faces, bary, len(self.faces), "hand mesh")
        idx = self.faces[faces]
        return Binding(np.einsum("nc,ncd->nd", bary, self.X[idx]), np.einsum("nc,ncd->nd", bary, self.N[idx]),
                       np.einsum("nc,ncb->nb", bary, self.W[idx]))

    def vertex_binding(self, vertices=None):
        """:class:`Binding` of skin vertices (default: all)."""
        v = slice(None) if vertices is None else np.asarray(vertices, np.int64)
        return Binding(self.X[v], self.N[v], self.W[v])

    def _all_vertices(self):
        if getattr(self, "_vb", None) is None:
            self._vb = self.vertex_binding()
        return self._vb

    def pose(self, theta):
        """(V, N) of all skin vertices at theta, world space."""
        return self.skin(theta)

    def points(self, theta, faces, bary):
        """(xyz, normals) of surface points (faces, bary) at theta."""
        return self.skin(theta, self.binding(faces, bary))

    def dof_index(self, bone_names):
        """Indices of the DOFs of the named bones (for locking)."""
        want = set(bone_names)
        missing = want - set(self.names)
        if missing:
            raise ContactEditError(f"The rig has no bone named {sorted(missing)[0]!r}")
        return np.array([k for k, d in enumerate(self.dofs) if self.names[d.bone] in want], np.int64)

    def bounding_size(self):
        """Diagonal of the rest skin's bounding box (scene units)."""
        return float(np.linalg.norm(self.X.max(axis=0) - self.X.min(axis=0)))


def per_bone(K, X, N):
    """Y (n,B,3) = K_b applied to X, R (n,B,3) = K_b's linear part on N."""
    B = len(K)
    Kl = K[:, :3, :3].reshape(3 * B, 3)
    Y = (X @ Kl.T + K[:, :3, 3].reshape(-1)).reshape(len(X), B, 3)
    R = (N @ Kl.T).reshape(len(N), B, 3)
    return Y, R
