# SPDX-License-Identifier: GPL-3.0-or-later
"""Trajectory refinement by finite acceleration (thesis §6.2.4).

Per-frame solves occasionally jump (a contact flips to another local
minimum).  A jump shows as a large second difference.  Each round finds the
violating samples (per DOF), replaces each by linear interpolation between
its nearest valid neighbours on that DOF, re-solves the affected frames from
those seeds (frames independent: one ``resolve`` call per round), and
repeats until no sample violates or the round limit is reached.  Samples that
still violate are flagged ``invalid`` so the spline fit excludes them.

Acceleration, in the thesis authors' units (as their code measures it):
``|theta[t+1] - 2 theta[t] + theta[t-1]| * fps``, in deg/s for rotation DOFs
and in ``length_unit``/s for location DOFs (cm/s with the default 0.01 m in
a metre scene).  Note it is fps times the second difference, not fps²:
a "velocity change per frame" per second, so the authors' threshold 500
means ~4.2°/frame at 120 fps.  The first and last frames have no
second difference and never violate.

A burst of frames in a wrong minimum (a plateau) shows acceleration only at
its two edges, so a run of at most ``bridge`` frames between two violating
samples of the same DOF is treated as violating too.

After the spline fit, :func:`correct` solves the curve's control points for
Eq. 6.3 summed over all frames (not in the thesis, which fits the per-frame
poses and stops): the fit smooths the per-frame poses in joint space, where
a small angle change at a contact onset is a large contact error, and the
samples refinement left out are bridged without looking at the contacts.
Measured on the proportion variant (48 frames, 18 control points,
docs/retargeting.md): the plain fit adds 0.5 mm to the per-frame solves'
2.36 mm (mostly on the first and last two contact frames, where a finger
closes onto the object within two frames); the corrected curve is within
0.1 mm of them, with less intersection and no acceleration violation.
"""
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError

THRESHOLD = 500.0       # deg/s (rot) or cm/s (loc), the authors' value
ROUNDS = 20             # the authors' round limit
BRIDGE = 4              # frames: good runs this short between two violations count as violating


def _kinds(kinds, D):
    k = [getattr(x, "kind", x) for x in kinds]
    if len(k) != D:
        raise ContactEditError(f"kinds has {len(k)} entries for {D} DOFs")
    bad = [x for x in k if x not in ("rot", "loc")]
    if bad:
        raise ContactEditError(f"DOF kinds must be 'rot' or 'loc', got {bad[0]!r}")
    return np.array([x == "rot" for x in k])


def _thetas(thetas):
    return args.array("thetas", thetas, (None, None), finite=False)


def acceleration(thetas, fps, kinds, length_unit=0.01):
    """(F, D) finite acceleration ``|second difference| * fps`` per sample:
    deg/s for 'rot' DOFs (thetas in radians), ``length_unit``/s for 'loc'
    DOFs (thetas in scene units; 0.01 = cm/s in metres).  Rows 0 and F-1
    are 0 (no second difference); NaN samples give NaN on their neighbours."""
    th = _thetas(thetas)
    fps = args.positive("fps", fps)
    length_unit = args.positive("length_unit", length_unit)
    F, D = th.shape
    rot = _kinds(kinds, D)
    acc = np.zeros((F, D))
    if F >= 3:
        acc[1:-1] = np.abs(th[2:] - 2.0 * th[1:-1] + th[:-2]) * fps
    scale = np.where(rot, 180.0 / np.pi, 1.0 / length_unit)
    return acc * scale


@dataclass
class Refinement:
    """The refined per-frame poses ``thetas`` (F, D); ``invalid`` (F, D)
    samples still violating after the last round (to exclude from the fit);
    ``rounds`` resolve calls made; ``history`` the violating samples per
    round (round 0 = the input); ``details`` per round: violations, frames
    re-solved and the worst acceleration."""
    thetas: np.ndarray
    invalid: np.ndarray
    rounds: int
    history: list = field(default_factory=list)
    details: list = field(default_factory=list)
    threshold: object = THRESHOLD
    length_unit: float = 0.01

    @property
    def clean(self):
        return not self.invalid.any()

    def report(self):
        """JSON-safe summary."""
        return {"clean": self.clean, "rounds": self.rounds, "invalid_samples": int(self.invalid.sum()),
                "invalid_frames": int(self.invalid.any(axis=1).sum()), "history": list(self.history),
                "details": self.details,
                "threshold": np.asarray(self.threshold, float).tolist(),
                "units": f"deg/s (rot), {self.length_unit:g} scene units/s (loc); |second difference| x fps"}


def interpolate_gaps(thetas, bad):
    """``thetas`` with each ``bad`` sample (F, D) replaced by the linear
    interpolation between the nearest good samples before and after it on
    the same DOF (the nearest one where only one side exists; kept where a
    DOF has no good sample)."""
    th = np.array(thetas, float)
    F, D = th.shape
    t = np.arange(F)
    for d in np.flatnonzero(bad.any(axis=0)):
        good = ~bad[:, d] & np.isfinite(th[:, d])
        if good.any():
            # np.interp holds the end values outside the good range
            th[bad[:, d], d] = np.interp(t[bad[:, d]], t[good], th[good, d])
    return th


def bridge_runs(bad, bridge=BRIDGE):
    """``bad`` (F, D) with every run of at most ``bridge`` good samples
    between two bad samples of the same DOF set bad too."""
    out = bad.copy()
    if bridge <= 0:
        return out
    dof, frame = np.nonzero(bad.T)                # DOF-major: sorted by DOF, then frame
    same = dof[1:] == dof[:-1]
    gap = frame[1:] - frame[:-1] - 1
    for i in np.flatnonzero(same & (gap > 0) & (gap <= bridge)):
        out[frame[i] + 1:frame[i + 1], dof[i]] = True
    return out


def violations(thetas, fps, rot, threshold, length_unit, bridge=BRIDGE):
    """((F, D) bool violating samples: acceleration above threshold or NaN,
    short runs between them bridged; (F, D) acceleration)."""
    acc = acceleration(thetas, fps, np.where(rot, "rot", "loc"), length_unit)
    return bridge_runs(~(acc <= threshold), bridge), acc


def refine(thetas, fps, kinds, resolve, threshold=THRESHOLD, rounds=ROUNDS, valid=None, length_unit=0.01,
           bridge=BRIDGE):
    """Refine per-frame poses (see the module docstring).

    ``thetas`` (F, D) rig units; ``kinds`` (D,) 'rot'/'loc' (or the rig's
    Dofs); ``resolve(frames (k,) int, seeds (k, D)) -> (k, D)`` re-solves
    those frames from the seeds; ``threshold`` scalar or (D,) (deg/s, cm/s);
    ``rounds`` the resolve-call limit; ``valid`` (F, D) bool, False for
    samples known bad beforehand (failed solves: they are interpolated and
    re-solved in the first round); ``bridge`` frames (see the module
    docstring).  Returns a :class:`Refinement`.
    """
    th = _thetas(thetas).copy()
    fps = args.positive("fps", fps)
    rounds = args.number("rounds", rounds, lo=0, hi=10_000, integer=True)
    bridge = args.number("bridge", bridge, lo=0, hi=10_000, integer=True)
    F, D = th.shape
    rot = _kinds(kinds, D)
    thr = np.broadcast_to(np.asarray(threshold, float), (D,)).copy()
    if not (np.isfinite(thr).all() and (thr > 0).all()):
        raise ContactEditError(f"threshold must be positive (deg/s, cm/s), got {threshold!r}")
    pre = np.zeros((F, D), bool)
    if valid is not None:
        v = np.asarray(valid)
        if v.shape != (F, D) or v.dtype != bool:
            raise ContactEditError(f"valid must be a (F, D) = ({F}, {D}) bool array, got {v.dtype} {v.shape}")
        pre = ~v
    details, done = [], 0
    while True:
        bad, acc = violations(th, fps, rot, thr, length_unit, bridge)
        if done == 0:
            bad |= pre | ~np.isfinite(th)
        worst = float(np.nanmax(acc)) if np.isfinite(acc).any() else float("nan")
        frames = np.flatnonzero(bad.any(axis=1))
        details.append({"round": done, "violations": int(bad.sum()), "frames": int(len(frames)),
                        "max_acceleration": worst})
        if not len(frames) or done >= rounds:
            break
        seeds = interpolate_gaps(th, bad)[frames]
        new = np.asarray(resolve(frames, seeds), float)
        if new.shape != seeds.shape:
            raise ContactEditError(f"resolve returned shape {new.shape} for {seeds.shape} seeds")
        th[frames] = new
        done += 1
    return Refinement(th, bad, done, [d["violations"] for d in details], details, threshold, length_unit)


# ------------------------------------------------------- the spline correction
CORRECT_ITER = 5          # LM iterations on the control points (at most; it stops at CORRECT_FTOL; 8: the same)
CORRECT_FTOL = 1e-3       # relative decrease of the objective below which the correction stops
ACC_MARGIN = 0.9          # the correction's acceleration penalty starts at this fraction of the threshold
ACC_WEIGHT = 1.0          # per (deg/s)^2 or (cm/s)^2 above it, per sample
LAM0 = 1e-3               # the starting LM damping (relative to diag(H))


def correct(problem, curve, lower=None, upper=None, threshold=THRESHOLD, iterations=CORRECT_ITER,
            loss=None):
    """The fitted curve corrected in contact space: its control points are
    solved by projected Levenberg-Marquardt for Eq. 6.3 summed over every
    frame (each frame's markers, contacts, table and prior at the curve's
    value there), so the baked curve itself, not the per-frame samples it
    was fitted to, is brought onto the contacts; the prior pulls towards the
    fitted curve.  The curve stays a C2 cubic B-spline (the same knots);
    samples whose acceleration would exceed ``ACC_MARGIN`` x ``threshold``
    (deg/s, cm/s; see :func:`acceleration`) are penalised (weight
    ``ACC_WEIGHT``), so the acceleration rule still holds.  ``lower`` /
    ``upper`` (D,) bound the control points (``pipeline.fit_bounds``);
    ``loss``: the contact loss ('l2', 'l1'; default the problem's).  Returns
    a new ``spline.CubicSpline`` with ``info['correction']`` (iterations,
    loss, the objective per iteration).  Cost: one Jacobian and ~1-2
    residual evaluations per frame and iteration (~25 ms per frame in all
    on the 48-frame test data)."""
    from . import pose
    from .spline import CubicSpline, basis_matrix
    F, D = problem.n_frames, problem.rig.n_dofs
    if curve.n_dofs != D or curve.frames not in (None, F):
        raise ContactEditError(f"The curve has {curve.n_dofs} DOFs over {curve.frames} frames; the problem "
                               f"{D} DOFs over {F} frames")
    iterations = args.number("iterations", iterations, lo=0, hi=1000, integer=True)
    loss = args.choice("loss", problem.contact_loss if loss is None else loss, pose.LOSSES)
    lo = np.full(D, -np.inf) if lower is None else np.asarray(lower, float)
    hi = np.full(D, np.inf) if upper is None else np.asarray(upper, float)
    B = basis_matrix(curve.knots, np.arange(F, dtype=float))
    C = curve.control.copy()
    theta0 = B @ C
    free = np.setdiff1d(np.arange(D), problem.locked)
    Df, n, u = len(free), len(C), problem.length_unit
    objs = {}
    for f in range(F):
        if len(problem.marker_faces) or problem.key_vectors is not None or len(problem.contacts[f]):
            ob = pose.PoseObjective(problem, f, theta0[f], theta0[f], free,
                                    table_rows=pose.table_active(problem, theta0[f]))
            objs[f] = ob
    rot = np.array([d.kind == "rot" for d in problem.rig.dofs])[free]
    unit = np.where(rot, 180.0 / np.pi, 1.0 / u) * problem.fps * np.sqrt(ACC_WEIGHT)
    A2 = B[2:] - 2.0 * B[1:-1] + B[:-2] if F >= 3 else np.zeros((0, n))
    cols = [np.flatnonzero(B[f]) for f in range(F)]
    thr = ACC_MARGIN * np.broadcast_to(np.asarray(threshold, float), (D,))[free] * np.sqrt(ACC_WEIGHT)

    def cost(Cc, grad=False):
        th = B @ Cc
        H, g, total = np.zeros((n * Df, n * Df)), np.zeros(n * Df), 0.0
        for f, ob in objs.items():
            x = th[f, free]
            if not grad:
                r = ob.residuals(x)
                total += float(r @ r)
                continue
            r, J = ob.residual_jacobian(x)
            if loss == "l1" and ob.pairs:             # IRLS: reweight the distance rows at this curve
                sl = ob.distance_rows
                old = ob.s_dist
                d = np.linalg.norm(r[sl].reshape(-1, 3), axis=1) * u / np.maximum(old, 1e-300)
                ob.set_pair_scale(pose.irls_scale(d, u))
                k = np.repeat(np.divide(ob.s_dist, old, out=np.zeros_like(old), where=old > 0), 3)
                r, J = r.copy(), J.copy()
                r[sl] *= k
                J[sl] *= k[:, None]
            total += float(r @ r)
            c = cols[f]
            idx = (c[:, None] * Df + np.arange(Df)).reshape(-1)
            b = B[f, c]
            H[np.ix_(idx, idx)] += np.kron(np.outer(b, b), J.T @ J)
            g[idx] += np.kron(b, J.T @ r)
        a = (A2 @ Cc[:, free]) * unit                      # (F-2, Df) acceleration, weighted
        over = np.maximum(np.abs(a) - thr, 0.0)
        total += float((over ** 2).sum())
        if grad:
            for k in np.flatnonzero((over > 0).any(axis=0)):
                act = over[:, k] > 0
                Ak = A2[act] * unit[k]
                idx = np.arange(n) * Df + k
                H[np.ix_(idx, idx)] += Ak.T @ Ak
                g[idx] += Ak.T @ (np.sign(a[act, k]) * over[act, k])
        return total, H, g

    lam, history, it = LAM0, [], 0
    lo_f, hi_f = lo[free], hi[free]
    for it in range(1, iterations + 1):
        f0, H, g = cost(C, grad=True)
        history.append(f0)
        # active set (as solvers.live.LMStepper): a control point at a bound the gradient pushes outward stays
        x = C[:, free].reshape(-1)
        lo_x, hi_x = np.tile(lo_f, n), np.tile(hi_f, n)
        act = np.flatnonzero(~(((x <= lo_x) & (g > 0)) | ((x >= hi_x) & (g < 0))))
        Ha, ga = H[np.ix_(act, act)], g[act]
        Dg = np.diag(np.maximum(np.diag(Ha), 1e-12))
        accepted = False
        for _ in range(8):
            try:
                dx = np.zeros_like(x)
                dx[act] = -np.linalg.solve(Ha + lam * Dg, ga)
            except np.linalg.LinAlgError:
                lam *= 10.0
                continue
            Cn = C.copy()
            Cn[:, free] = np.clip(x + dx, lo_x, hi_x).reshape(n, Df)
            fn = cost(Cn)[0]
            if fn < f0:
                C, lam, accepted = Cn, max(lam / 3.0, 1e-9), True
                break
            lam *= 4.0
        if not accepted or (f0 - fn) < CORRECT_FTOL * f0:
            break
    info = dict(curve.info)
    info["correction"] = {"iterations": it, "loss": loss, "objective": history}
    return CubicSpline(curve.knots, C, curve.degree, F, curve.dof_names, info)
