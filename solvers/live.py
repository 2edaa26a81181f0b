# SPDX-License-Identifier: GPL-3.0-or-later
"""Live solve: the hand follows while a paired patch is dragged, rotated or
bent (beyond the thesis, which solves after an edit).

At every edit event :meth:`LiveSolver.step` takes the edited contact pairs
and runs a few projected Levenberg-Marquardt (damped Gauss-Newton)
iterations of Eq. 5.1 from the previous event's pose, with the analytic
Jacobian of the rig and the pose at the start of the edit as the prior
(thesis 5.3.4).  For large pair sets a *representative subset* is solved:
:func:`subset` keeps up to ``max_pairs`` pairs spread over each patch
(farthest-point sampling on the hand points) and scales their weights so
that each patch keeps its total weight; :meth:`LiveSolver.cost` reports the
full set's contact distance at the live pose, to compare with a full solve.
World space, scene units; theta as the rig's (radians / scene units).
"""
import time

import numpy as np

from ..contact_edit import args
from ..contact_edit.errors import ContactEditError
from .grasp import GraspObjective, default_prior_weights


def subset(hand_xyz, groups, max_pairs, seed=0):
    """Indices of a representative subset of pairs and their weight factors.

    ``hand_xyz`` (n, 3) rest positions of the hand points, ``groups`` (n,)
    the patch (pair) index of each point.  Each group keeps a share of
    ``max_pairs`` proportional to its size (at least 3 points), picked by
    farthest-point sampling; factor = group size / kept count."""
    P = np.asarray(hand_xyz, float)
    groups = np.asarray(groups)
    n = len(P)
    max_pairs = args.number("max_pairs", max_pairs, lo=1, integer=True)
    if n <= max_pairs:
        return np.arange(n), np.ones(n)
    rng = np.random.default_rng(seed)
    keep, factor = [], []
    labels, counts = np.unique(groups, return_counts=True)
    for g, c in zip(labels, counts):
        idx = np.flatnonzero(groups == g)
        k = int(min(c, max(3, round(max_pairs * c / n))))
        chosen = [int(rng.integers(c))]
        d = np.linalg.norm(P[idx] - P[idx[chosen[0]]], axis=1)
        for _ in range(k - 1):
            j = int(np.argmax(d))
            chosen.append(j)
            d = np.minimum(d, np.linalg.norm(P[idx] - P[idx[j]], axis=1))
        keep.append(idx[chosen])
        factor.append(np.full(k, c / k))
    return np.concatenate(keep), np.concatenate(factor)


class LMStepper:
    """Projected Levenberg-Marquardt on a :class:`~.grasp.GraspObjective`,
    one iteration per :meth:`iterate` call (a modal operator runs one per
    timer tick, so Esc stays responsive even when each Jacobian costs a
    depsgraph update per DOF).  ``lam`` is the starting damping."""

    def __init__(self, obj, x0=None, lam=1e-3, max_iter=100, ftol=1e-10):
        self.obj = obj
        x0 = obj.theta0[obj.free] if x0 is None else np.asarray(x0, float)
        self.x = np.clip(x0, obj.lower, obj.upper)
        self.lam = lam
        self.max_iter = int(max_iter)
        self.ftol = ftol
        self.iterations = 0
        self.status = "running"
        self.history = []
        self.t0 = time.perf_counter()
        self._rJ = obj.residual_jacobian(self.x)
        self.f = float(self._rJ[0] @ self._rJ[0])

    def iterate(self):
        """One iteration; returns the status ('running', 'converged',
        'max_iter' or 'stalled')."""
        if self.status != "running":
            return self.status
        obj = self.obj
        r, J = self._rJ
        g = J.T @ r
        # active set: a DOF at a bound that the gradient pushes outward stays there
        span = np.maximum(obj.upper - obj.lower, 1e-12)
        stuck = ((self.x <= obj.lower + 1e-9 * span) & (g > 0)) | ((self.x >= obj.upper - 1e-9 * span) & (g < 0))
        free = np.flatnonzero(~stuck)
        Jf = J[:, free]
        JTJ = Jf.T @ Jf
        D = np.diag(np.maximum(np.diag(JTJ), 1e-12))
        self.iterations += 1
        for _ in range(8):
            try:
                dx = np.zeros_like(self.x)
                dx[free] = -np.linalg.solve(JTJ + self.lam * D, g[free])
            except np.linalg.LinAlgError:
                self.lam *= 10.0
                continue
            xn = np.clip(self.x + dx, obj.lower, obj.upper)
            rn = obj.residuals(xn)
            fn = float(rn @ rn)
            if fn < self.f:
                gain = (self.f - fn) / max(self.f, 1e-300)
                self.x, self.f = xn, fn
                self.lam = max(self.lam / 3.0, 1e-9)
                self.history.append((self.iterations, fn))
                if gain < self.ftol:
                    self.status = "converged"
                elif self.iterations >= self.max_iter:
                    self.status = "max_iter"
                else:
                    self._rJ = obj.residual_jacobian(self.x)
                return self.status
            self.lam *= 4.0
        self.status = "converged" if self.iterations > 1 else "stalled"
        return self.status

    @property
    def theta(self):
        return self.obj.full(self.x)

    def result(self):
        """A :class:`~.grasp.GraspResult` of the current point."""
        from .grasp import GraspResult
        obj = self.obj
        theta = self.theta
        P, U = obj.rig.skin(theta, obj.bind)
        d = np.linalg.norm(P - obj.q, axis=1)
        return GraspResult(theta=theta, objective=obj.terms(theta, (P, U)), iterations=self.iterations,
                           evaluations=obj.n_eval, time=time.perf_counter() - self.t0,
                           status=self.status, method="LM",
                           contact_distance={"mean": float(d.mean()), "max": float(d.max())},
                           normal_alignment=float(-(U * obj.m).sum(axis=1).mean()),
                           history=list(self.history))


class LiveSolver:
    """Warm-started re-solves of one grasp while its contacts are edited.

    ``rig``: a Rig or UnitRig; ``theta``: the pose at the start of the edit
    (also the prior); ``locked``: DOF indices or mask kept fixed;
    ``iterations``: LM iterations per event; ``max_pairs``: subset size
    (None: all pairs).
    """

    def __init__(self, rig, theta, locked=None, iterations=3, max_pairs=400, weights=None,
                 length_unit=0.01):
        self.rig = rig
        self.start = rig.check_theta(theta).copy()
        self.theta = self.start.copy()
        self.locked = locked
        self.iterations = args.number("iterations", iterations, lo=1, hi=100, integer=True)
        self.max_pairs = None if max_pairs is None else args.number("max_pairs", max_pairs, lo=3,
                                                                     integer=True)
        self.weights = dict(weights or {})
        self.weights.setdefault("prior", default_prior_weights(rig))
        self.length_unit = length_unit
        self.lam = 1e-3
        self.last = {}
        self._subset = None

    def _objective(self, hf, hb, q, m, w, groups):
        hf = np.asarray(hf, np.int64)
        n = len(hf)
        if self.max_pairs is not None and n > self.max_pairs:
            hb = np.asarray(hb, float)
            key = (n, hf.tobytes(), None if groups is None else np.asarray(groups).tobytes())
            if self._subset is None or self._subset[0] != key:    # the hand points changed
                X = self.rig.binding(hf, hb).X
                self._subset = (key, subset(X, np.zeros(n) if groups is None else groups, self.max_pairs))
            keep, factor = self._subset[1]
        else:
            keep, factor = np.arange(n), np.ones(n)
        per = np.ones(n) if w is None else np.broadcast_to(np.asarray(w, float), (n,))
        weights = dict(self.weights)
        for term in ("distance", "normal"):
            base = np.broadcast_to(np.asarray(weights.get(term, 1.0), float), (n,))
            weights[term] = (base * per)[keep] * factor
        obj = GraspObjective(self.rig, hf[keep], np.asarray(hb, float)[keep], np.asarray(q, float)[keep],
                             np.asarray(m, float)[keep], theta0=self.theta, prior=self.start,
                             weights=weights, locked=self.locked, length_unit=self.length_unit)
        return obj, keep

    def step(self, hand_faces, hand_bary, target_xyz, target_normals, weights=None, groups=None):
        """One edit event: re-solve from the previous pose; returns theta.

        The pair arrays are the full (edited) set, as for ``grasp.solve``;
        ``groups`` (n,) labels each pair's patch for the subset."""
        t0 = time.perf_counter()
        obj, keep = self._objective(hand_faces, hand_bary, target_xyz, target_normals, weights, groups)
        lm = LMStepper(obj, self.theta[obj.free], lam=self.lam, max_iter=self.iterations, ftol=0.0)
        while lm.iterate() == "running":
            pass
        self.lam = lm.lam
        self.theta = lm.theta
        self.last = {"time_s": time.perf_counter() - t0, "iterations": lm.iterations, "pairs": len(keep),
                     "objective": lm.f}
        return self.theta

    def cancel(self):
        """The pose at the start of the edit (Esc restores it)."""
        self.theta = self.start.copy()
        return self.theta

    def cost(self, hand_faces, hand_bary, target_xyz, theta=None):
        """Mean and max contact distance (scene units) of the full pair set
        at ``theta`` (default: the live pose)."""
        th = self.theta if theta is None else theta
        P, _ = self.rig.points(th, np.asarray(hand_faces, np.int64), np.asarray(hand_bary, float))
        d = np.linalg.norm(P - np.asarray(target_xyz, float), axis=1)
        if not len(d):
            raise ContactEditError("No contact pairs")
        return float(d.mean()), float(d.max())
