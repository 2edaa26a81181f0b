# SPDX-License-Identifier: GPL-3.0-or-later
"""The grasp solver: thesis Eq. 5.1 over all paired contact points.

    f(theta) = sum_i w_d,i lambda_d |p_o,i - p_h,i(theta)|^2 / u^2
             + sum_i w_n,i lambda_n (1 + n_h,i(theta) . n_o,i)^2
             + sum_j lambda_p ((theta_j - theta_P,j) / s_j)^2
             [+ sum_v lambda_i max(0, depth_v(theta))^2 / u^2],
    theta_L <= theta <= theta_U.

The bracketed intersection term is ours, not the thesis': with an
``obstacle`` (a :class:`~solvers.solid.Solid`, world) and a weight
``intersection`` > 0, every skin vertex inside the object is pushed out
along the way out of its nearest surface (off by default: lambda_i = 0 is
Eq. 5.1 exactly).  A rigid robot pinch needs it: its pads cannot deform
onto their targets, so without it the fingers sink in (13-16 mm for the
LEAP hand on the default box), and a hold test of that pose is a coin toss.

Units: positions in scene units, divided by the length unit ``u``
(``length_unit``, default 0.01 = centimetres in a metre scene, the units
the thesis' Table 5.1 weights were tuned in); normals dimensionless;
rotation DOFs in radians (s_j = 1), location DOFs in units of u (s_j = u).
Default weights (Table 5.1, area contacts): lambda_d = 1, lambda_n = 1,
lambda_p = 10.

The argument checks live in ``solvers.grasp_checks``, the NLopt and
Levenberg-Marquardt back-ends in ``solvers.backends`` (both re-exported
here).
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ..contact_edit import args
from ..contact_edit.errors import ContactEditError
from .backends import solve_lm as _solve_lm, solve_nlopt as _solve_nlopt
from .defaults import GRASP
from .grasp_checks import (GRADIENTS, MAX_ITER, METHODS, _rows3, check_bounds,  # noqa: F401
                           check_options, locked_mask)

DEFAULT_WEIGHTS = {"distance": GRASP.weight_distance, "normal": GRASP.weight_normal,
                   "prior": GRASP.weight_prior, "intersection": GRASP.weight_intersection}
MAX_TARGET_REACH = 1e4         # targets farther than this many rig sizes from the skin are refused


def default_prior_weights(rig, weight=DEFAULT_WEIGHTS["prior"]):
    """Per-DOF prior weights: ``weight`` on rotations, 0 on location DOFs
    (where the hand goes is the contacts' business, not the prior's)."""
    return np.array([0.0 if d.kind == "loc" else float(weight) for d in rig.dofs])


def choose_prior(rest, current, last_solution):
    """theta_P per thesis 5.3.4: the rest pose on the first solve (no stored
    last solution); afterwards the current pose, which is the last solution
    unless the artist edited it by hand, in which case the edit wins.
    Returns (theta_P, which) with which in {'rest', 'last solution',
    'edited pose'}."""
    rest = np.asarray(rest, float)
    if last_solution is None or len(last_solution) != len(rest):
        return rest.copy(), "rest"
    current = np.asarray(current, float)
    if np.allclose(current, last_solution, atol=1e-6, rtol=0):
        return np.asarray(last_solution, float).copy(), "last solution"
    return current.copy(), "edited pose"


@dataclass
class GraspResult:
    theta: np.ndarray
    objective: dict                 # per term + "total" (unscaled, see module doc)
    iterations: int                 # objective evaluations (NLopt) / iterations (LM)
    evaluations: int
    time: float                     # seconds
    status: str
    method: str
    contact_distance: dict = field(default_factory=dict)   # scene units: mean, max
    normal_alignment: float = 0.0   # mean of -n_h . n_o (1 = perfectly anti-aligned)
    history: list = field(default_factory=list)            # (evaluation, total objective)
    max_depth: float = None         # scene units: the deepest skin vertex in the obstacle (None: no obstacle)

    def summary(self):
        """A JSON-friendly dict of the result (theta as a list)."""
        return {"method": self.method, "status": self.status, "iterations": self.iterations,
                "evaluations": self.evaluations, "time_s": self.time,
                "objective": self.objective, "contact_distance": self.contact_distance,
                "normal_alignment": self.normal_alignment, "theta": self.theta.tolist()} | (
                    {} if self.max_depth is None else {"max_depth": self.max_depth})


class GraspObjective:
    """Eq. 5.1 on the free DOFs of a rig; ``x`` = theta[free]."""

    def __init__(self, rig, hand_faces, hand_bary, target_xyz, target_normals, theta0=None,
                 prior=None, weights=None, locked=None, length_unit=GRASP.length_unit, obstacle=None):
        self.rig = rig
        if not all(hasattr(rig, a) for a in ("binding", "skin_vjp", "lower", "upper", "dofs")):
            raise ContactEditError(f"rig must be a solvers.rig.Rig, got {type(rig).__name__}")
        hf = args.indices("hand_faces", np.reshape(hand_faces, -1) if np.size(hand_faces) else
                          np.zeros(0, np.int64), 2 ** 62, "hand faces")
        hb = _rows3("hand_bary", hand_bary)
        q = _rows3("target_xyz", target_xyz)
        m = _rows3("target_normals", target_normals)
        n = len(hf)
        if n == 0:
            raise ContactEditError("No contact pairs: transfer a hand patch onto the object first")
        if not (len(hb) == len(q) == len(m) == n):
            raise ContactEditError(f"Contact pairs do not match: {n} hand points, {len(q)} object "
                                   f"points, {len(m)} object normals")
        for name, a in (("hand barycentric coordinates", hb), ("object points", q),
                        ("object normals", m)):
            if not np.isfinite(a).all():
                raise ContactEditError(f"The {name} contain NaN or infinite values")
        if hb.min() < -1e-6 or np.abs(hb.sum(axis=1) - 1.0).max() > 1e-6:
            raise ContactEditError("hand_bary must be barycentric coordinates (each >= 0, summing to 1)")
        nm = np.linalg.norm(m, axis=1)
        if (nm < 1e-12).any():
            raise ContactEditError("An object normal has zero length")
        self.q, self.m = q, m / nm[:, None]
        self.bind = rig.binding(hf, hb)
        self.u = args.positive("length_unit", length_unit)
        self._check_reach(q)
        w = dict(DEFAULT_WEIGHTS)
        if weights is not None and not isinstance(weights, dict):
            raise ContactEditError(f"weights must be a dict with keys distance, normal, prior, intersection, got "
                                   f"{type(weights).__name__}")
        if weights:
            unknown = set(weights) - set(w)
            if unknown:
                raise ContactEditError(f"Unknown weight {sorted(unknown)[0]!r}: use distance, normal, prior, "
                                       "intersection")
            w.update(weights)
        self.wd = self._weight(w["distance"], n, "distance")
        self.wn = self._weight(w["normal"], n, "normal")
        self.wp = self._weight(w["prior"], rig.n_dofs, "prior")
        self.wi = float(self._weight(w["intersection"], 1, "intersection")[0])
        self.obstacle = obstacle if self.wi > 0 else None
        if self.wi > 0 and not callable(getattr(obstacle, "depth", None)):
            raise ContactEditError("The intersection weight needs the object to keep the hand out of "
                                   "(obstacle: a solvers.solid.Solid)")
        self.vb = rig.vertex_binding() if self.obstacle is not None else None
        self.theta0 = rig.rest_theta.copy() if theta0 is None else rig.check_theta(theta0).copy()
        self.prior = rig.rest_theta.copy() if prior is None else rig.check_theta(prior).copy()
        self.scale = np.array([self.u if d.kind == "loc" else 1.0 for d in rig.dofs])
        lock = locked_mask(locked, rig.n_dofs)
        self.free = np.flatnonzero(~lock)
        if len(self.free) == 0:
            raise ContactEditError("Every DOF is locked: unlock some bones to solve")
        check_bounds(rig, rig.lower[self.free], rig.upper[self.free], self.free)
        self.lower = rig.lower[self.free]
        self.upper = rig.upper[self.free]
        self.n_eval = 0

    def _check_reach(self, q):
        """Targets absurdly far from the hand (e.g. 1e200) would overflow the
        squared distances into an infinite objective: refuse them."""
        X = self.bind.X
        c = X.mean(axis=0)
        size = max(float(np.linalg.norm(X.max(axis=0) - X.min(axis=0))),
                   float(getattr(self.rig, "bounding_size", lambda: 0.0)()), self.u)
        d = np.abs(q - c).max(axis=1)            # (no overflow at 1e200)
        i = int(np.argmax(d))
        if not d[i] <= MAX_TARGET_REACH * size:
            raise ContactEditError(
                f"target_xyz[{i}] is {d[i]:.3g} away from the hand, more than {MAX_TARGET_REACH:g} hand "
                f"sizes ({MAX_TARGET_REACH * size:.3g}): check the target positions and their units")

    @staticmethod
    def _weight(v, n, name):
        try:
            v = np.asarray(v, float)
        except (TypeError, ValueError):
            raise ContactEditError(f"The {name} weights must be numbers, got {v!r}") from None
        a = np.broadcast_to(v, (n,)).copy() if np.ndim(v) == 0 or np.size(v) == n else None
        if a is None:
            raise ContactEditError(f"The {name} weights need one value or one per item ({n})")
        if not np.isfinite(a).all() or (a < 0).any():
            raise ContactEditError(f"The {name} weights must be finite and non-negative")
        return a

    def full(self, x):
        th = self.theta0.copy()
        th[self.free] = np.clip(x, self.lower, self.upper)
        return th

    def _contact(self, P, U):
        """(e = P - q, a = 1 + n_h . n_o, distance term, normal term)."""
        e = P - self.q
        a = 1.0 + (U * self.m).sum(axis=1)
        return e, a, float(self.wd @ (e * e).sum(axis=1)) / self.u ** 2, float(self.wn @ (a * a))

    def terms(self, theta, posed=None):
        """Objective per term at theta; ``posed`` = (P, U) if already skinned."""
        P, U = posed if posed is not None else self.rig.skin(theta, self.bind)
        _, _, fd, fn = self._contact(P, U)
        t = {"distance": fd, "normal": fn,
             "prior": float(self.wp @ (((theta - self.prior) / self.scale) ** 2))}
        if self.obstacle is not None:
            d = self.depths(theta)[0]
            t["intersection"] = self.wi * float(d @ d) / self.u ** 2
        t["total"] = sum(t.values())
        return t

    def depths(self, theta, P=None):
        """(max(0, depth) (V,), outward normals (V, 3)) of every skin vertex
        in the obstacle at theta (scene units; 0 and zero normals outside);
        ``P`` the posed vertices if known.  Only the vertices inside the
        obstacle's bounding box (``lo``, ``hi`` when it has them) are
        queried: no other can be inside."""
        P = self.rig.skin(theta, self.vb)[0] if P is None else P
        d, n = np.zeros(len(P)), np.zeros((len(P), 3))
        k = self._in_box(P)
        if len(k):
            dk, n[k] = self.obstacle.depth(P[k], band=0.0)
            d[k] = np.maximum(dk, 0.0)
        return d, n

    def _in_box(self, P):
        lo, hi = getattr(self.obstacle, "lo", None), getattr(self.obstacle, "hi", None)
        if lo is None or hi is None:
            return np.arange(len(P))
        return np.flatnonzero(((P >= lo) & (P <= hi)).all(axis=1))

    def value_grad(self, x, need_grad=True):
        th = self.full(x)
        self.n_eval += 1
        if not need_grad:
            return self.terms(th)["total"], None
        def loss(P, U):
            e, a, fd, fn = self._contact(P, U)
            return fd + fn, (2.0 / self.u ** 2) * self.wd[:, None] * e, 2.0 * (self.wn * a)[:, None] * self.m

        f, g = self.rig.skin_vjp(th, self.bind, loss)
        if self.obstacle is not None:                    # the vjp over the vertices inside its box only
            k = self._in_box(self.rig.skin(th, self.vb)[0])
            if len(k):
                def inside(P, U):
                    d, n = self.depths(th, P)
                    c = self.wi / self.u ** 2
                    return c * float(d @ d), -2.0 * c * d[:, None] * n, np.zeros_like(U)
                fi, gi = self.rig.skin_vjp(th, self.rig.vertex_binding(k), inside)
                f, g = f + fi, g + gi
        dp = (th - self.prior) / self.scale
        f += float(self.wp @ dp ** 2)
        g = g + 2.0 * self.wp * dp / self.scale
        return f, g[self.free]

    def residuals(self, x):
        self.n_eval += 1
        th = self.full(x)
        P, U = self.rig.skin(th, self.bind)
        return self._res(th, P, U)

    def _res(self, th, P, U, depth=None):
        """The residual vector; ``depth`` the obstacle depths at th if known."""
        rd = (np.sqrt(self.wd)[:, None] * (P - self.q) / self.u).ravel()
        rn = np.sqrt(self.wn) * (1.0 + (U * self.m).sum(axis=1))
        rp = np.sqrt(self.wp) * (th - self.prior) / self.scale
        if self.obstacle is None:
            return np.concatenate([rd, rn, rp])
        d = self.depths(th)[0] if depth is None else depth
        return np.concatenate([rd, rn, rp, np.sqrt(self.wi) * d / self.u])

    def residual_jacobian(self, x):
        th = self.full(x)
        P, U, JP, JU = self.rig.jacobians(th, self.bind)
        n, D = len(P), self.rig.n_dofs
        Jd = (np.sqrt(self.wd)[:, None, None] / self.u * JP.transpose(0, 2, 1)).reshape(3 * n, D)
        Jn = np.sqrt(self.wn)[:, None] * (JU * self.m[:, None, :]).sum(axis=2)
        Jp = np.diag(np.sqrt(self.wp) / self.scale)
        blocks, d = [Jd, Jn, Jp], None
        if self.obstacle is not None:                    # d depth / d theta = -n_out . dP/dtheta, inside only
            d, nv = self.depths(th)
            Ji = np.zeros((len(d), D))
            k = np.flatnonzero(d > 0)
            if len(k):
                _, _, JPk, _ = self.rig.jacobians(th, self.rig.vertex_binding(k))
                Ji[k] = -np.sqrt(self.wi) / self.u * np.einsum("kc,kdc->kd", nv[k], JPk)
            blocks.append(Ji)
        J = np.vstack(blocks)[:, self.free]
        return self._res(th, P, U, d), J


@dataclass
class SolveRequest:
    """Everything one grasp solve needs (the arguments of :func:`solve`),
    gathered once — e.g. from Blender by the Solve Grasp operator — and run
    in a batch job or on the modal operator's worker thread."""
    rig: object
    hand_faces: np.ndarray
    hand_bary: np.ndarray
    target_xyz: np.ndarray
    target_normals: np.ndarray
    theta0: np.ndarray = None
    prior: np.ndarray = None
    weights: dict = None
    locked: object = None
    method: str = GRASP.method
    max_iter: int = GRASP.max_iter
    length_unit: float = GRASP.length_unit
    obstacle: object = None

    def __post_init__(self):
        check_options(self.method, self.max_iter)
        self.length_unit = args.positive("length_unit", self.length_unit)
        if getattr(self.rig, "n_dofs", None) is None:
            raise ContactEditError(f"rig must be a solvers.rig.Rig, got {type(self.rig).__name__}")
        locked_mask(self.locked, self.rig.n_dofs)

    def kwargs(self):
        return {f: getattr(self, f) for f in self.__dataclass_fields__}

    def solve(self, **extra):
        """:func:`solve` with these arguments (``extra``: callback, stop_flag...)."""
        return solve(**self.kwargs(), **extra)

    def objective(self):
        """The :class:`GraspObjective` of this request (for a solver driven
        step by step, e.g. ``solvers.live.LMStepper``)."""
        return GraspObjective(self.rig, self.hand_faces, self.hand_bary, self.target_xyz, self.target_normals,
                              self.theta0, self.prior, self.weights, self.locked, self.length_unit,
                              self.obstacle)


def solve(rig, hand_faces, hand_bary, target_xyz, target_normals, theta0=None, prior=None,
          weights=None, locked=None, method=GRASP.method, max_iter=GRASP.max_iter, callback=None,
          length_unit=GRASP.length_unit, gradient="analytic", fd_step=1e-6, ftol_rel=1e-10, xtol_rel=1e-9,
          stop_flag=None, obstacle=None):
    """Pose the rig so its contact points meet their targets (Eq. 5.1).

    ``hand_faces``/``hand_bary``: surface points of the rig's rest skin;
    ``target_xyz``/``target_normals``: the paired object points (world,
    scene units) and their outward normals.  ``theta0`` start (default
    ``rig.rest_theta``), ``prior`` theta_P (default ``rig.rest_theta``),
    ``weights`` {'distance', 'normal', 'prior'} scalars or per-point /
    per-DOF arrays and 'intersection' a scalar (with ``obstacle``, a
    :class:`~solvers.solid.Solid` in world space: the skin kept out of
    it), ``locked`` DOF indices or a bool mask kept at theta0.
    ``method``: one of METHODS; ``gradient`` 'analytic' or 'forward'
    (finite differences, step ``fd_step`` per DOF, NLopt LD_* methods).
    ``callback(theta, total, evaluation)`` is called after every
    evaluation; returning True stops the solve (best point kept).
    ``max_iter`` bounds evaluations (NLopt) or iterations (LM).
    """
    check_options(method, max_iter, gradient)
    fd_step = args.number("fd_step", fd_step, lo=0.0, hi=1.0, lo_open=True)
    ftol_rel = args.number("ftol_rel", ftol_rel, lo=0.0, hi=1.0)
    xtol_rel = args.number("xtol_rel", xtol_rel, lo=0.0, hi=1.0)
    if callback is not None and not callable(callback):
        raise ContactEditError(f"callback must be callable, got {type(callback).__name__}")
    if stop_flag is not None and not callable(getattr(stop_flag, "is_set", None)):
        raise ContactEditError("stop_flag must be a threading.Event (anything with is_set())")
    obj = GraspObjective(rig, hand_faces, hand_bary, target_xyz, target_normals, theta0, prior,
                         weights, locked, length_unit, obstacle)
    x0 = np.clip(obj.theta0[obj.free], obj.lower, obj.upper)
    f0 = obj.terms(obj.full(x0))
    if not np.isfinite(f0["total"]):
        bad = [k for k in f0 if k != "total" and not np.isfinite(f0[k])]
        raise ContactEditError(f"The objective is not finite at the start pose ({', '.join(bad)} term): "
                               "check the targets, the weights and the length unit")
    obj.n_eval = 0
    t0 = time.perf_counter()
    history = []
    if method == "LM":
        x, status, iters = _solve_lm(obj, x0, max_iter, callback, history)
    else:
        x, status, iters = _solve_nlopt(obj, x0, method, max_iter, callback, history, gradient,
                                        fd_step, ftol_rel, xtol_rel, stop_flag)
    elapsed = time.perf_counter() - t0
    theta = obj.full(x)
    P, U = rig.skin(theta, obj.bind)
    terms = obj.terms(theta, (P, U))
    d = np.linalg.norm(P - obj.q, axis=1)
    return GraspResult(theta=theta, objective=terms, iterations=iters, evaluations=obj.n_eval,
                       time=elapsed, status=status, method=method,
                       contact_distance={"mean": float(d.mean()), "max": float(d.max())},
                       normal_alignment=float(-(U * obj.m).sum(axis=1).mean()), history=history,
                       max_depth=None if obj.obstacle is None else float(obj.depths(theta)[0].max()))
