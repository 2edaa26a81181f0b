# SPDX-License-Identifier: GPL-3.0-or-later
"""Rig kinematics: Blender-exact forward kinematics + linear blend skinning.

A :class:`Rig` is plain numpy (no bpy); ``operators.bridge.rig_from_blender``
builds one from an armature and its skinned mesh.  Frames and units:

* bone matrices are in armature space (Blender's ``bone.matrix_local`` and
  ``pose_bone.matrix``), scene units;
* ``arm_world`` maps armature space to world space;
* skin positions/normals are given and returned in **world space** (scene
  units); theta holds radians for rotation DOFs, scene units for locations.

FK (Blender's): ``pose_b = pose_parent @ rest_parent^-1 @ rest_b @ basis_b``
with ``basis = T(loc) @ R(rot) @ S(scale)``; the skinning matrix of bone b is
``arm_world @ pose_b @ rest_b^-1 @ arm_world^-1``.

Bound points and their posing (dense / sparse) live in ``solvers.binding``
(:class:`Binding`, re-exported here).
"""
import math
from dataclasses import dataclass, fields

import numpy as np

from ..contact_edit.errors import ContactEditError
from .binding import Binding, SkinnedRig, _check_points, per_bone, unit_normal_jacobian  # noqa: F401

AXES = "XYZ"


_EYE4 = np.eye(4)


_PLANES = [(1, 2), (2, 0), (0, 1)]


def axis_rotation(axis, angle):
    """4x4 rotation about the bone-local axis 0/1/2 by ``angle`` radians."""
    c, s = math.cos(angle), math.sin(angle)
    R = _EYE4.copy()
    i, j = _PLANES[axis]
    R[i, i] = c
    R[i, j] = -s
    R[j, i] = s
    R[j, j] = c
    return R


_GEN_ROT = []
for _i, _j in _PLANES:
    _G = np.zeros((4, 4))
    _G[_i, _j], _G[_j, _i] = -1.0, 1.0
    _GEN_ROT.append(_G)
_GEN_LOC = []
for _a in range(3):
    _G = np.zeros((4, 4))
    _G[_a, 3] = 1.0
    _GEN_LOC.append(_G)


@dataclass(frozen=True)
class Coupled:
    """A pose channel driven by a DOF (a coupled joint: URDF mimic, MuJoCo
    joint equality, a fitted closed-loop joint): channel ``kind`` ('rot' /
    'loc') ``axis`` of ``bone`` = sum polycoef[i] theta^i, theta the
    driving DOF's value (radians / scene units, as the channel)."""
    bone: int
    kind: str
    axis: int
    name: str
    polycoef: tuple


@dataclass(frozen=True)
class Dof:
    """One degree of freedom: ``kind`` 'rot' or 'loc' of ``bone`` about/along
    bone-local ``axis`` (0, 1, 2 = X, Y, Z); ``drives``: the
    :class:`Coupled` channels that follow it (the rig's FK and Jacobians
    include them by the chain rule)."""
    bone: int
    kind: str
    axis: int
    name: str
    drives: tuple = ()


@dataclass
class Skeleton:
    """The kinematic part of a rig as read from an armature, parents first:
    bone ``names``, ``parent`` indices (-1 none), ``rest`` (B, 4, 4)
    armature-space rest matrices, Euler ``order`` per bone, the pose
    channels at read time (``loc0``, ``rot0`` radians, ``scale0``), the
    ``dofs`` with their ``lower``/``upper`` bounds and ``rest_theta``."""
    names: list
    parent: list
    rest: np.ndarray
    order: list
    loc0: list
    rot0: list
    scale0: list
    dofs: list
    lower: list
    upper: list
    rest_theta: list

    def values(self):
        """The fields in order: the leading arguments of :class:`Rig`."""
        return tuple(getattr(self, f.name) for f in fields(self))

    def rig(self, arm_world, X, N, weights, faces=None):
        """A :class:`Rig` with this skeleton and an LBS skin (world space)."""
        return Rig(*self.values(), arm_world, X, N, weights, faces=faces)


class Rig(SkinnedRig):
    """Bones, DOFs, bounds and LBS skin of an articulated character.

    Parameters (all numpy):
      names (B,), parent (B,) int (-1 = none, parents before children),
      rest (B, 4, 4) armature-space rest matrices (``bone.matrix_local``),
      order (B,) Euler orders as strings ('XYZ' ... as Blender),
      loc0, rot0, scale0 (B, 3) the pose channels of locked axes,
      dofs list of :class:`Dof`, lower/upper/rest_theta (D,),
      arm_world (4, 4), X (V, 3) rest skin positions in world space,
      N (V, 3) rest skin normals in world space, weights (V, B) normalized.
    """

    def __init__(self, names, parent, rest, order, loc0, rot0, scale0, dofs, lower, upper,
                 rest_theta, arm_world, X, N, weights, faces=None):
        self.names = list(names)
        self.parent = np.asarray(parent, np.int64)
        self.rest = np.asarray(rest, float)
        self.order = list(order)
        self.loc0, self.rot0, self.scale0 = (np.asarray(a, float).copy() for a in (loc0, rot0, scale0))
        self.dofs = list(dofs)
        self.lower = np.asarray(lower, float).copy().reshape(-1)
        self.upper = np.asarray(upper, float).copy().reshape(-1)
        self.rest_theta = np.asarray(rest_theta, float).copy().reshape(-1)
        self._check_dofs()
        self.arm_world = np.asarray(arm_world, float)
        self.arm_world_inv = np.linalg.inv(self.arm_world)
        self.X = np.asarray(X, float)
        self.N = np.asarray(N, float)
        self.faces = None if faces is None else np.asarray(faces, np.int64)
        W = np.asarray(weights, float)
        if W.shape != (len(self.X), len(self.names)):
            raise ContactEditError("Skin weights must have one row per vertex and one column per bone")
        s = W.sum(axis=1)
        if (s <= 0).any():
            raise ContactEditError(f"{int((s <= 0).sum())} skin vertices have no bone weights: "
                                   "assign them to a vertex group of a deforming bone")
        self.W = W / s[:, None]
        B = len(self.names)
        if (self.parent >= np.arange(B)).any():
            raise ContactEditError("Bones must be listed parents first")
        self.rest_inv = np.linalg.inv(self.rest)
        self.rel = np.array([self.rest[b] if self.parent[b] < 0 else
                             self.rest_inv[self.parent[b]] @ self.rest[b] for b in range(B)])
        # descendant indicator C[b, k]: bone b moves with DOF k
        desc = np.eye(B, dtype=bool)
        for b in range(B - 1, -1, -1):
            p = self.parent[b]
            if p >= 0:
                desc[p] |= desc[b]
        self.D = len(self.dofs)
        # channels: the D DOFs, then the coupled channels they drive
        self.driven = [c for d in self.dofs for c in d.drives]
        self._driver = np.array([k for k, d in enumerate(self.dofs) for _ in d.drives], np.int64)
        self._poly = [np.asarray(c.polycoef, float) for c in self.driven]
        self._dpoly = [np.polynomial.polynomial.polyder(c) if len(c) > 1 else np.zeros(1) for c in self._poly]
        chan = self.dofs + self.driven
        Ca = np.array([desc[d.bone] for d in chan], bool).T if chan else np.zeros((B, 0), bool)
        self.moves = Ca[:, :self.D].copy()
        for c, k in enumerate(self._driver):
            self.moves[:, k] |= Ca[:, self.D + c]
        self._C = Ca.astype(float)
        self._order_idx = [[AXES.index(c) for c in o] for o in self.order]
        self._dof_of = {}
        for k, d in enumerate(chan):
            self._dof_of.setdefault(d.bone, []).append(k)
        self._chan = chan
        self._E = np.array([_GEN_LOC[d.axis] if d.kind == "loc" else _GEN_ROT[d.axis]
                            for d in chan]).reshape(-1, 4, 4)

    def _check_dofs(self):
        """DOFs refer to existing bones and axes; bounds per DOF with lower <=
        upper (a Blender limit may be infinite, never NaN); the rest pose is
        finite and inside them."""
        B, D = len(self.names), len(self.dofs)
        for k, d in enumerate(self.dofs):
            if not isinstance(d, Dof) or d.kind not in ("rot", "loc") or d.axis not in (0, 1, 2) \
                    or not 0 <= d.bone < B:
                raise ContactEditError(f"DOF {k} ({d!r}) must be a Dof of an existing bone, kind 'rot' or "
                                       "'loc', axis 0..2")
        for name, a in (("lower bounds", self.lower), ("upper bounds", self.upper),
                        ("rest_theta", self.rest_theta)):
            if a.shape != (D,):
                raise ContactEditError(f"The rig's {name} need one value per DOF ({D}), got {a.size}")
        seen = {(d.bone, d.kind, d.axis) for d in self.dofs}
        for d in self.dofs:
            for c in d.drives:
                if not isinstance(c, Coupled) or c.kind not in ("rot", "loc") or c.axis not in (0, 1, 2) \
                        or not 0 <= c.bone < B:
                    raise ContactEditError(f"DOF {d.name!r} drives {c!r}: a Coupled channel of an existing "
                                           "bone, kind 'rot' or 'loc', axis 0..2 is needed")
                if (c.bone, c.kind, c.axis) in seen:
                    raise ContactEditError(f"Channel {c.name!r} is driven twice (or is also a DOF): a coupled "
                                           "joint follows exactly one driver")
                if not c.polycoef or not np.isfinite(np.asarray(c.polycoef, float)).all():
                    raise ContactEditError(f"Coupled channel {c.name!r} needs finite polynomial coefficients")
                seen.add((c.bone, c.kind, c.axis))
        bad = np.flatnonzero(np.isnan(self.lower) | np.isnan(self.upper) | (self.lower > self.upper))
        if len(bad):
            k = int(bad[0])
            raise ContactEditError(
                f"DOF {self.dofs[k].name!r} has inverted or NaN bounds (lower {self.lower[k]:g}, upper "
                f"{self.upper[k]:g}): each DOF needs lower <= upper")
        if not np.isfinite(self.rest_theta).all():
            raise ContactEditError("The rig's rest_theta contains NaN or infinite values")

    # ------------------------------------------------------------ coupled channels
    def channels(self, theta):
        """(loc, rot, scale) pose channels (B, 3) for theta, the coupled
        channels at their drivers' polynomials."""
        loc, rot, scale = super().channels(theta)
        for c, k, coef in zip(self.driven, self._driver, self._poly):
            (loc if c.kind == "loc" else rot)[c.bone, c.axis] = np.polynomial.polynomial.polyval(theta[k], coef)
        return loc, rot, scale

    def chain(self, theta):
        """(D + C, D) matrix T: d channel / d theta (identity on the DOFs,
        the polynomials' derivatives on the C coupled channels), so a
        gradient over the channels g_c gives T^T g_c over the DOFs."""
        T = np.zeros((self.D + len(self.driven), self.D))
        T[np.arange(self.D), np.arange(self.D)] = 1.0
        for c, (k, dp) in enumerate(zip(self._driver, self._dpoly)):
            T[self.D + c, k] = np.polynomial.polynomial.polyval(theta[k], dp)
        return T

    # ------------------------------------------------------------ FK
    def _fk(self, theta, with_generators=False):
        """Pose matrices (B, 4, 4) and, optionally, the world-space generator
        G_k (D + C, 4, 4) of every channel (the DOFs, then the coupled
        channels): d(world point)/d channel_k = G_k @ point."""
        loc, rot, scale = self.channels(theta)
        B = len(self.names)
        pose = np.empty((B, 4, 4))
        frames = np.empty((len(self._chan), 4, 4)) if with_generators else None
        dof_of = self._dof_of
        scale_h = np.ones((B, 4))
        scale_h[:, :3] = scale
        for b in range(B):
            p = self.parent[b]
            base = self.rel[b] if p < 0 else pose[p] @ self.rel[b]
            M = base.copy()
            M[:3, 3] += base[:3, :3] @ loc[b]
            Rm = M
            partial = [None] * 3
            # Blender Euler 'ABC': matrix = R_C @ R_B @ R_A (A applied first)
            for a in self._order_idx[b][::-1]:
                ang = rot[b, a]
                if ang != 0.0:
                    Rm = Rm @ axis_rotation(a, ang)
                partial[a] = Rm
            pose[b] = Rm * scale_h[b]
            if with_generators:
                for k in dof_of.get(b, ()):
                    d = self._chan[k]
                    frames[k] = M if d.kind == "loc" else partial[d.axis]
        if not with_generators:
            return pose, None
        F = self.arm_world @ frames
        gens = F @ self._E @ np.linalg.inv(F)
        return pose, gens

    def skin_matrices(self, theta, with_generators=False):
        """World-space skinning matrices K (B, 4, 4) (+ the generators of
        the D DOFs and then of the coupled channels ``driven``)."""
        pose, gens = self._fk(self.check_theta(theta), with_generators)
        K = self.arm_world @ pose @ self.rest_inv @ self.arm_world_inv
        return K, gens

    # ------------------------------------------------------------ skinning
    _per_bone = staticmethod(per_bone)

    def _forward(self, theta, bnd, with_generators=False):
        """(generators, skinning matrices K, per-entry posed [position |
        normal] (E, 6) grouped by bone (None on the dense path), P, M)."""
        K, G = self.skin_matrices(theta, with_generators)
        YR, P, M = bnd.pose(K)
        return G, K, YR, P, M

    def _moments(self, bnd, K, YR, gP, gM):
        """Per-bone Q_b = sum_n w_nb (gP_n Y_nb^T + gM_n R_nb^T) (B, 9) and
        q_b = sum_n w_nb gP_n (B, 3)."""
        return bnd.moments(K, YR, gP, gM)

    def skin(self, theta, binding=None):
        """Posed world positions and unit normals of bound points (default:
        all skin vertices)."""
        if binding is None:
            binding = self._all_vertices()
        *_, P, M = self._forward(theta, binding)
        return P, M / np.linalg.norm(M, axis=1, keepdims=True)

    def skin_vjp(self, theta, bnd, loss_grad):
        """Value and gradient of a loss of the posed points.

        ``loss_grad(P, U) -> (value, dL/dP (n,3), dL/dU (n,3))``; returns
        (value, dL/dtheta (D,)) from one forward pass and per-bone moments
        (about three skin evaluations, whatever the DOF count)."""
        G, K, YR, P, M = self._forward(theta, bnd, with_generators=True)
        nrm = np.linalg.norm(M, axis=1)
        U = M / nrm[:, None]
        value, gP, gU = loss_grad(P, U)
        # through the normalization: dL/dM = (I - U U^T) gU / |M|
        gM = (gU - U * (U * gU).sum(axis=1, keepdims=True)) / nrm[:, None]
        Q, q = self._moments(bnd, K, YR, gP, gM)
        C = self._C
        Z = (C.T @ Q).reshape(-1, 3, 3)
        z = C.T @ q
        g = (G[:, :3, :3] * Z).sum(axis=(1, 2)) + (G[:, :3, 3] * z).sum(axis=1)
        if self.driven:
            g = self.chain(self.check_theta(theta)).T @ g
        return value, g

    def jacobians(self, theta, bnd):
        """Positions P (n,3), unit normals U (n,3) and their dense Jacobians
        JP, JU (n, D, 3) at theta for a :class:`Binding`."""
        K, G = self.skin_matrices(theta, with_generators=True)
        W = bnd.W
        Y, R = self._per_bone(K, bnd.X, bnd.N)
        WY = W[:, :, None] * Y
        WR = W[:, :, None] * R
        P, M = WY.sum(axis=1), WR.sum(axis=1)
        C = self._C
        n, B = W.shape
        # downstream sums per DOF as one matmul each: (3n, B) @ (B, D)
        Yk = (WY.transpose(0, 2, 1).reshape(3 * n, B) @ C).reshape(n, 3, -1).transpose(2, 0, 1)
        Rk = (WR.transpose(0, 2, 1).reshape(3 * n, B) @ C).reshape(n, 3, -1).transpose(2, 0, 1)
        Sk = W @ C
        L, t = G[:, :3, :3], G[:, :3, 3]
        LT = L.transpose(0, 2, 1)
        JP = (Yk @ LT + Sk.T[:, :, None] * t[:, None, :]).transpose(1, 0, 2)    # (n,D,3)
        JM = (Rk @ LT).transpose(1, 0, 2)
        if self.driven:
            T = self.chain(self.check_theta(theta))
            JP = np.einsum("nce,cd->nde", JP, T)
            JM = np.einsum("nce,cd->nde", JM, T)
        U, JU = unit_normal_jacobian(M, JM)
        return P, U, JP, JU

    def dominant_bone(self):
        """Index of the bone with the largest weight, per skin vertex."""
        return np.argmax(self.W, axis=1)


@dataclass(frozen=True)
class ChannelCoupling:
    """A coupled pose channel by bone name: ``driven`` and ``driver`` are
    (bone name, kind 'rot'/'loc', axis 0..2); driven = sum polycoef[i]
    driver^i (radians / scene units)."""
    driven: tuple
    driver: tuple
    polycoef: tuple


def with_couplings(dofs, names, couplings):
    """(dofs', skipped): ``dofs`` with each :class:`ChannelCoupling` attached
    to its driver DOF as a :class:`Coupled` channel.  A coupling whose
    driver is itself driven is composed down to the free DOF (polynomial
    composition); one whose driver is no DOF (locked) or whose driven
    channel is a DOF is skipped (returned, the channel then stays where it
    is)."""
    from numpy.polynomial import Polynomial
    key = {(d.bone, d.kind, d.axis): k for k, d in enumerate(dofs)}
    index = {n: i for i, n in enumerate(names)}
    rel = {}
    for c in couplings:
        if c.driven[0] not in index or c.driver[0] not in index:
            raise ContactEditError(f"A coupling names bone {c.driven[0]!r} or {c.driver[0]!r}, "
                                   "which the rig does not have")
        rel[(index[c.driven[0]],) + tuple(c.driven[1:])] = ((index[c.driver[0]],) + tuple(c.driver[1:]),
                                                            Polynomial(np.asarray(c.polycoef, float)), c)
    drives, skipped = {}, []
    for ch, (src, p, c) in rel.items():
        seen = {ch}
        while src in rel and src not in key and src not in seen:       # a driven driver: compose
            seen.add(src)
            src, q, _ = rel[src]
            p = p(q)
        if ch in key or src not in key:
            skipped.append(c)
            continue
        drives.setdefault(key[src], []).append(
            Coupled(ch[0], ch[1], ch[2], f"{names[ch[0]]}.{ch[1]}.{AXES[ch[2]]}", tuple(map(float, p.coef))))
    out = [Dof(d.bone, d.kind, d.axis, d.name, tuple(d.drives) + tuple(drives.get(k, ())))
           for k, d in enumerate(dofs)]
    return out, skipped
