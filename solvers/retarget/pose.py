# SPDX-License-Identifier: GPL-3.0-or-later
"""The per-frame retargeting pose solve (thesis Eq. 6.3-6.7).

    theta_f* = argmin  lambda_m Gamma_M + lambda_c Gamma_C + lambda_t Gamma_T + lambda_j Gamma_J
               s.t.    theta_L <= theta <= theta_U

as squared residuals with their analytic Jacobian (from the rig's
``jacobians``), solved by projected Levenberg-Marquardt
(``solvers.live.LMStepper``) from a warm start:

* markers  Gamma_M: sqrt(w) (p_i(theta) - x_i) / u, 3 rows per marker point;
* contacts Gamma_C: sqrt(w) (p_c - q_c) / u (3 rows) and sqrt(w) (1 + n_h . n_o);
  with the L1 contact loss (``problem.contact_loss``, the default) the
  distance rows are reweighted (IRLS) so their squares sum to
  sum w |p_c - q_c| / u, see :func:`solve_frame`;
* table    Gamma_T: sqrt(w) max(0, -sdf(p_s)) / u over the sampled target
  vertices, with the box SDF gradient;
* object   sqrt(w) max(0, n . (c - p_v)) / u over the target vertices found
  inside the object (``problem.ObjectMotion``), each against the tangent plane
  (c, n) of its nearest surface point when found (not in the thesis);
* prior    Gamma_J: sqrt(w) (theta_j - prior_j) / s_j on the non-root DOFs
  (s_j = 1 for rotations, u for locations);
* key vectors (DexPilot baseline): sqrt(w) (p_task - p_origin - v) / u.

Bounds are the rig's, except that a rotation DOF with a full-circle range
(a root's -pi..pi) is periodic: it may move within +-pi of its start, so a
motion turning through +-pi is followed and comes out unwrapped
(continuous over the frames, possibly beyond +-pi).

For speed a representative subset of at most ``max_pairs`` contacts is
solved (``solvers.live.subset``: farthest-point samples per group, weights
rescaled so each group keeps its total weight); the result reports the
FULL set's contact distance at the solution.  Likewise Gamma_T starts
with the problem's vertex samples near the table at the seed, and target
vertices found below the table after a solve join it for a warm re-solve
(up to ``TABLE_ROUNDS``), and so do target vertices found inside the
object (with the object weight > 0).  Units: see ``problem``.

``method='authors'``: the thesis authors' setup as in their code:
unsquared distances (cm), an L1 prior (weight 50 per radian) on the
non-root DOFs, unit weights, NLopt LD_MMA with forward differences (step
1e-3 in theta units), 100 evaluations, xtol 1e-4, no bounds, all pairs.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from ..binding import Binding
from ..live import LMStepper, subset
from .problem import CONTACT_LOSSES as LOSSES

MAX_PAIRS = 160                 # contacts solved per frame (representative subset)
MAX_ITER = 40                   # LM iterations per frame
FTOL = 1e-8                     # relative decrease at which LM stops
TABLE_ROUNDS = 3                # re-solves adding target vertices found below the table
TABLE_MARGIN = 0.01             # sampled vertices nearer to the table than this (scene units) start in Gamma_T
METHODS = ("LM", "authors")
IRLS_ROUNDS = 1                 # L1: reweighted re-solves after the L2 solve (2: -0.04 mm for +40 % time)
IRLS_ITER = 5                   # LM iterations per reweighted re-solve (warm; 10 gives the same to 0.001 mm)
IRLS_EPS = 0.05                 # L1: distances below this (in length units: 0.5 mm) weigh as this


@dataclass
class FrameResult:
    """One frame's solve: ``theta`` (D,), objective ``terms`` per term (and
    'total', squared form), LM ``iterations``, wall ``time`` (s), ``status``,
    ``pairs`` solved, the full contact set's ``contact_distance``
    (mean/max, scene units) and ``normal_alignment`` (mean -n_h . n_o), and
    the solve's ``cpu`` seconds."""
    theta: np.ndarray
    terms: dict
    iterations: int
    time: float
    status: str = ""
    pairs: int = 0
    contact_distance: dict = field(default_factory=dict)
    normal_alignment: float = float("nan")
    cpu: float = 0.0                # CPU seconds of this process (the per-core cost under a loaded machine)


def root_window(problem, theta0, free):
    """(lower, upper) bounds of the DOFs ``free`` for a solve from
    ``theta0``: the rig's, except on the floating root, which follows the
    source wherever it goes.  A full-circle rotation range (a root's
    -pi..pi) is periodic: a window of +-pi around the start, so a motion can
    turn through +-pi (the result is unwrapped, continuous in time).  The
    root's location DOFs get a window of their own width (scene units, about
    four hand sizes) centred on the start: the rig's box is about the
    armature's rest (the grasp solver's workspace), and a source motion
    that reaches past it would otherwise leave the root stuck on its bound
    until the contacts pull it off in one jump."""
    rig = problem.rig
    lo, hi = rig.lower[free].copy(), rig.upper[free].copy()
    start = theta0[free]
    kind = np.array([rig.dofs[k].kind for k in free])
    circle = (kind == "rot") & (hi - lo >= 2 * np.pi - 1e-9)
    lo[circle], hi[circle] = start[circle] - np.pi, start[circle] + np.pi
    slide = (kind == "loc") & np.isin(free, problem.root_dofs) & np.isfinite(hi - lo)
    half = 0.5 * (hi - lo)[slide]
    lo[slide], hi[slide] = start[slide] - half, start[slide] + half
    return lo, hi


class PoseObjective:
    """Eq. 6.3 of frame ``f`` on the free DOFs (``x = theta[free]``); the
    interface ``LMStepper`` drives (residuals, residual_jacobian, full,
    theta0, free, lower, upper)."""

    def __init__(self, problem, f, theta0, prior, free=None, max_pairs=MAX_PAIRS, seed=0, table_rows=None,
                 object_rows=None, pair_scale=None):
        rig = self.rig = problem.rig
        self.problem = problem
        F = problem.n_frames
        self.f = args.number("frame", f, lo=0, hi=F - 1, integer=True)
        self.theta0 = rig.check_theta(theta0).copy()
        self.prior = rig.check_theta(prior).copy()
        D = rig.n_dofs
        if free is None:
            mask = np.ones(D, bool)
            mask[problem.locked] = False
        else:
            fr = np.asarray(free)
            mask = fr.astype(bool).copy() if fr.dtype == bool and fr.shape == (D,) else np.zeros(D, bool)
            if fr.dtype != bool:
                mask[args.indices("free", fr.reshape(-1), D, "DOFs")] = True
        self.free = np.flatnonzero(mask)
        if len(self.free) == 0:
            raise ContactEditError("No DOF is free to solve")
        self.lower, self.upper = root_window(problem, self.theta0, self.free)
        u = self.u = problem.length_unit
        w = problem.weights
        # --- rows: markers | key origins | key tasks | table vertices | object vertices | contacts
        Xf, Nf, Wf = problem.fixed_rows()
        m = len(problem.marker_faces)
        kv = problem.key_vectors
        k = 0 if kv is None else len(kv.origin_faces)
        if problem.table is None:
            table_rows = np.zeros(0, np.int64)
        elif table_rows is None:
            table_rows = problem.table_vertices
        self.table_rows = table_rows = np.unique(np.asarray(table_rows, np.int64))
        t = len(table_rows)
        orows = object_rows if object_rows is not None else (np.zeros(0, np.int64), np.zeros((0, 3)),
                                                             np.zeros((0, 3)))
        self.object_rows = orows
        o_n = len(orows[0])
        fc = problem.contacts[self.f]
        self.all_contacts = fc
        if len(fc) and max_pairs is not None and len(fc) > max_pairs:
            keep, factor = problem._cache.get(("subset", self.f, max_pairs), (None, None))
            if keep is None:
                X = rig.binding(fc.hand_faces, fc.hand_bary).X
                keep, factor = subset(X, fc.groups, max_pairs, seed=seed)
                problem._cache[("subset", self.f, max_pairs)] = (keep, factor)
        else:
            keep, factor = np.arange(len(fc)), np.ones(len(fc))
        c = len(keep)
        rows = [(Xf, Nf, Wf)]
        if t:
            bt = rig.vertex_binding(table_rows)
            rows.append((bt.X, bt.N, bt.W))
        if o_n:
            bo = rig.vertex_binding(orows[0])
            rows.append((bo.X, bo.N, bo.W))
        if c:
            bc = rig.binding(fc.hand_faces[keep], fc.hand_bary[keep])
            rows.append((bc.X, bc.N, bc.W))
        X, N, W = (np.concatenate([r[i] for r in rows]) for i in range(3))
        if len(X) == 0:
            raise ContactEditError(f"Frame {self.f} has no markers, contacts or table samples to solve for")
        self.bind = Binding(X, N, W)
        self.sl = {}
        o = 0
        for name, n in (("marker", m), ("origin", k), ("task", k), ("table", t), ("object", o_n), ("contact", c)):
            self.sl[name] = slice(o, o + n)
            o += n
        self.x_marker = problem.marker_xyz[self.f]
        self.s_marker = np.sqrt(w["marker"] * problem.marker_weights)
        if k:
            self.v_target = kv.targets[self.f]
            self.s_vector = np.sqrt(w["vector"] * kv.weights[self.f])
        self.s_table = np.sqrt(w["table"])
        self.s_object = np.sqrt(w.get("object", 0.0))
        self.q = fc.object_xyz[keep]
        self.n_obj = fc.object_normals[keep]
        pw = fc.weights[keep] * factor
        self.pair_w = pw
        self.s_norm = np.sqrt(w["normal"] * pw)
        self.pairs = c
        self.set_pair_scale(pair_scale)
        self.a_tangent = float(np.sqrt(w.get("tangent", 1.0)))
        self.scale = np.array([u if d.kind == "loc" else 1.0 for d in rig.dofs])
        self.prior_dofs = np.flatnonzero(problem.free_prior)
        self.s_prior = np.sqrt(w["prior"]) / self.scale[self.prior_dofs]
        self.n_eval = 0
        self.pairs = c

    # ------------------------------------------------------------ evaluation
    def full(self, x):
        th = self.theta0.copy()
        th[self.free] = np.clip(x, self.lower, self.upper)
        return th

    def _parts(self, th, P, U):
        """Residual blocks (name -> (rows,) array) at theta with posed P, U."""
        s, u = self.sl, self.u
        out = {"marker": (self.s_marker[:, None] * (P[s["marker"]] - self.x_marker) / u).ravel()}
        if s["origin"].stop > s["origin"].start:
            v = P[s["task"]] - P[s["origin"]]
            out["vector"] = (self.s_vector[:, None] * (v - self.v_target) / u).ravel()
        if s["table"].stop > s["table"].start:
            d = self.problem.table.sdf(P[s["table"]])
            out["table"] = self.s_table * np.maximum(-d, 0.0) / u
        if s["object"].stop > s["object"].start:
            _, C, n = self.object_rows
            out["object"] = self.s_object * np.maximum(((C - P[s["object"]]) * n).sum(axis=1), 0.0) / u
        Pc, Uc = P[s["contact"]], U[s["contact"]]
        out["distance"] = (self.s_dist[:, None] * self._slide(Pc - self.q) / u).ravel()
        out["normal"] = self.s_norm * (1.0 + (Uc * self.n_obj).sum(axis=1))
        out["prior"] = self.s_prior * (th[self.prior_dofs] - self.prior[self.prior_dofs])
        return out

    def _slide(self, d):
        """The contact offsets (c, 3) or their Jacobians (c, 3, D) with the
        component tangent to the object scaled by ``a`` = sqrt(tangent):
        a d + (1 - a) (n_o . d) n_o (a = 1: the plain L2 distance)."""
        a = self.a_tangent
        if a == 1.0:
            return d
        n = self.n_obj if d.ndim == 2 else self.n_obj[:, :, None]
        return a * d + (1.0 - a) * (d * n).sum(axis=1, keepdims=True) * n

    def set_pair_scale(self, scale):
        """Factors (c,) on the squared weights of the contact-distance rows
        (the IRLS weights of the L1 loss; None: 1, the L2 loss)."""
        w = self.problem.weights
        sc = np.ones(self.pairs) if scale is None else args.array("pair_scale", scale, (self.pairs,))
        self.pair_scale = scale
        self.s_dist = np.sqrt(w["distance"] * self.pair_w * sc)

    @property
    def distance_rows(self):
        """The slice of the contact-distance rows (3 per pair) in
        :meth:`residuals` (after them: the normal rows and the prior)."""
        c, p = self.pairs, len(self.prior_dofs)
        return slice(-(4 * c + p), -(c + p)) if c else slice(0, 0)

    def contact_distances(self, theta):
        """(c,) distances |p_c - q_c| (scene units) of the solved pairs at theta."""
        P = self.rig.skin(theta, self.bind)[0][self.sl["contact"]]
        return np.linalg.norm(P - self.q, axis=1)

    def residuals(self, x):
        self.n_eval += 1
        th = self.full(x)
        P, U = self.rig.skin(th, self.bind)
        return np.concatenate(list(self._parts(th, P, U).values()))

    def residual_jacobian(self, x):
        th = self.full(x)
        P, U, JP, JU = self.rig.jacobians(th, self.bind)
        s, u = self.sl, self.u
        D = self.rig.n_dofs
        parts = self._parts(th, P, U)
        JPt = JP.transpose(0, 2, 1)                                   # (n, 3, D)
        blocks = [(self.s_marker[:, None, None] / u * JPt[s["marker"]]).reshape(-1, D)]
        if "vector" in parts:
            blocks.append((self.s_vector[:, None, None] / u * (JPt[s["task"]] - JPt[s["origin"]])).reshape(-1, D))
        if "table" in parts:
            Pt = P[s["table"]]
            g = self.problem.table.sdf_grad(Pt)
            pen = (parts["table"] > 0)[:, None]
            blocks.append(np.where(pen, -self.s_table / u * (JP[s["table"]] * g[:, None, :]).sum(axis=2), 0.0))
        if "object" in parts:
            pen = (parts["object"] > 0)[:, None]
            n = self.object_rows[2]
            blocks.append(np.where(pen, -self.s_object / u * (JP[s["object"]] * n[:, None, :]).sum(axis=2), 0.0))
        blocks.append((self.s_dist[:, None, None] / u * self._slide(JPt[s["contact"]])).reshape(-1, D))
        blocks.append(self.s_norm[:, None] * (JU[s["contact"]] * self.n_obj[:, None, :]).sum(axis=2))
        Jp = np.zeros((len(self.prior_dofs), D))
        Jp[np.arange(len(self.prior_dofs)), self.prior_dofs] = self.s_prior
        blocks.append(Jp)
        return np.concatenate(list(parts.values())), np.vstack(blocks)[:, self.free]

    def terms(self, theta, posed=None):
        """Objective per term (sum of squared residuals) and 'total';
        ``posed`` = (P, U) of ``bind`` at theta if already skinned."""
        P, U = self.rig.skin(theta, self.bind) if posed is None else posed
        out = {k: float(r @ r) for k, r in self._parts(theta, P, U).items()}
        out["total"] = float(sum(out.values()))
        return out

    # ------------------------------------------------- the authors' objective
    def value_grad(self, x, need_grad=False):
        """The authors' unsquared objective (value only: they use forward
        differences): sum |p - x| / u + sum (|p - q| / u + (1 + n_h . n_o))
        + sum max(0, -sdf) / u + 50 sum |theta_j - prior_j| (non-root)."""
        if need_grad:
            raise ContactEditError("The authors' setup uses finite differences (gradient='forward')")
        self.n_eval += 1
        th = self.full(x)
        P, U = self.rig.skin(th, self.bind)
        s, u = self.sl, self.u
        f = float(np.linalg.norm(P[s["marker"]] - self.x_marker, axis=1) @ (self.s_marker ** 2)) / u
        if s["table"].stop > s["table"].start:
            f += float(np.maximum(-self.problem.table.sdf(P[s["table"]]), 0.0).sum()) / u
        Pc, Uc = P[s["contact"]], U[s["contact"]]
        f += float(np.linalg.norm(Pc - self.q, axis=1) @ self.pair_w) / u
        f += float((1.0 + (Uc * self.n_obj).sum(axis=1)) @ self.pair_w)
        f += 50.0 * float(np.abs(th[self.prior_dofs] - self.prior[self.prior_dofs]).sum())
        return f, None


def skin_matrices(rig, theta):
    """The world skinning matrices of the rig at theta (one FK), for posing
    several bindings at once."""
    if hasattr(rig, "skin_matrices"):
        return rig.skin_matrices(theta)[0]
    return rig.model.matrices(rig.check_theta(theta))


def posed(K, bind):
    """(P, unit normals) of a Binding under the skinning matrices K."""
    _, P, M = bind.pose(K)
    return P, M / np.linalg.norm(M, axis=1, keepdims=True)


def table_active(problem, theta):
    """The sampled table vertices within ``TABLE_MARGIN`` of the table at
    theta (the rows Gamma_T starts with)."""
    if problem.table is None:
        return None
    bind, _ = problem.table_samples()
    d = problem.table.sdf(problem.rig.skin(theta, bind)[0])
    return problem.table_vertices[d < TABLE_MARGIN]


def table_missed(problem, K, rows):
    """Target vertices below the table under the skinning matrices K that
    are not in ``rows`` (the whole skin is checked only when a sample is
    nearer to the table than the samples' covering radius)."""
    if problem.table is None:
        return np.zeros(0, np.int64)
    bind, cover = problem.table_samples()
    if problem.table.sdf(posed(K, bind)[0]).min() > 1.5 * cover:
        return np.zeros(0, np.int64)
    skin = problem._cache.get("skin")
    if skin is None:
        skin = problem._cache["skin"] = problem.rig.vertex_binding()
    pen = np.flatnonzero(problem.table.sdf(skin.pose(K)[1]) < 0.0)
    return np.setdiff1d(pen, rows)


def object_missed(problem, f, K, rows):
    """(vertices, nearest surface points, outward normals) of the target
    vertices inside the object at frame ``f`` under the skinning matrices
    K that are not in ``rows`` (empty without a solid or object weight)."""
    none = (np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)))
    if problem.solid is None or not problem.weights.get("object", 0.0) > 0:
        return none
    skin = problem._cache.get("skin")
    if skin is None:
        skin = problem._cache["skin"] = problem.rig.vertex_binding()
    idx, C, n = problem.solid.penetration(f, skin.pose(K)[1])
    keep = ~np.isin(idx, rows)
    return idx[keep], C[keep], n[keep]


def contact_error(rig, contacts, theta, K=None):
    """(mean, max) distance (scene units) and mean normal alignment
    -n_h . n_o of ALL pairs of a :class:`FrameContacts` at theta (NaN
    without pairs); ``K``: the skinning matrices at theta if known."""
    if not len(contacts):
        return {"mean": float("nan"), "max": float("nan")}, float("nan")
    bind = rig.binding(contacts.hand_faces, contacts.hand_bary)
    P, U = rig.skin(theta, bind) if K is None else posed(K, bind)
    d = np.linalg.norm(P - contacts.object_xyz, axis=1)
    return {"mean": float(d.mean()), "max": float(d.max())}, float(-(U * contacts.object_normals).sum(axis=1).mean())


def irls_scale(d, u):
    """The IRLS factors (c,) on the contact-distance rows for the L1 loss:
    ``u / max(d, IRLS_EPS u)`` with ``d`` (c,) the pairs' distances at the
    last solve (scene units) and ``u`` the length unit, so a row's square
    w |p - q|^2 / u^2 becomes w |p - q| / u (unsquared, in length units)."""
    return u / np.maximum(np.asarray(d, float), IRLS_EPS * u)


def solve_frame(problem, f, theta0, prior, free=None, method="LM", max_pairs=MAX_PAIRS, max_iter=MAX_ITER,
                ftol=FTOL, lam=1e-3, loss=None, irls=None):
    """Solve Eq. 6.3 for frame ``f`` from ``theta0`` (D,) with the prior
    ``prior`` (D,) on the non-root DOFs; ``free``: DOF indices or a (D,)
    bool mask to solve (default: all DOFs but ``problem.locked``).
    ``method``: 'LM' (ours) or 'authors' (see the module docstring).
    ``max_pairs``: contact subset size (None: all pairs).  ``loss``: the
    contact-distance loss, 'l2' or 'l1' (default ``problem.contact_loss``;
    L1 by IRLS: the L2 solve, then ``irls`` (default ``IRLS_ROUNDS``)
    warm re-solves with each pair's distance row weighted by
    :func:`irls_scale` at the previous solution, none when every pair is
    within ``IRLS_EPS`` already; the reported ``terms`` are of the last,
    reweighted objective).  Returns a :class:`FrameResult`."""
    args.choice("method", method, METHODS)
    t0, c0 = time.perf_counter(), time.process_time()
    if not (len(problem.marker_faces) or problem.key_vectors is not None
            or len(problem.contacts[args.number("frame", f, lo=0, hi=problem.n_frames - 1, integer=True)])):
        theta = problem.rig.check_theta(theta0).copy()           # no marker, key vector or contact this frame
        return FrameResult(theta=theta, terms={"total": 0.0}, iterations=0, time=0.0, status="nothing to solve")
    if method == "authors":
        obj = PoseObjective(problem, f, theta0, prior, free, max_pairs=None)
        obj.lower = np.full(len(obj.free), -np.inf)
        obj.upper = np.full(len(obj.free), np.inf)
        from ..backends import solve_nlopt
        x, status, _ = solve_nlopt(obj, obj.theta0[obj.free], "LD_MMA", 100, None, [], "forward", 1e-3,
                                   0.0, 1e-4, None)
        iterations = obj.n_eval
        theta = obj.full(x)
        K = skin_matrices(problem.rig, theta)
    else:
        max_iter = args.number("max_iter", max_iter, lo=1, hi=10_000, integer=True)
        loss = args.choice("loss", problem.contact_loss if loss is None else loss, LOSSES)
        reweights = (IRLS_ROUNDS if irls is None else args.number("irls", irls, lo=0, hi=100, integer=True)) \
            if loss == "l1" and problem.weights["distance"] > 0 else 0
        rows, iterations, th0, orows, scale, x0 = table_active(problem, theta0), 0, theta0, None, None, None
        for rw in range(reweights + 1):
            for _ in range(TABLE_ROUNDS):
                obj = PoseObjective(problem, f, th0, prior, free, max_pairs=max_pairs, table_rows=rows,
                                    object_rows=orows, pair_scale=scale)
                lm = LMStepper(obj, obj.theta0[obj.free] if x0 is None else x0[obj.free], lam=lam,
                               max_iter=max_iter if rw == 0 else IRLS_ITER, ftol=ftol)
                while lm.iterate() == "running":
                    pass
                theta, status, x0 = lm.theta, lm.status, None
                iterations += lm.iterations
                K = skin_matrices(problem.rig, theta)
                new = table_missed(problem, K, obj.table_rows)
                onew = object_missed(problem, f, K, obj.object_rows[0])
                if not len(new) and not len(onew[0]):
                    break
                rows, th0 = np.concatenate([obj.table_rows, new]), theta
                orows = tuple(np.concatenate([a, b]) for a, b in zip(obj.object_rows, onew))
            d = obj.contact_distances(theta) if rw < reweights and obj.pairs else np.zeros(0)
            if not (d > IRLS_EPS * problem.length_unit).any():
                break                    # every pair within IRLS_EPS (or none): L1 and L2 agree
            # reweight and re-solve from here (the periodic root window stays where it was)
            rows, orows, x0 = obj.table_rows, obj.object_rows, theta
            scale = irls_scale(d, problem.length_unit)
    elapsed, cpu = time.perf_counter() - t0, time.process_time() - c0
    dist, align = contact_error(problem.rig, obj.all_contacts, theta, K)
    return FrameResult(theta=theta, terms=obj.terms(theta, posed(K, obj.bind)), iterations=iterations,
                       time=elapsed, status=status, pairs=obj.pairs, contact_distance=dist,
                       normal_alignment=align, cpu=cpu)
