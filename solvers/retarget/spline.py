# SPDX-License-Identifier: GPL-3.0-or-later
"""The bounded cubic B-spline fit of a retargeted motion (thesis §6.2.4,
*Spline Fitting*) and the Bézier keys that reproduce it exactly in Blender.

One uniform, clamped cubic B-spline per DOF with a fixed number of control
points, fitted by least squares to the per-frame poses (the valid samples
only), with every control point bounded to the DOF's joint bounds: a
B-spline lies in the convex hull of its control points, so the curve stays
inside the bounds at every (fractional) frame.  Cubic with simple interior
knots, the result is C² by construction.

Units: time in frames (frame 0 = the first frame of the motion), values in
the rig's units (radians for rotation DOFs, scene units / metres for location
DOFs); derivatives per frame.

Knot spacing (float32 keys): Blender stores key and handle positions as
float32, whose spacing near frame 700 is 6.1e-5 frames, so keys on the
exact spacing ``(F - 1) / (n_control - 3)`` move by up to 3e-5 frames and the
curve by ``slope * 3e-5``.  Measured on a stress curve (up to 0.2 rad per
frame, 700 frames, 80 control points; tests/blender/fcurves_in_blender.py,
Blender 4.3 and 5.0): 1.05e-6 rad with fractional knots, 5.3e-7 rad with
the grid below (both at Blender's float32 evaluation time).  So
:func:`uniform_knots` rounds the segment length *up* to a multiple of
``quantum = 3/256`` frame: every knot (a key) and every 1/3, 2/3 handle
then sits on a multiple of 1/256 frame, exact in float32 up to frame 65536
(also after an integer frame offset), and the spline's domain ``[0, T]``
ends at most ``(n_control - 3) * quantum`` frames (< 1 frame for 80 control
points) after the last frame ``F - 1``.  ``quantum=0`` gives the exact
spacing.

Persisted schema (:meth:`CubicSpline.to_dict`, stored with the retargeting
result for ContactMPC and the CLI; JSON-safe)::

    {"schema": "contact_edit.retarget.spline/1",
     "degree": 3,
     "knots": [n_control + 4 floats],   # full clamped knot vector, frames
     "control": [[D floats], ...],      # n_control rows, rig units
     "frames": F,                       # frames fitted (0 .. F-1), or null
     "dof_names": [D strings] or null,  # solvers.rig Dof.name, in column order
     "info": {...}}                     # fit statistics (see fit), may be {}

Evaluation (de Boor): ``value(t) = sum_j N_j,3(t) control[j]`` with the
Cox-de Boor basis on ``knots``; outside ``[knots[3], knots[-4]]`` the curve
holds its end values, as Blender's constant extrapolation does.
"""
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError

SCHEMA = "contact_edit.retarget.spline/1"
DEGREE = 3
KNOT_QUANTUM = 3.0 / 256.0        # frames; see the module docstring
DEFAULT_CONTROL = 80              # the authors' default number of control points
REGULARIZATION = 1e-3             # second-difference weight for DOFs whose valid samples leave gaps


def uniform_knots(n_frames, n_control, quantum=KNOT_QUANTUM):
    """Clamped uniform cubic knot vector over frames ``0 .. n_frames-1``:
    ``n_control + 4`` knots, the ends with multiplicity 4, ``n_control - 3``
    equal segments of length ``h``; ``h`` is ``(n_frames - 1) / (n_control - 3)``
    rounded up to a multiple of ``quantum`` frames (0 = no rounding), so the
    domain ``[0, (n_control - 3) h]`` covers every frame."""
    n_frames = args.number("n_frames", n_frames, lo=2, integer=True)
    n_control = args.number("n_control", n_control, lo=DEGREE + 1, integer=True)
    quantum = args.number("quantum", quantum, lo=0.0, hi=1.0)
    segments = n_control - DEGREE
    h = (n_frames - 1) / segments
    if quantum > 0:
        h = quantum * np.ceil(h / quantum - 1e-9)
    inner = np.arange(segments + 1) * h
    return np.concatenate([np.zeros(DEGREE), inner, np.full(DEGREE, inner[-1])])


def _local_basis(knots, x, degree):
    """(span (m,), N (m, degree+1)): the non-zero basis functions
    N_{span-degree .. span} at each x (NURBS book A2.2, vectorised)."""
    n = len(knots) - degree - 1
    x = np.clip(x, knots[degree], knots[n])
    span = np.clip(np.searchsorted(knots, x, side="right") - 1, degree, n - 1)
    m = len(x)
    N = np.zeros((m, degree + 1))
    N[:, 0] = 1.0
    left = np.zeros((m, degree + 1))
    right = np.zeros((m, degree + 1))
    for j in range(1, degree + 1):
        left[:, j] = x - knots[span + 1 - j]
        right[:, j] = knots[span + j] - x
        saved = np.zeros(m)
        for r in range(j):
            den = right[:, r + 1] + left[:, j - r]
            temp = np.divide(N[:, r], den, out=np.zeros(m), where=den > 0)
            N[:, r] = saved + right[:, r + 1] * temp
            saved = left[:, j - r] * temp
        N[:, j] = saved
    return span, N


def basis_matrix(knots, x, degree=DEGREE):
    """Dense (len(x), n_control) B-spline basis at frames ``x``."""
    knots = np.asarray(knots, float)
    x = np.asarray(x, float).reshape(-1)
    n = len(knots) - degree - 1
    span, N = _local_basis(knots, x, degree)
    B = np.zeros((len(x), n))
    cols = span[:, None] - degree + np.arange(degree + 1)
    np.put_along_axis(B, cols, N, axis=1)
    return B


def _evaluate(knots, control, degree, x):
    span, N = _local_basis(knots, x, degree)
    cols = span[:, None] - degree + np.arange(degree + 1)          # (m, p+1)
    return np.einsum("mk,mkd->md", N, control[cols])


def _derivative_control(knots, control, degree):
    """Knots and control points of the derivative spline (degree - 1)."""
    dt = knots[degree + 1:len(control) + degree] - knots[1:len(control)]
    Q = degree * np.diff(control, axis=0) / np.where(dt > 0, dt, 1.0)[:, None]
    Q[dt <= 0] = 0.0
    return knots[1:-1], Q


@dataclass
class BezierKeys:
    """Bézier keys reproducing a B-spline exactly: a key at each distinct
    knot, its left/right handles at 1/3 of the neighbouring segments in time
    with the values of the segment's cubic (P1 = P0 + f'(t0) h/3,
    P2 = P3 - f'(t1) h/3).  Frames in spline frames (add the bake's frame
    offset); values (k,) for one DOF or (k, D) for all."""
    frames: np.ndarray
    values: np.ndarray
    left_frames: np.ndarray
    left_values: np.ndarray
    right_frames: np.ndarray
    right_values: np.ndarray


@dataclass
class CubicSpline:
    """A clamped cubic B-spline per DOF: ``knots`` (n+4,) frames, ``control``
    (n, D) rig units.  ``frames``: number of frames fitted (or None);
    ``dof_names``: optional column names; ``info``: fit statistics."""
    knots: np.ndarray
    control: np.ndarray
    degree: int = DEGREE
    frames: int = None
    dof_names: list = None
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.degree != DEGREE:
            raise ContactEditError(f"Only cubic splines are supported (degree 3), got {self.degree!r}")
        self.knots = args.array("knots", self.knots, (None,))
        c = np.asarray(self.control, float)
        self.control = args.array("control", c.reshape(-1, 1) if c.ndim == 1 else c, (None, None))
        n, k = len(self.control), self.knots
        if n < DEGREE + 1:
            raise ContactEditError(f"A cubic spline needs at least 4 control points, got {n}")
        if len(k) != n + DEGREE + 1:
            raise ContactEditError(f"{n} control points need {n + DEGREE + 1} knots, got {len(k)}")
        if (np.diff(k) < 0).any():
            raise ContactEditError("The spline knots must be non-decreasing")
        if (k[:DEGREE + 1] != k[0]).any() or (k[-DEGREE - 1:] != k[-1]).any() or k[-1] <= k[0]:
            raise ContactEditError("The spline knots must be clamped (first and last knots repeated 4 times) "
                                   "with a non-empty domain")
        if self.dof_names is not None and len(self.dof_names) != self.control.shape[1]:
            raise ContactEditError(f"dof_names has {len(self.dof_names)} names for "
                                   f"{self.control.shape[1]} spline DOFs")

    @property
    def n_control(self):
        return len(self.control)

    @property
    def n_dofs(self):
        return self.control.shape[1]

    @property
    def domain(self):
        """(first, last) frame of the curve."""
        return float(self.knots[DEGREE]), float(self.knots[-DEGREE - 1])

    @property
    def breakpoints(self):
        """The distinct knots (segment ends), frames."""
        return np.unique(self.knots)

    def evaluate(self, frames):
        """Values (len(frames), D) at (fractional) frames."""
        x = args.array("frames", np.atleast_1d(frames), (None,))
        return _evaluate(self.knots, self.control, DEGREE, x)

    def derivative(self, frames, order=1):
        """d^order value / d frame^order, (len(frames), D), per frame^order
        (order 1..3; multiply by fps^order for per second)."""
        order = args.number("order", order, lo=1, hi=DEGREE, integer=True)
        x = args.array("frames", np.atleast_1d(frames), (None,))
        knots, control, degree = self.knots, self.control, DEGREE
        for _ in range(order):
            knots, control = _derivative_control(knots, control, degree)
            degree -= 1
        lo, hi = self.domain
        out = _evaluate(knots, control, degree, np.clip(x, lo, hi))
        out[(x < lo) | (x > hi)] = 0.0          # constant extrapolation
        return out

    def bezier(self, dof=None):
        """:class:`BezierKeys` that reproduce the curve of DOF ``dof`` (or
        of all DOFs, values (k, D)) as Blender Bézier segments."""
        if dof is not None:
            dof = args.number("dof", dof, lo=0, hi=self.n_dofs - 1, integer=True)
        t = self.breakpoints
        h = np.diff(t)
        hl = np.concatenate([h[:1], h]) / 3.0
        hr = np.concatenate([h, h[-1:]]) / 3.0
        # evaluate each key from the segment on its right (the last from its left):
        # the curve is C2, this only picks the exact polynomial piece.
        v, s = self.evaluate(t), self.derivative(t)
        cols = slice(None) if dof is None else dof
        v, s = v[:, cols], s[:, cols]
        wl = hl if v.ndim == 1 else hl[:, None]
        wr = hr if v.ndim == 1 else hr[:, None]
        return BezierKeys(frames=t, values=v, left_frames=t - hl, left_values=v - s * wl,
                          right_frames=t + hr, right_values=v + s * wr)

    def to_dict(self):
        return {"schema": SCHEMA, "degree": DEGREE, "knots": self.knots.tolist(),
                "control": self.control.tolist(), "frames": None if self.frames is None else int(self.frames),
                "dof_names": None if self.dof_names is None else list(self.dof_names),
                "info": _jsonable(self.info)}

    @classmethod
    def from_dict(cls, d):
        if not isinstance(d, dict) or d.get("schema") != SCHEMA:
            got = d.get("schema") if isinstance(d, dict) else type(d).__name__
            raise ContactEditError(f"Not a saved retargeting spline (schema {SCHEMA!r} expected, got {got!r})")
        try:
            return cls(np.asarray(d["knots"], float), np.asarray(d["control"], float), int(d.get("degree", 3)),
                       d.get("frames"), d.get("dof_names"), dict(d.get("info") or {}))
        except (KeyError, TypeError, ValueError) as e:
            if isinstance(e, ContactEditError):
                raise
            raise ContactEditError(f"The saved spline is malformed ({e})") from None


def _jsonable(v):
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


def _second_differences(n):
    D = np.zeros((n - 2, n))
    i = np.arange(n - 2)
    D[i, i], D[i, i + 1], D[i, i + 2] = 1.0, -2.0, 1.0
    return D


MAX_AMPLIFICATION = 1000.0   # noise amplification of a control point (vs all samples) above which it is bridged


def _gap(B, rows):
    """True when the used samples leave some control point nearly
    undetermined (a masked run of frames): its least-squares variance
    grows more than MAX_AMPLIFICATION times over the fit to every frame
    (a 6-frame gap at 2 frames per control point: ~8000; 30 % of the frames
    masked at random: < 100)."""
    A = B[rows]
    if len(A) < B.shape[1]:
        return True
    try:
        vm = np.diag(np.linalg.inv(A.T @ A))
    except np.linalg.LinAlgError:
        return True
    return bool((vm > MAX_AMPLIFICATION * np.diag(np.linalg.inv(B.T @ B))).any())


def _bounded_lsq(A, b, lo, hi, info, d, gap=False):
    """argmin |A x - b| with lo <= x <= hi (one DOF); a second-difference
    term where the samples leave a control point undetermined."""
    from scipy.optimize import lsq_linear
    n = A.shape[1]
    # a control point whose used samples carry little of its basis weight (a masked gap: refinement left
    # those frames out) is as good as undetermined: the curve would swing freely there
    if gap or len(A) < n or np.linalg.matrix_rank(A) < n:
        A = np.vstack([A, _second_differences(n) * REGULARIZATION])
        b = np.concatenate([b, np.zeros(n - 2)])
        info["regularized"].append(d)
    if np.isinf(lo) and np.isinf(hi):
        return np.linalg.lstsq(A, b, rcond=None)[0]
    return np.clip(lsq_linear(A, b, bounds=(lo, hi), method="bvls", tol=1e-12).x, lo, hi)


def fit(thetas, n_control=DEFAULT_CONTROL, lower=None, upper=None, mask=None, quantum=KNOT_QUANTUM,
        dof_names=None):
    """Least-squares cubic B-spline per DOF with bounded control points.

    ``thetas`` (F, D) per-frame poses (frames 0..F-1, rig units; NaN =
    missing); ``n_control`` control points (4..F); ``lower``/``upper`` (D,)
    joint bounds (None or +-inf = unbounded); ``mask`` (F, D) bool, True
    where a sample is used (e.g. ``~Refinement.invalid``).  A DOF whose valid
    samples leave a control point undetermined (a long masked gap) gets a
    small second-difference term that bridges the gap (listed in
    ``info['regularized']``).  Returns a :class:`CubicSpline` whose
    ``info`` holds per-DOF ``rms`` and ``max_error`` (rig units) on the
    used samples, ``samples`` used and ``at_bounds`` (control points on a
    bound)."""
    thetas = np.asarray(args.array("thetas", thetas, (None, None), finite=False), float)
    F, D = thetas.shape
    if F < 2:
        raise ContactEditError(f"A spline fit needs at least 2 frames, got {F}")
    n_control = args.number("n_control", n_control, lo=DEGREE + 1, integer=True)
    if n_control > F:
        raise ContactEditError(f"{n_control} control points for {F} frames: use at most {F} control points")
    lo = np.full(D, -np.inf) if lower is None else args.array("lower", np.broadcast_to(lower, (D,)), (D,), False)
    hi = np.full(D, np.inf) if upper is None else args.array("upper", np.broadcast_to(upper, (D,)), (D,), False)
    lo, hi = args.bounds("joint bounds", lo, hi)
    use = np.isfinite(thetas)
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != (F, D) or m.dtype != bool:
            raise ContactEditError(f"mask must be a (F, D) = ({F}, {D}) bool array, got {m.dtype} {m.shape}")
        use &= m
    knots = uniform_knots(F, n_control, quantum)
    B = basis_matrix(knots, np.arange(F, dtype=float))
    control = np.empty((n_control, D))
    info = {"rms": np.zeros(D), "max_error": np.zeros(D), "samples": use.sum(axis=0),
            "at_bounds": np.zeros(D, int), "regularized": []}
    full = use.all(axis=0)                   # DOFs using every frame: one unbounded solve for all
    unbounded = {}
    if full.any() and (F >= 2 * n_control or np.linalg.matrix_rank(B) == n_control):
        free = np.linalg.lstsq(B, thetas[:, full], rcond=None)[0]
        unbounded = dict(zip(np.flatnonzero(full), free.T))
    for d in range(D):
        rows = use[:, d]
        if not rows.any():
            name = dof_names[d] if dof_names is not None else f"DOF {d}"
            raise ContactEditError(f"{name} has no valid frame to fit a spline to")
        x = unbounded.get(d)
        if hi[d] - lo[d] <= 0:
            x = np.full(n_control, lo[d])
        elif x is None or (x < lo[d]).any() or (x > hi[d]).any() or not rows.all():
            gap = not rows.all() and _gap(B, rows)
            x = _bounded_lsq(B[rows], thetas[rows, d], lo[d], hi[d], info, d, gap=gap)
        control[:, d] = x
        r = B[rows] @ x - thetas[rows, d]
        info["rms"][d] = np.sqrt(np.mean(r * r))
        info["max_error"][d] = np.abs(r).max()
        info["at_bounds"][d] = int(((x <= lo[d]) | (x >= hi[d])).sum())
    return CubicSpline(knots, control, DEGREE, F, None if dof_names is None else list(dof_names), info)
