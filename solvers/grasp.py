# SPDX-License-Identifier: GPL-3.0-or-later
"""The grasp solver: thesis Eq. 5.1 over all paired contact points.

    f(theta) = sum_i w_d,i lambda_d |p_o,i - p_h,i(theta)|^2 / u^2
             + sum_i w_n,i lambda_n (1 + n_h,i(theta) . n_o,i)^2
             + sum_j lambda_p ((theta_j - theta_P,j) / s_j)^2,
    theta_L <= theta <= theta_U.

Units: positions in scene units, divided by the length unit ``u``
(``length_unit``, default 0.01 = centimetres in a metre scene, the units
the thesis' Table 5.1 weights were tuned in); normals dimensionless;
rotation DOFs in radians (s_j = 1), location DOFs in units of u (s_j = u).
Default weights (Table 5.1, area contacts): lambda_d = 1, lambda_n = 1,
lambda_p = 10.

NLopt specifics: the objective is scaled by 1/f(theta0), the
gradient is written in place, exceptions in the objective are stored and
re-raised, the best point is tracked by us, and BOBYQA's steps are clipped
into the bounds (SLSQP quits after one evaluation when f(theta0) is large;
an exception in the callback becomes a generic NLopt failure; force_stop
and roundoff raise; BOBYQA may step outside the bounds).
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ..contact_edit import args
from ..contact_edit.errors import ContactEditError
from .defaults import GRASP

DEFAULT_WEIGHTS = {"distance": GRASP.weight_distance, "normal": GRASP.weight_normal,
                   "prior": GRASP.weight_prior}
METHODS = ("LD_SLSQP", "LD_LBFGS", "LD_MMA", "LN_BOBYQA", "LM")
GRADIENTS = ("analytic", "forward")
MAX_ITER = 10_000_000          # evaluations / iterations a solve may be asked for
MAX_TARGET_REACH = 1e4         # targets farther than this many rig sizes from the skin are refused


def check_bounds(rig, lower, upper, free=None):
    """Refuse inverted or NaN DOF bounds, naming the DOF."""
    names = rig.dof_names()
    idx = np.arange(len(lower)) if free is None else np.asarray(free)
    try:
        args.bounds("DOF bounds", lower, upper)
    except ContactEditError:
        lo, hi = np.asarray(lower, float), np.asarray(upper, float)
        bad = np.flatnonzero(np.isnan(lo) | np.isnan(hi) | (lo > hi))
        k = int(idx[bad[0]]) if len(bad) else 0
        raise ContactEditError(
            f"The bounds of DOF {names[k]!r} are invalid (lower {lo[bad[0]]:g} > upper {hi[bad[0]]:g} or "
            f"NaN): each DOF needs lower <= upper; fix the rig's limits") from None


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

    def summary(self):
        """A JSON-friendly dict of the result (theta as a list)."""
        return {"method": self.method, "status": self.status, "iterations": self.iterations,
                "evaluations": self.evaluations, "time_s": self.time,
                "objective": self.objective, "contact_distance": self.contact_distance,
                "normal_alignment": self.normal_alignment, "theta": self.theta.tolist()}


class GraspObjective:
    """Eq. 5.1 on the free DOFs of a rig; ``x`` = theta[free]."""

    def __init__(self, rig, hand_faces, hand_bary, target_xyz, target_normals, theta0=None,
                 prior=None, weights=None, locked=None, length_unit=GRASP.length_unit):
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
            raise ContactEditError(f"weights must be a dict with keys distance, normal, prior, got "
                                   f"{type(weights).__name__}")
        if weights:
            unknown = set(weights) - set(w)
            if unknown:
                raise ContactEditError(f"Unknown weight {sorted(unknown)[0]!r}: use distance, normal, prior")
            w.update(weights)
        self.wd = self._weight(w["distance"], n, "distance")
        self.wn = self._weight(w["normal"], n, "normal")
        self.wp = self._weight(w["prior"], rig.n_dofs, "prior")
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
        t["total"] = t["distance"] + t["normal"] + t["prior"]
        return t

    def value_grad(self, x, need_grad=True):
        th = self.full(x)
        self.n_eval += 1
        if not need_grad:
            return self.terms(th)["total"], None
        def loss(P, U):
            e, a, fd, fn = self._contact(P, U)
            return fd + fn, (2.0 / self.u ** 2) * self.wd[:, None] * e, 2.0 * (self.wn * a)[:, None] * self.m

        f, g = self.rig.skin_vjp(th, self.bind, loss)
        dp = (th - self.prior) / self.scale
        f += float(self.wp @ dp ** 2)
        g = g + 2.0 * self.wp * dp / self.scale
        return f, g[self.free]

    def residuals(self, x):
        self.n_eval += 1
        th = self.full(x)
        P, U = self.rig.skin(th, self.bind)
        return self._res(th, P, U)

    def _res(self, th, P, U):
        rd = (np.sqrt(self.wd)[:, None] * (P - self.q) / self.u).ravel()
        rn = np.sqrt(self.wn) * (1.0 + (U * self.m).sum(axis=1))
        rp = np.sqrt(self.wp) * (th - self.prior) / self.scale
        return np.concatenate([rd, rn, rp])

    def residual_jacobian(self, x):
        th = self.full(x)
        P, U, JP, JU = self.rig.jacobians(th, self.bind)
        n, D = len(P), self.rig.n_dofs
        Jd = (np.sqrt(self.wd)[:, None, None] / self.u * JP.transpose(0, 2, 1)).reshape(3 * n, D)
        Jn = np.sqrt(self.wn)[:, None] * (JU * self.m[:, None, :]).sum(axis=2)
        Jp = np.diag(np.sqrt(self.wp) / self.scale)
        J = np.vstack([Jd, Jn, Jp])[:, self.free]
        return self._res(th, P, U), J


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


def solve(rig, hand_faces, hand_bary, target_xyz, target_normals, theta0=None, prior=None,
          weights=None, locked=None, method=GRASP.method, max_iter=GRASP.max_iter, callback=None,
          length_unit=GRASP.length_unit, gradient="analytic", fd_step=1e-6, ftol_rel=1e-10, xtol_rel=1e-9,
          stop_flag=None):
    """Pose the rig so its contact points meet their targets (Eq. 5.1).

    ``hand_faces``/``hand_bary``: surface points of the rig's rest skin;
    ``target_xyz``/``target_normals``: the paired object points (world,
    scene units) and their outward normals.  ``theta0`` start (default
    ``rig.rest_theta``), ``prior`` theta_P (default ``rig.rest_theta``),
    ``weights`` {'distance', 'normal', 'prior'} scalars or per-point /
    per-DOF arrays, ``locked`` DOF indices or a bool mask kept at theta0.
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
                         weights, locked, length_unit)
    x0 = np.clip(obj.theta0[obj.free], obj.lower, obj.upper)
    f0 = obj.terms(obj.full(x0))
    if not np.isfinite(f0["total"]):
        bad = [k for k in ("distance", "normal", "prior") if not np.isfinite(f0[k])]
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
                       normal_alignment=float(-(U * obj.m).sum(axis=1).mean()), history=history)


def check_options(method, max_iter, gradient="analytic"):
    """The solver options: a known method and gradient, 1 <= max_iter <= MAX_ITER (an integer)."""
    if not isinstance(method, str) or method not in METHODS:
        raise ContactEditError(f"Unknown solver {method!r}; choose one of {', '.join(METHODS)}")
    args.choice("gradient", gradient, GRADIENTS)
    args.number("max_iter", max_iter, lo=1, hi=MAX_ITER, integer=True)


def locked_mask(locked, n):
    """Bool mask (n,) of locked DOFs from None, a bool mask (n,) or DOF
    indices; indices are never wrapped (-1) or truncated (0.7)."""
    lock = np.zeros(n, bool)
    if locked is None:
        return lock
    try:
        a = np.asarray(locked)
    except (TypeError, ValueError):
        raise ContactEditError(f"locked must be DOF indices or a bool mask, got {locked!r}") from None
    if a.dtype == bool:
        if a.shape != (n,):
            raise ContactEditError(f"The locked mask needs one entry per DOF ({n}), got shape {a.shape}")
        return a.copy()
    if a.size == 0:
        return lock
    lock[args.indices("locked", a.reshape(-1), n, "DOFs")] = True
    return lock


def _rows3(name, a):
    try:
        x = np.asarray(a, float)
    except (TypeError, ValueError):
        raise ContactEditError(f"{name} must be a numeric (n, 3) array") from None
    if x.size == 0:
        return x.reshape(0, 3)
    if x.ndim != 2 or x.shape[1] != 3:
        raise ContactEditError(f"{name} must have shape (n, 3), got {x.shape}")
    return x


def _solve_nlopt(obj, x0, method, max_iter, callback, history, gradient, fd_step, ftol_rel,
                 xtol_rel, stop_flag):
    import nlopt
    alg = getattr(nlopt, method)
    n = len(x0)
    opt = nlopt.opt(alg, n)
    f0, _ = obj.value_grad(x0, need_grad=False)
    scale = 1.0 / max(f0, 1e-300)
    best = {"f": f0, "x": x0.copy()}
    failure = []

    def evaluate(x, grad):
        try:
            x = np.clip(x, obj.lower, obj.upper)
            if grad.size:
                if gradient == "analytic":
                    f, g = obj.value_grad(x)
                else:
                    f, _ = obj.value_grad(x, need_grad=False)
                    g = np.empty(n)
                    for k in range(n):
                        xk = x.copy()
                        xk[k] += fd_step
                        g[k] = (obj.value_grad(xk, need_grad=False)[0] - f) / fd_step
                grad[:] = g * scale
            else:
                f, _ = obj.value_grad(x, need_grad=False)
            if f < best["f"]:
                best["f"], best["x"] = f, x.copy()
            history.append((obj.n_eval, f))
            stop = callback(obj.full(x), f, obj.n_eval) if callback else False
            if stop or (stop_flag is not None and stop_flag.is_set()):
                opt.force_stop()
            return f * scale
        except Exception as e:          # NLopt would turn this into a generic failure
            failure.append(e)
            opt.force_stop()
            return np.inf

    opt.set_min_objective(evaluate)
    opt.set_lower_bounds(obj.lower)
    opt.set_upper_bounds(obj.upper)
    opt.set_maxeval(int(max_iter))
    opt.set_ftol_rel(ftol_rel)
    opt.set_xtol_rel(xtol_rel)
    if method == "LN_BOBYQA":
        opt.set_initial_step(np.minimum(0.1 * (obj.upper - obj.lower), 0.2))
    status = "success"
    try:
        opt.optimize(x0)
        code = opt.last_optimize_result()
        status = {nlopt.MAXEVAL_REACHED: "max_iter", nlopt.FTOL_REACHED: "converged",
                  nlopt.XTOL_REACHED: "converged", nlopt.SUCCESS: "converged",
                  nlopt.STOPVAL_REACHED: "converged",
                  nlopt.FORCED_STOP: "stopped"}.get(code, f"nlopt code {code}")
    except nlopt.ForcedStop:
        status = "stopped"
    except nlopt.RoundoffLimited:
        status = "roundoff_limited"
    except (ValueError, RuntimeError) as e:
        if not failure:                 # else: our own exception, re-raised below
            status = f"failed: {e}"
    if failure:
        e = failure[0]
        if isinstance(e, ContactEditError):
            raise e
        raise ContactEditError(f"The solver stopped on an error: {e}") from e
    if status.startswith("failed") and best["f"] >= f0:
        raise ContactEditError(f"The solver ({method}) {status}")
    return best["x"], status, obj.n_eval


def _solve_lm(obj, x0, max_iter, callback, history):
    try:
        from mujoco import minimize
    except ImportError:
        raise ContactEditError("The Levenberg-Marquardt solver needs the mujoco package") from None
    def residual(x):
        x = np.asarray(x, float)
        if x.ndim == 1:
            return obj.residuals(x)
        return np.stack([obj.residuals(x[:, j]) for j in range(x.shape[1])], axis=1)

    def jacobian(x, r):
        return obj.residual_jacobian(np.asarray(x, float).reshape(-1))[1]

    class _Stop(Exception):
        pass

    state = {"it": 0, "x": x0.copy()}

    def it_cb(trace):
        state["it"] = len(trace)
        last = trace[-1]
        x = np.asarray(last.candidate, float).reshape(-1)
        f = 2.0 * float(last.objective)          # mujoco's quadratic norm is |r|^2 / 2
        state["x"] = x
        history.append((len(trace), f))
        if callback and callback(obj.full(x), f, len(trace)):
            raise _Stop()

    try:
        x, trace = minimize.least_squares(x0.astype(float), residual, bounds=[obj.lower, obj.upper],
                                          jacobian=jacobian, max_iter=int(max_iter), verbose=0,
                                          iter_callback=it_cb, xtol=1e-8, gtol=1e-8)
        status = "converged" if len(trace) < max_iter else "max_iter"
        return np.asarray(x).reshape(-1), status, len(trace)
    except _Stop:
        return state["x"], "stopped", state["it"]
