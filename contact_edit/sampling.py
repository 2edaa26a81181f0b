# SPDX-License-Identifier: GPL-3.0-or-later
"""Surface points painted by a stroke: the band of half-width ``radius``
around a polyline, filled with about one point per spacing^2.

Everything works on raw arrays (V, F): the paint tool passes the *posed*
vertex positions of a skinned mesh with its rest triangulation, so the
(face, barycentric) points returned are valid on the rest mesh too.
"""
import math

import numpy as np
from scipy.spatial import cKDTree

from . import args
from .errors import ContactEditError
from .points import SurfacePoints
from .polyline import densify
from .validation import as_arrays

_NEIGHBOURS = 8        # dense stroke samples whose segments are measured per point
MAX_STROKE_SAMPLES = 2_000_000   # dense stroke samples (KD-tree) a stroke may need


def _positive(name, value):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ContactEditError(f"{name} must be a positive number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ContactEditError(f"{name} must be a positive number, got {value!r}")
    return v


def _stroke_array(stroke):
    try:
        S = np.asarray(stroke, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ContactEditError(f"The stroke is not numeric: {exc}") from None
    if S.size == 0:
        raise ContactEditError("The stroke is empty: drag over the mesh")
    if S.ndim > 2 or S.shape[-1] != 3:
        raise ContactEditError(f"The stroke must be points (n, 3), got shape {S.shape}")
    S = S.reshape(-1, 3)
    if not np.isfinite(S).all():
        raise ContactEditError("The stroke has a non-finite point (NaN or inf)")
    return S


class _Stroke:
    """Which points lie within a radius of a polyline (a single point: a
    sphere).  The polyline (repeated points dropped) is subdivided to ``step``
    for a KD-tree; a query measures exactly the segments its nearby samples
    lie on."""

    def __init__(self, S, step):
        keep = np.concatenate([[True], (np.diff(S, axis=0) != 0).any(axis=1)])
        self.S = S[keep]
        self.step = float(step)
        seg = np.linalg.norm(np.diff(self.S, axis=0), axis=1)
        need = float(np.ceil(seg / self.step).sum()) if len(seg) else 1.0    # before allocating them
        if not need <= MAX_STROKE_SAMPLES:
            raise ContactEditError(
                f"The stroke is {seg.sum():g} long, {need:.3g} times the brush step ({self.step:g}): "
                f"more than {MAX_STROKE_SAMPLES} samples. Use a larger radius or a shorter stroke")
        self.D, self.seg = densify(self.S, step)
        self.tree = cKDTree(self.D)

    def sample_distance(self, P, upper):
        """Distance to the nearest dense sample (>= the polyline distance,
        <= it + step/2); inf beyond ``upper``."""
        return self.tree.query(P, distance_upper_bound=upper)[0]

    def within(self, P, radius, chunk=16384):
        """Exact mask (k,) of the points P within ``radius`` of the polyline."""
        P = np.asarray(P, float).reshape(-1, 3)
        return np.concatenate([self._within(P[i:i + chunk], float(radius))
                               for i in range(0, len(P), chunk)] or [np.zeros(0, bool)])

    def _segments(self, P, seg):
        """Distance (k,) from P to the nearest of the segments seg (k, j)."""
        if len(self.S) == 1:
            return np.linalg.norm(P - self.S[0], axis=1)
        A, B = self.S[seg], self.S[seg + 1]
        AB = B - A
        L2 = np.einsum("kij,kij->ki", AB, AB)
        t = np.einsum("kij,kij->ki", P[:, None] - A, AB) / np.where(L2 > 0, L2, 1.0)
        Q = A + np.clip(t, 0.0, 1.0)[..., None] * AB
        return np.linalg.norm(P[:, None] - Q, axis=2).min(axis=1)

    def _owners(self, idx):
        """Segments a sample may lie on: its own and (a vertex) the one before."""
        seg = self.seg[idx]
        return np.concatenate([seg, np.maximum(seg - 1, 0)], axis=-1)

    def _within(self, P, radius):
        # a segment within radius of P has a sample within rho of P (P's foot
        # on it is at most step/2 from one), so measuring the segments of all
        # samples within rho decides exactly
        rho = math.hypot(radius, 0.5 * self.step)
        k = min(_NEIGHBOURS, len(self.D))
        dk, idx = self.tree.query(P, k=k, distance_upper_bound=rho)
        dk, idx = np.asarray(dk).reshape(len(P), k), np.asarray(idx).reshape(len(P), k)
        valid = idx < len(self.D)
        out = np.zeros(len(P), bool)
        hit = np.flatnonzero(valid[:, 0])
        if len(hit):
            # an invalid neighbour repeats the nearest sample
            first = np.where(valid[hit], idx[hit], idx[hit, :1])
            out[hit] = self._segments(P[hit], self._owners(first)) <= radius
        # the k nearest may not be all the samples within rho (folds, dense clumps)
        for i in np.flatnonzero(~out & valid[:, -1]):
            near = np.asarray(self.tree.query_ball_point(P[i], rho), np.int64)
            out[i] = self._segments(P[i:i + 1], np.unique(self._owners(near))[None])[0] <= radius
        return out


def near_stroke(P, stroke, radius):
    """Boolean mask (k,) of the points P (k, 3) within ``radius`` of the
    polyline ``stroke`` (n, 3); a one-point stroke is a sphere (the eraser)."""
    radius = _positive("radius", radius)
    S = _stroke_array(stroke)
    try:
        P = np.asarray(P, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ContactEditError(f"Points are not numeric: {exc}") from None
    if P.size == 0:
        return np.zeros(0, bool)
    if P.ndim > 2 or P.shape[-1] != 3:
        raise ContactEditError(f"Points must have shape (k, 3), got {P.shape}")
    P = P.reshape(-1, 3)
    return _Stroke(S, 0.5 * radius).within(P, radius)


def sample_band(V, F, stroke, radius, spacing, seed=0, max_points=200_000):
    """Surface points filling the band of half-width ``radius`` around the
    polyline ``stroke`` (n, 3) on the triangles (V, F), about one per
    ``spacing``^2 (Poisson count per face, uniform barycentrics); a one-point
    stroke is a dab, the disk of ``radius`` around it.  Every point returned
    lies within ``radius`` of the stroke.  Returns :class:`SurfacePoints`.

    ``V`` may be posed positions (same F as the rest mesh).  Raises
    ContactEditError for an empty stroke, a stroke that misses the mesh, fewer
    than two points, or more expected points than ``max_points`` or than the
    work limit ``args.max_points(area, h)`` (at most ``args.MAX_POINTS_PER_H2``
    points per h^2 of the touched faces' area, h = the mean edge length, or
    radius / 4 if that is smaller: a dab may be finer than the mesh): both
    are checked before any point is allocated.
    """
    radius = _positive("radius", radius)
    spacing = _positive("spacing", spacing)
    max_points = args.number("max_points", max_points, lo=2, integer=True)
    seed = args.number("seed", seed, lo=0, integer=True)
    V, F = as_arrays(V, F)
    if F.min() < 0 or F.max() >= len(V):
        bad = int(np.flatnonzero((F < 0).any(axis=1) | (F >= len(V)).any(axis=1))[0])
        raise ContactEditError(f"Face {bad} refers to a vertex that does not exist ({len(V)} vertices)")
    if not np.isfinite(V).all():
        raise ContactEditError("The mesh has NaN or infinite vertex positions")
    S = _stroke_array(stroke)
    # the KD-tree step only speeds up the exact distance test (``_within``):
    # it follows the radius, never the (possibly tiny) spacing
    stroke = _Stroke(S, 0.5 * radius)
    T = V[F]
    C = T.mean(axis=1)
    reach = np.linalg.norm(T - C[:, None], axis=2).max(axis=1)     # every point of face f is within reach_f of C_f
    bound = radius + reach + 0.5 * stroke.step
    d = stroke.sample_distance(C, float(bound.max()))
    near = np.flatnonzero(d <= bound)
    if not len(near):
        raise ContactEditError("The stroke does not touch the mesh")
    Tn = T[near]
    area = 0.5 * np.linalg.norm(np.cross(Tn[:, 1] - Tn[:, 0], Tn[:, 2] - Tn[:, 0]), axis=1)
    expected = float(area.sum()) / spacing ** 2
    # the work limit's length scale: the mesh's mean edge length, or the brush
    # scale (radius / 4) where a dab is painted finer than the mesh
    h = min(float(np.linalg.norm(T - np.roll(T, 1, axis=1), axis=2).mean()), 0.25 * radius)
    limit = min(max_points, args.max_points(float(area.sum()), h))
    if not expected <= limit:
        finest = math.sqrt(float(area.sum()) / limit)
        raise ContactEditError(
            f"The stroke would sample about {expected:.3g} points (more than {limit}, the limit for "
            f"this area): increase the spacing to at least about {finest:.3g} (now {spacing:g})")
    rng = np.random.default_rng(seed)
    count = rng.poisson(area / spacing ** 2)
    faces = np.repeat(near, count)
    bary = rng.dirichlet([1.0, 1.0, 1.0], len(faces))
    P = np.einsum("ki,kij->kj", bary, T[faces])
    keep = stroke.within(P, radius)
    if keep.sum() < 2:
        raise ContactEditError("The stroke painted fewer than two points: use a larger radius")
    return SurfacePoints(faces[keep], bary[keep])
