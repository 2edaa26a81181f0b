# SPDX-License-Identifier: GPL-3.0-or-later
"""The retargeting atlas (thesis 6.2.3, Eq. 6.1-6.2): contact transfer from a
source hand to a target hand through corresponding axial curves.

Each :class:`Chart` pairs an axis on the source mesh with one on the target
mesh.  The landmarks are the walked points of every source axis
(``Axis.walk()``: edge crossings and joints), each with its reference
direction (outgoing; incoming at the last point, as in the AE model).  A
source contact belongs to the chart of its *geodesically* closest landmark
over all landmarks of all charts (a true geodesic Voronoi partition, not the
authors' heat-diffused rounded index, DESIGN §8) and is parameterised by the
exact logmap (r, theta) there (Newton shot, exp(r, theta) = p to ~1e-9 h).
On the target, landmark k of a chart is the point at the same fraction of
arc length along the target axis walked with ``axis_scale`` (lambda_a), with
the target axis's direction there as reference, and the contact is traced as
exp(radial_scale * r, theta) (lambda_s; no mirroring: hand to hand).  A
chart anchored at the tip (``anchor='tip'``) instead keeps each landmark's
arc length to the END of the axis, times lambda_a: landmark k sits
lambda_a * (L_s - s_k) before the end of the target axis as drawn (the
whole target axis when it is shorter than lambda_a * L_s), so on a longer
finger the contacts keep their distance from the fingertip (a robot hand
with long fingers grasps with its fingertips).
With ``scales='auto'`` the lambdas come from the annotation itself
(``annotate.auto_scales``: the axes' lengths and girths), times the
charts' own values.

Finding the closest landmark: heat-method distances on the source mesh
(one prefactored solver: one multi-source solve per chart, one solve per
seed landmark every SEED_SPACING h) give each point its candidate charts
(within 10 % + 2 h of the nearest) and a seed landmark in each; the seed is
shot exactly and walked along its axis toward the point's foot (s_k + r cos
theta, the first variation of the distance along the axis, on the incoming
leg behind a joint), taking only shots that get closer; the argmin of the
exact r over the candidate charts is kept.  A point no straightest geodesic
from that landmark reaches (a saddle vertex's shadow) is shot from the
neighbouring landmarks; one still missing by more than MISS_H (0.05 h) is
dropped as 'missed'.  Identical (face, bary) rows are computed once, so a
whole sequence's stacked contacts cost one transfer of its unique points.
Lengths are in mesh units (metres in a metre scene), angles in radians; the
atlas is built on the source hand at one reference frame (the quantities
are intrinsic).  bpy-free.
"""
import time
from dataclasses import dataclass

import numpy as np

from ...contact_edit import args, tangent
from ...contact_edit.axis import Axis
from ...contact_edit.embedding import MISS_H
from ...contact_edit.errors import ContactEditError
from ...contact_edit.geodesics import RETRY_H, _retry_misses, shoot, trace
from ...contact_edit.mesh import SurfaceMesh
from .annotate import SCALE_MODES, auto_scales

SCHEMA_VERSION = 1
KIND = "retarget_atlas"
DEFAULT_RADIUS = 0.02          # metres: the authors drop contacts farther than 2 cm from their landmark
DEFAULT_SCALES = "explicit"    # 'explicit': each chart's lambdas; 'auto': annotate.auto_scales x them (see Atlas)
REASONS = ("radius", "empty chart", "boundary", "missed")
ANCHORS = ("base", "tip")      # where a chart's target landmarks are measured from (module docstring)
SEED_SPACING = 3.0              # h between the seed landmarks of the heat tables
DESCENT_STEPS = 12             # shots along an axis toward the foot of a point, at most
_BIG = 1e30                    # "unreachable" in the heat tables (finite: 0 * inf would be NaN)


@dataclass
class Chart:
    """One pair of corresponding axial curves (thesis 6.2.3).  ``target_axis``
    None drops this chart's contacts (V_i = {}).  ``radius`` (mesh units)
    overrides the atlas's cutoff for this chart.  ``anchor``: 'base' (the
    same fraction of the target axis) or 'tip' (the same arc length to its
    end), see the module docstring."""
    source_axis: Axis
    target_axis: Axis | None
    radial_scale: float = 1.0      # lambda_s
    axis_scale: float = 1.0        # lambda_a
    name: str = ""
    radius: float | None = None
    anchor: str = "base"


@dataclass
class Assignment:
    """Per source point: ``chart`` and ``point`` (landmark index in that
    chart's axis; -1 where none), ``landmark`` (index over all charts),
    logmap ``r`` (mesh units) and ``theta`` (radians from the landmark's
    reference direction; NaN where not shot), ``distance`` (geodesic
    distance to the landmark: r where shot, the heat estimate where the
    point was too far to shoot), ``error`` (miss of exp(r, theta) in h; NaN
    where not shot)."""
    chart: np.ndarray
    point: np.ndarray
    landmark: np.ndarray
    r: np.ndarray
    theta: np.ndarray
    distance: np.ndarray
    error: np.ndarray

    def take(self, idx):
        return Assignment(*(getattr(self, k)[idx] for k in self.__dataclass_fields__))


@dataclass
class Transfer:
    """Source points carried to the target: ``faces``/``bary`` on the target
    mesh (-1 / NaN where not kept), ``kept`` (n,) bool, ``reason`` (n,) str
    ('' kept, or one of REASONS), ``counts`` (per reason and per chart, over
    the n input rows, plus ``unique``), the ``assignment`` and ``seconds``."""
    faces: np.ndarray
    bary: np.ndarray
    kept: np.ndarray
    reason: np.ndarray
    counts: dict
    assignment: Assignment
    seconds: float = 0.0


@dataclass
class _Landmarks:
    """All charts' landmarks, chart after chart (L rows)."""
    faces: np.ndarray          # (L,) source faces
    bary: np.ndarray           # (L,3)
    dirs: np.ndarray           # (L,3) reference directions
    chart: np.ndarray          # (L,) chart of each landmark
    index: np.ndarray          # (L,) index in its chart's axis
    arc: np.ndarray            # (L,) arc length along its axis (mesh units)
    turn: np.ndarray           # (L,) its own turning angle (0 at the ends), radians
    turn_cum: np.ndarray       # (L,) sum of its axis's turning angles up to it
    offsets: np.ndarray        # (C+1,) landmarks of chart c: offsets[c]:offsets[c+1]
    target: tuple = ()         # (faces (L,), bary (L,3), dirs (L,3)) on the target; -1 / NaN for empty charts


def _unique_points(faces, bary):
    """Identical (face, bary) rows once: (faces, bary, inverse) (rows as bytes: one 1-D sort)."""
    key = np.ascontiguousarray(np.column_stack([faces.astype(np.float64), bary + 0.0]))   # +0.0: -0 == 0
    _, first, inv = np.unique(key.view(np.dtype((np.void, 32))).reshape(-1), return_index=True,
                              return_inverse=True)
    return faces[first], bary[first], inv.reshape(-1)


def _check_axis(axis, mesh, what):
    if not isinstance(axis, Axis):
        raise ContactEditError(f"{what} must be an axis (an axial curve), got {type(axis).__name__}")
    if axis.mesh is not mesh:
        if axis.mesh.fingerprint != mesh.fingerprint:
            raise ContactEditError(f"{what} was drawn on another mesh ({axis.mesh.fingerprint}), "
                                   f"not on this one ({mesh.fingerprint})")
        axis = axis.copy(mesh=mesh)
    return axis


def _target_landmarks(mesh, axis, fractions, axis_scale, name, anchor="base", source_length=None):
    """(faces, bary, dirs) on ``mesh`` of the points at the given fractions of
    arc length along ``axis`` walked with lambda_a = ``axis_scale``; with
    ``anchor='tip'`` the axis as drawn, the points at axis_scale *
    source_length * (1 - fraction) before its end (the whole axis when it
    is shorter).  The reference direction is the outgoing one (incoming at
    the end).  The axis is walked once, its segments split at the wanted
    points (a point within 1e-9 h of an axis point is that axis point, so
    the same axis with lambda_a = 1 gives back exactly its own walk)."""
    tol = 1e-9 * mesh.mean_edge_length
    tip = anchor == "tip"
    L = axis.lengths * (1.0 if tip else float(axis_scale))
    joints = np.concatenate([[0.0], np.cumsum(L)])
    m = len(joints)
    args.check_trace_lengths(mesh, [joints[-1]], f"The target axis of chart {name!r}")
    f = np.clip(fractions, 0.0, 1.0)
    if tip:
        span = min(float(axis_scale) * float(source_length), joints[-1])
        want = np.clip(joints[-1] - span * (1.0 - f), 0.0, joints[-1])
    else:
        want = f * joints[-1]
    seg = np.clip(np.searchsorted(joints, want, side="right") - 1, 0, m - 2)
    off = want - joints[seg]
    at_next = off >= L[seg] - tol
    seg = np.where(at_next, seg + 1, seg)
    off = np.where(at_next | (off <= tol), 0.0, off)
    # the walk's points: every axis point (seg j, offset 0) and the splits (seg, off > 0)
    keys = np.concatenate([np.column_stack([np.arange(m), np.zeros(m)]), np.column_stack([seg, off])])
    uk, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    s_, o_ = uk[:, 0].astype(np.int64), uk[:, 1]
    nxt_same = s_[1:] == s_[:-1]
    lengths = np.where(nxt_same, o_[1:] - o_[:-1], L[np.minimum(s_[:-1], m - 2)] - o_[:-1])
    inner = np.arange(1, len(uk) - 1)
    turning = np.where(o_[inner] == 0.0, axis.turning[np.clip(s_[inner] - 1, 0, None)] if len(axis.turning)
                       else 0.0, 0.0)
    st = axis.copy(lengths=lengths, turning=turning).walk()    # copy: the start direction as drawn
    if st.hit_boundary:
        raise ContactEditError(f"The target axis of chart {name!r} runs into the mesh boundary with "
                               f"axis scale {axis_scale:g}: lower the axis scale or redraw the axis")
    k = inv[m:]
    return st.faces[k], st.bary[k], st.dirs[k]


class Atlas:
    """The atlas of ``charts`` between ``source_mesh`` (the source hand at its
    reference frame) and ``target_mesh``; ``radius`` (mesh units, default
    0.02 = 2 cm) drops contacts farther than that from their landmark.  Any
    two meshes work: an atlas between two objects substitutes the object
    (thesis 6.3.1).

    ``scales`` (default ``DEFAULT_SCALES``): 'explicit' uses each chart's
    ``radial_scale``/``axis_scale`` as lambda_s/lambda_a; 'auto' multiplies
    them (then correction factors, 1 = none) by the automatic scales of
    ``annotate.auto_scales`` (isometric transfer, shrunk where the target is
    smaller).  The lambdas used are ``lambdas`` (C, 2): (lambda_s, lambda_a)
    per chart; ``auto`` the per-chart ``annotate.ChartScales`` (None where
    explicit or empty)."""

    def __init__(self, source_mesh, target_mesh, charts, radius=DEFAULT_RADIUS, scales=None):
        for nm, m in (("source_mesh", source_mesh), ("target_mesh", target_mesh)):
            if not isinstance(m, SurfaceMesh):
                raise ContactEditError(f"{nm} must be a SurfaceMesh, got {type(m).__name__}")
        if isinstance(charts, Chart) or not isinstance(charts, (list, tuple)) or not len(charts):
            raise ContactEditError("An atlas needs a non-empty list of charts (pairs of axial curves)")
        self.source_mesh, self.target_mesh = source_mesh, target_mesh
        self.radius = args.positive("radius", radius)
        self.charts = []
        for i, c in enumerate(charts):
            if not isinstance(c, Chart):
                raise ContactEditError(f"chart {i} must be a Chart, got {type(c).__name__}")
            name = c.name if isinstance(c.name, str) and c.name else f"chart {i}"
            src = _check_axis(c.source_axis, source_mesh, f"The source axis of chart {name!r}")
            tgt = None if c.target_axis is None else _check_axis(
                c.target_axis, target_mesh, f"The target axis of chart {name!r}")
            rad = None if c.radius is None else args.positive(f"radius of chart {name!r}", c.radius)
            self.charts.append(Chart(src, tgt, args.scale(f"radial_scale of chart {name!r}", c.radial_scale),
                                     args.scale(f"axis_scale of chart {name!r}", c.axis_scale), name, rad,
                                     args.choice(f"anchor of chart {name!r}", c.anchor, ANCHORS)))
        if len({c.name for c in self.charts}) != len(self.charts):
            raise ContactEditError("Chart names must be different from each other")
        self.scales = args.choice("scales", DEFAULT_SCALES if scales is None else scales, SCALE_MODES)
        self._scale_charts()
        self._reach = max([self.radius] + [c.radius for c in self.charts if c.radius is not None])
        self._lm = self._landmarks()
        self._lv = source_mesh.nearest_vertices(self._lm.faces, self._lm.bary)
        shift = np.concatenate([[0.0], np.cumsum(self._lm.arc[self._lm.offsets[1:] - 1] + 1.0)])[self._lm.chart]
        self._arc_shift, self._arc_key = shift, self._lm.arc + shift
        self._heat_tables()

    # ------------------------------------------------------------ build
    def _scale_charts(self):
        """``lambdas`` (C, 2) and ``auto`` (see the class docstring; a
        tip-anchored chart takes no automatic axial scale: it keeps the
        source's arc lengths already)."""
        self.auto = [auto_scales(c.source_axis, c.target_axis) if self.scales == "auto" and
                     c.target_axis is not None else None for c in self.charts]
        self.lambdas = np.array([[c.radial_scale * (1.0 if a is None else a.radial),
                                  c.axis_scale * (1.0 if a is None or c.anchor == "tip" else a.axial)]
                                 for c, a in zip(self.charts, self.auto)])

    def _landmarks(self):
        rows, tgt = [], []
        for c, ch in enumerate(self.charts):
            st = ch.source_axis.walk()
            arc = np.concatenate([[0.0], np.cumsum(ch.source_axis.lengths)])
            own = np.concatenate([[0.0], ch.source_axis.turning, [0.0]])
            rows.append((st.faces, st.bary, st.dirs, np.full(st.count, c), np.arange(st.count), arc, own,
                         np.cumsum(own)))
            tgt.append((np.full(st.count, -1), np.full((st.count, 3), np.nan), np.full((st.count, 3), np.nan))
                       if ch.target_axis is None else
                       _target_landmarks(self.target_mesh, ch.target_axis, arc / max(arc[-1], 1e-300),
                                         self.lambdas[c, 1], ch.name, ch.anchor, arc[-1]))
        cols = [np.concatenate(x) for x in zip(*rows)]
        offsets = np.concatenate([[0], np.cumsum([len(r[0]) for r in rows])])
        return _Landmarks(*cols, offsets, tuple(np.concatenate(x) for x in zip(*tgt)))

    def _heat_tables(self):
        """Per chart and source vertex: the heat-method distance to the chart's
        nearest landmark (``_dmin`` (C,V), one multi-source solve per chart;
        _BIG where unreachable) and a seed landmark (``_amin``: the nearest
        of the chart's landmarks spaced SEED_SPACING h apart along the axis,
        one solve each), from one prefactored solver."""
        import potpourri3d as pp3d
        mesh, lm = self.source_mesh, self._lm
        h = mesh.mean_edge_length
        used = np.zeros(mesh.n_vertices, bool)
        used[mesh.F.reshape(-1)] = True
        remap = np.cumsum(used) - 1
        solver = pp3d.MeshHeatMethodDistanceSolver(np.ascontiguousarray(mesh.V[used]),
                                                   np.ascontiguousarray(remap[mesh.F]))
        vcomp = np.full(mesh.n_vertices, -1, np.int64)
        vcomp[mesh.F.reshape(-1)] = np.repeat(mesh.components, 3)
        lv = self._lv
        self._snap = np.linalg.norm(mesh.positions(lm.faces, lm.bary) - mesh.V[lv], axis=1)

        def solve(verts):
            d = np.full(mesh.n_vertices, _BIG)
            vs = np.unique(remap[verts])
            d[used] = solver.compute_distance(int(vs[0])) if len(vs) == 1 else \
                solver.compute_distance_multisource(vs.tolist())
            d[~np.isfinite(d) | ~np.isin(vcomp, vcomp[verts])] = _BIG
            return d

        nc = len(self.charts)
        dmin = np.full((nc, mesh.n_vertices), _BIG)
        amin = np.full((nc, mesh.n_vertices), -1, np.int64)
        for c in range(nc):
            s = np.arange(lm.offsets[c], lm.offsets[c + 1])
            dmin[c] = solve(lv[s])
            _, pick = np.unique(np.floor(lm.arc[s] / (SEED_SPACING * h)), return_index=True)
            best = np.full(mesh.n_vertices, _BIG)
            for l in s[np.union1d(pick, [len(s) - 1])]:
                d = solve(lv[l:l + 1])
                better = d < best
                best[better] = d[better]
                amin[c, better] = l
        self._dmin, self._amin = dmin, amin

    # ------------------------------------------------------------ assignment
    def _foot(self, cur, r, th):
        """Landmark nearest the foot of each point on the axis of landmark
        ``cur``, by the first variation of the distance along the axis:
        forward when the point is ahead (cos theta > 0: foot s_k + r cos
        theta), backward when it is behind the incoming leg (theta_in = theta
        + phi_k, cos theta_in < 0), else ``cur`` (a joint between two legs
        can be the nearest)."""
        lm = self._lm
        th_in = th + lm.turn[cur]
        back = (np.cos(th) <= 0) & (np.cos(th_in) < 0)
        ahead = np.cos(th) > 0
        foot = lm.arc[cur] + r * np.where(back, np.cos(th_in), np.where(ahead, np.cos(th), 0.0))
        lo, hi = lm.offsets[lm.chart[cur]], lm.offsets[lm.chart[cur] + 1] - 1
        key = foot + self._arc_shift[cur]            # charts laid end to end: one sorted array
        k = np.clip(np.searchsorted(self._arc_key, key), lo + 1, hi)
        k -= (key - self._arc_key[k - 1]) < (self._arc_key[k] - key)
        return np.where(back, np.minimum(k, cur), np.where(ahead, np.maximum(k, cur), cur))

    def _flat_guess(self, cur, prop, r, th):
        """(r, theta) seen from landmark ``prop`` in the flat model: the point
        moved along the leg from ``cur`` (its outgoing leg forward, its
        incoming one backward), theta turned into prop's reference."""
        lm = self._lm
        back = np.where(prop < cur, lm.turn[cur], 0.0)
        x, y = r * np.cos(th + back) - (lm.arc[prop] - lm.arc[cur]), r * np.sin(th + back)
        offset = lm.turn_cum[prop] - lm.turn_cum[cur] + back
        return np.hypot(x, y), np.arctan2(y, x) - offset

    def _try(self, st, idx, prop, f, b, better):
        """Shoot pairs ``idx`` from landmarks ``prop`` (flat-model guesses from
        their current shot); take the shots ``better(r2, e2, idx)`` accepts.
        ``st`` = [ll, r, th, err] is updated in place; returns the mask."""
        ll, r, th, err = st
        ok = np.isfinite(r[idx])
        g = self._flat_guess(ll[idx], prop, np.where(ok, r[idx], 0.0), np.where(ok, th[idx], 0.0))
        r2, th2, e2 = self._shoot(prop, f[idx], b[idx], np.where(ok, g[0], np.nan), g[1], retry=False)
        acc = better(r2, e2, idx)
        i = idx[acc]
        ll[i], r[i], th[i], err[i] = prop[acc], r2[acc], th2[acc], e2[acc]
        return acc

    def _descend(self, ll, f, b):
        """Walk each (landmark, point) pair along the landmark's axis to the
        landmark nearest the point's foot by exact shots; only shots that get
        closer are taken, a refused jump is retried as a one-landmark step.
        Pairs still missing (a saddle's shadow) try the nearby landmarks."""
        lm = self._lm
        h = self.source_mesh.mean_edge_length
        st = [ll.copy(), *self._shoot(ll, f, b, np.full(len(ll), np.nan), None)]
        act = np.flatnonzero(st[3] <= MISS_H)
        step1 = np.zeros(len(ll), bool)            # the jump was refused: try the neighbour
        lo, hi = lm.offsets[lm.chart], lm.offsets[lm.chart + 1] - 1
        # closer, and not trading an exact shot for an inexact one
        closer = lambda r2, e2, i: ((e2 <= MISS_H) & (r2 < st[1][i] - 1e-9 * h)      # noqa: E731
                                    & ((e2 <= RETRY_H) | (e2 <= st[3][i])))
        for _ in range(DESCENT_STEPS):
            cur = st[0][act]
            jp = self._foot(cur, st[1][act], st[2][act])
            prop = np.where(step1[act], np.clip(cur + np.sign(jp - cur), lo[cur], hi[cur]), jp)
            move = prop != cur
            act, prop, cur = act[move], prop[move], cur[move]
            if not len(act):
                break
            acc = self._try(st, act, prop, f, b, closer)
            step1[act[acc]] = False
            retry = ~acc & ~step1[act] & (np.abs(prop - cur) > 1)
            step1[act[retry]] = True
            act = act[acc | retry]
        for step in (1, -1, 2, -2, 3, -3, 5, -5, 8, -8, 12, -12):
            miss = np.flatnonzero(st[3] > RETRY_H)
            if not len(miss):
                break
            prop = np.clip(st[0][miss] + step, lo[st[0][miss]], hi[st[0][miss]])
            moved = prop != st[0][miss]
            self._try(st, miss[moved], prop[moved], f, b, lambda r2, e2, i: e2 < st[3][i])
        return st

    def _shoot(self, ll, f, b, r0, th0, retry=True):
        """Exact logmap by Newton shooting from the guesses (the chord where
        r0 is NaN); with ``retry`` misses are shot again from a fan of angles."""
        mesh, lm = self.source_mesh, self._lm
        r, th, err = np.empty(len(ll)), np.empty(len(ll)), np.empty(len(ll))
        g = np.isfinite(r0)
        for sel, guess in ((np.flatnonzero(g), True), (np.flatnonzero(~g), False)):
            if len(sel):
                src = (lm.faces[ll[sel]], lm.bary[ll[sel]], lm.dirs[ll[sel]])
                out = shoot(mesh, *src, f[sel], b[sel], *((r0[sel], th0[sel]) if guess else (None, None)))
                r[sel], th[sel], err[sel] = _retry_misses(mesh, src, f[sel], b[sel], *out) if retry else out
        return r, th, err / mesh.mean_edge_length

    def _assign_unique(self, f, b):
        mesh, lm = self.source_mesh, self._lm
        h = mesh.mean_edge_length
        n = len(f)
        out = Assignment(np.full(n, -1, np.int64), np.full(n, -1, np.int64), np.full(n, -1, np.int64),
                         np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.inf), np.full(n, np.nan))
        if not n:
            return out
        dc = np.einsum("ni,cni->cn", b, self._dmin[:, mesh.F[f]])        # (C, n) heat distance per chart
        seed = self._amin[:, mesh.nearest_vertices(f, b)]                  # (C, n) seed landmark per chart
        d0 = dc.min(axis=0)
        snap = self._snap.max(initial=0.0)
        cand = (dc <= d0 + 0.1 * d0 + 2.0 * h + snap) & (seed >= 0) & (dc < 0.5 * _BIG)
        # far beyond the cutoff by heat distance: not worth shooting
        far = d0 > 1.15 * self._reach + 3.0 * h + snap
        cand &= ~far
        best = np.argmin(dc, axis=0)
        fi = np.flatnonzero(far & (d0 < 0.5 * _BIG))
        out.landmark[fi] = seed[best[fi], fi]
        out.distance[fi] = d0[fi]
        cc, pp = np.nonzero(cand)
        if len(pp):
            ll, r, th, err = self._descend(seed[cc, pp], f[pp], b[pp])
            key = np.where(err <= MISS_H, r, _BIG + np.nan_to_num(err, nan=1.0))
            order = np.lexsort((key, pp))
            first = order[np.concatenate([[True], np.diff(pp[order]) != 0])]
            p = pp[first]
            out.landmark[p], out.r[p], out.theta[p], out.error[p] = ll[first], r[first], th[first], err[first]
            out.distance[p] = r[first]
        has = out.landmark >= 0
        out.chart[has] = lm.chart[out.landmark[has]]
        out.point[has] = lm.index[out.landmark[has]]
        return out

    def assign(self, faces, bary):
        """Closest landmark (geodesic Voronoi over all charts' landmarks) and
        logmap (r, theta) of source surface points: an :class:`Assignment`.
        Points farther than ~1.15 x the largest radius (by heat distance)
        from every landmark are not shot (r, theta NaN; ``distance`` the
        heat estimate)."""
        faces, bary = self.source_mesh.check_points(faces, bary)
        uf, ub, inv = _unique_points(faces, bary)
        return self._assign_unique(uf, ub).take(inv)

    # ------------------------------------------------------------ transfer
    def transfer(self, faces, bary):
        """Carry source contacts (faces, bary on the source topology, any
        number of frames stacked) to the target mesh: a :class:`Transfer`."""
        t0 = time.perf_counter()
        faces, bary = self.source_mesh.check_points(faces, bary)
        uf, ub, inv = _unique_points(faces, bary)
        radii = np.array([self.radius if c.radius is None else c.radius for c in self.charts])
        a = self._assign_unique(uf, ub)
        n = len(uf)
        reason = np.full(n, "", dtype=object)
        shot = np.isfinite(a.r)
        reason[~shot] = "radius"
        reason[shot & ~(a.error <= MISS_H)] = "missed"
        ok = reason == ""
        ch = np.where(a.chart >= 0, a.chart, 0)
        reason[ok & (a.r > radii[ch])] = "radius"
        empty = np.array([c.target_axis is None for c in self.charts])
        reason[(reason == "") & empty[ch]] = "empty chart"
        tf = np.full(n, -1, np.int64)
        tb = np.full((n, 3), np.nan)
        go = np.flatnonzero(reason == "")
        if len(go):
            c, T = a.chart[go], self._lm.target
            lf, lb, ld = (x[a.landmark[go]] for x in T)
            scale = self.lambdas[c, 0]
            f0, b0, d0 = tangent.rotate(self.target_mesh, lf, lb, ld, a.theta[go])
            res = trace(self.target_mesh, f0, b0, d0, scale * a.r[go])
            zero = a.r[go] <= 0
            res.faces[zero], res.bary[zero] = lf[zero], lb[zero]
            # stopped by a mesh boundary (potpourri3d may come back ~1e-7 short of the length on a
            # closed mesh, which geodesics.trace flags too: ignore shortfalls below 1e-6 h)
            short = res.hit_boundary & (scale * a.r[go] - res.length > 1e-6 * self.target_mesh.mean_edge_length)
            reason[go[short]] = "boundary"
            tf[go], tb[go] = res.faces, res.bary
        kept = reason == ""
        tf[~kept], tb[~kept] = -1, np.nan
        full = reason[inv].astype(str)
        counts = self._counts(full, a.chart[inv], n)
        return Transfer(tf[inv], tb[inv], kept[inv], full, counts, a.take(inv), time.perf_counter() - t0)

    def _counts(self, reason, chart, unique):
        counts = {"total": int(len(reason)), "unique": int(unique), "kept": int((reason == "").sum())}
        for r in REASONS:
            counts[r] = int((reason == r).sum())
        per = {}
        for c, ch in enumerate(self.charts):
            m = chart == c
            per[ch.name] = {"kept": int((m & (reason == "")).sum()),
                            **{r: int((m & (reason == r)).sum()) for r in REASONS},
                            "radial_scale": float(self.lambdas[c, 0]), "axis_scale": float(self.lambdas[c, 1]),
                            "anchor": ch.anchor}
        counts["per_chart"] = per
        counts["no_chart"] = int((chart < 0).sum())
        counts["scales"] = self.scales
        return counts

    # ------------------------------------------------------------ persistence
    def landmarks(self, chart):
        """(faces, bary) of chart ``chart``'s source landmarks and its target
        landmarks (None for an empty chart)."""
        c = args.number("chart", chart, lo=0, hi=len(self.charts) - 1, integer=True)
        lm = self._lm
        s = slice(lm.offsets[c], lm.offsets[c + 1])
        return (lm.faces[s], lm.bary[s]), (None if self.charts[c].target_axis is None else
                                           (lm.target[0][s], lm.target[1][s]))

    def to_dict(self):
        """JSON-safe dict, schema 1: ``{"schema": 1, "kind": "retarget_atlas",
        "radius": m, "scales": 'auto' | 'explicit' (missing: 'explicit'),
        "source_mesh": fingerprint, "target_mesh": fingerprint, "charts": [{"name", "source_axis": Axis.to_dict(), "target_axis":
        Axis.to_dict() or None, "radial_scale", "axis_scale", "radius": m or
        None, "anchor": 'base' | 'tip' (missing: 'base')}]}`` - the annotation only; landmarks and heat tables are
        rebuilt by :meth:`from_dict` (~1 s on a 24k-face hand)."""
        return {
            "schema": SCHEMA_VERSION, "kind": KIND, "radius": self.radius, "scales": self.scales,
            "source_mesh": self.source_mesh.fingerprint, "target_mesh": self.target_mesh.fingerprint,
            "charts": [{"name": c.name, "source_axis": c.source_axis.to_dict(),
                        "target_axis": None if c.target_axis is None else c.target_axis.to_dict(),
                        "radial_scale": c.radial_scale, "axis_scale": c.axis_scale, "radius": c.radius,
                        "anchor": c.anchor} for c in self.charts],
        }

    @classmethod
    def from_dict(cls, d, source_mesh, target_mesh):
        """Rebuild an atlas saved by :meth:`to_dict` on the same topologies."""
        if not isinstance(d, dict) or d.get("kind") != KIND:
            raise ContactEditError("This is not a saved retargeting atlas")
        if d.get("schema") != SCHEMA_VERSION:
            raise ContactEditError(f"Saved atlas schema {d.get('schema')!r} is not supported "
                                   f"(this version reads schema {SCHEMA_VERSION})")
        for key, m, what in (("source_mesh", source_mesh, "source"), ("target_mesh", target_mesh, "target")):
            if not isinstance(m, SurfaceMesh):
                raise ContactEditError(f"{key} must be a SurfaceMesh, got {type(m).__name__}")
            if d.get(key) != m.fingerprint:
                raise ContactEditError(f"The saved atlas was made for another {what} mesh "
                                       f"({d.get(key)}, this one is {m.fingerprint})")
        try:
            charts = [Chart(Axis.from_dict(c["source_axis"], source_mesh),
                            None if c["target_axis"] is None else Axis.from_dict(c["target_axis"], target_mesh),
                            c["radial_scale"], c["axis_scale"], c["name"], c.get("radius"),
                            c.get("anchor", "base")) for c in d["charts"]]
        except (KeyError, TypeError, ValueError) as e:
            raise ContactEditError(f"The saved atlas is damaged ({type(e).__name__}: {e})") from None
        return cls(source_mesh, target_mesh, charts, d["radius"], d.get("scales", "explicit"))
