# SPDX-License-Identifier: GPL-3.0-or-later
"""PCA curves (thesis §7.2, Eq. 7.3) and the joint-space curves of the ablation.

The retargeted motion is a :class:`~solvers.retarget.spline.CubicSpline`
over all DOFs (frames, rig units: radians / metres).  The *root* DOFs (the
floating wrist) keep their own spline; the other (hand) DOFs are sampled at
the spline's frames, mean-centred (``mean`` = p) and projected on their
principal directions (``components`` = P, (k, Dh) rows, unit length); each
PC curve is fitted by least squares with a cubic B-spline on the *same*
knots (the same number of control points M) as the retargeted curves:

    u(t) = P^T B_M(PC)(t) + p                                   (Eq. 7.3)

with k = Dh (all components) by default, then exact up to the fit (the
PC curves of a spline are splines on the same knots: exact to round-off).
The joint-space ablation is the same object with P = I and p = 0.
"""
import dataclasses
from dataclasses import dataclass

import numpy as np

from ....contact_edit.errors import ContactEditError
from ...retarget.spline import CubicSpline, basis_matrix


@dataclass(frozen=True)
class SplinePolicy:
    """Curves the sampler perturbs: ``control`` (M, k) control points of the
    sampled curves (PC units, or rig units for ``space='joint'``),
    ``root_control`` (M, Dr) the root DOFs' control points (rig units), on
    ``knots`` (M+4,) frames; ``components`` (k, Dh) = P, ``mean`` (Dh,) = p;
    ``hand`` (Dh,) and ``root`` (Dr,) the DOF columns of the full vector of
    ``n_dofs``; ``explained`` (k,) variance ratio of each component."""
    knots: np.ndarray
    control: np.ndarray
    root_control: np.ndarray
    components: np.ndarray
    mean: np.ndarray
    hand: np.ndarray
    root: np.ndarray
    n_dofs: int
    space: str = "pca"
    explained: np.ndarray = None

    @property
    def n_control(self):
        return len(self.control)

    def with_control(self, control, root_control=None):
        """A copy with other control points (the committed sample)."""
        return dataclasses.replace(self, control=np.array(control, float),
                                   root_control=self.root_control if root_control is None
                                   else np.array(root_control, float))

    def values(self, frames, control=None, root_control=None):
        """DOF values at (fractional) ``frames``: (m, D), or (S, m, D) for a
        batch of control points ``control`` (S, M, k) / ``root_control``
        (S, M, Dr).  Rig units; constant outside the knot domain."""
        B = basis_matrix(self.knots, np.asarray(frames, float))            # (m, M)
        c = self.control if control is None else np.asarray(control, float)
        r = self.root_control if root_control is None else np.asarray(root_control, float)
        batch = c.ndim == 3 or r.ndim == 3
        c = c if c.ndim == 3 else c[None]
        r = r if r.ndim == 3 else r[None]
        S = max(len(c), len(r))
        out = np.empty((S, len(B), self.n_dofs))
        out[:, :, self.hand] = np.einsum("mn,snk,kd->smd", B, c, self.components, optimize=True) + self.mean
        out[:, :, self.root] = np.einsum("mn,snr->smr", B, r)
        return out if batch else out[0]


def _split(spline, root):
    if not isinstance(spline, CubicSpline):
        raise ContactEditError(f"The retargeted motion must be a CubicSpline, got {type(spline).__name__}")
    root = np.unique(np.asarray(root, np.int64).reshape(-1))
    if len(root) and (root.min() < 0 or root.max() >= spline.n_dofs):
        raise ContactEditError(f"Root DOF indices must be in 0..{spline.n_dofs - 1}, got {root.tolist()}")
    hand = np.setdiff1d(np.arange(spline.n_dofs), root)
    if not len(hand):
        raise ContactEditError("The motion has no hand DOFs besides the root to sample")
    return root, hand


def _frames(spline):
    lo, hi = spline.domain
    n = spline.frames if spline.frames else int(np.floor(hi - lo)) + 1
    return lo + np.arange(n, dtype=float)


def pca_curves(spline, root, k=None):
    """The PCA-curve policy of a retargeted ``spline`` (Eq. 7.3); ``root``
    the root DOF columns (they keep their spline); ``k`` components
    (default: all hand DOFs)."""
    root, hand = _split(spline, root)
    f = _frames(spline)
    X = spline.evaluate(f)[:, hand]
    k = len(hand) if k is None else int(k)
    if not 1 <= k <= len(hand):
        raise ContactEditError(f"The number of principal components must be 1..{len(hand)}, got {k}")
    mean = X.mean(axis=0)
    _, s, Vt = np.linalg.svd(X - mean, full_matrices=False)
    P = Vt[:k]
    var = s ** 2
    B = basis_matrix(spline.knots, f)
    control = np.linalg.lstsq(B, (X - mean) @ P.T, rcond=None)[0]
    return SplinePolicy(knots=spline.knots.copy(), control=control, root_control=spline.control[:, root].copy(),
                        components=P, mean=mean, hand=hand, root=root, n_dofs=spline.n_dofs, space="pca",
                        explained=var[:k] / max(var.sum(), 1e-300))


def joint_curves(spline, root):
    """The joint-space policy (the ablation, Fig. 7.4): the hand DOFs'
    own control points, P = I, p = 0."""
    root, hand = _split(spline, root)
    return SplinePolicy(knots=spline.knots.copy(), control=spline.control[:, hand].copy(),
                        root_control=spline.control[:, root].copy(), components=np.eye(len(hand)),
                        mean=np.zeros(len(hand)), hand=hand, root=root, n_dofs=spline.n_dofs, space="joint")
