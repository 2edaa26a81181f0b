# SPDX-License-Identifier: GPL-3.0-or-later
"""Starting annotations from a skeleton (thesis 6.2.3): one axial curve per
finger and one on the palm, virtual markers at the fingertips, knuckles and
wrist.

An artist draws these with the artist tools; this module draws a first set
from bone segments so a rigged hand (or a source whose rest skeleton is
known) gets charts and markers in one click, to be edited afterwards.  A
point "on the palm side of a bone" is where a ray from the bone's segment
along its palm direction (the bone's local Z for the default hand and
Rigify; any unit vector) first leaves the skin.

Input: the skin as a :class:`SurfaceMesh` (rest pose or any pose: the
results are surface points), and per finger the chain of bone segments as
world positions (heads (k,3), tails (k,3)) and palm directions (k,3), in
the mesh's frame and units (metres).

The charts' scales lambda_s, lambda_a can also come from the annotation:
:func:`auto_scales` (the atlas's ``scales='auto'``) derives them from the
paired axes' geodesic lengths and the girths around them.
"""
from dataclasses import dataclass

import numpy as np

from ...contact_edit.embedding import axis_through
from ...contact_edit.errors import ContactEditError
from ...contact_edit.pairing import ray_hits


@dataclass
class FingerBones:
    """One finger (or the palm): ``heads``/``tails`` (k,3) of its bones,
    base first; ``palm`` (k,3) unit palm-side directions; ``name``."""
    name: str
    heads: np.ndarray
    tails: np.ndarray
    palm: np.ndarray


def consistent_palm(palm):
    """(k, 3) a chain's palm-side directions, each one that points against
    the last (distal) bone's flipped: a robot's abduction link, whose bone
    frame follows its joint axis, can face the back of the finger (the
    Allegro's ff/mf/rf base bones: -Z where the others are +Z), which put
    the axis's start and the knuckle marker on the wrong side.  A direction
    perpendicular to the distal one is kept (the thumb's base)."""
    Z = np.array(palm, float).reshape(-1, 3)
    Z[Z @ Z[-1] < -1e-6] *= -1.0
    return Z


JITTER = 0.03          # radians: a missed ray is retried tilted by this much (8 directions, then twice as far)
NEAR_SKIN = 0.05       # x the skin's bounding diagonal: a ray from outside the skin this near takes the nearest point


def _hit(mesh, origins, dirs, what):
    """First skin hits of rays; a ray that misses (it can slip through a
    vertex or an edge exactly on its line, e.g. a fingertip's pole) is
    retried tilted by ``JITTER`` and 2 ``JITTER`` radians in 8 directions.
    One that still misses starts outside the skin: where the skin has gaps
    between its links (a robot's wrapper built from its collision boxes
    leaves a bone bare between two of them) it takes the skin point nearest
    its origin, when that is within ``NEAR_SKIN`` of the skin's size;
    farther, the skin is not around the bones (an error)."""
    O = np.asarray(origins, float).reshape(-1, 3)
    D = _unit(np.asarray(dirs, float).reshape(-1, 3))
    f, b, t = ray_hits(mesh, O, D)
    for i in np.flatnonzero(f < 0):
        d = D[i]
        a = np.cross(d, (1.0, 0.0, 0.0) if abs(d[0]) < 0.9 else (0.0, 1.0, 0.0))
        a /= np.linalg.norm(a)
        c = np.cross(d, a)
        phi = np.arange(8) * np.pi / 4
        tilt = np.concatenate([np.full(8, JITTER), np.full(8, 2 * JITTER)])
        side = np.cos(np.tile(phi, 2))[:, None] * a + np.sin(np.tile(phi, 2))[:, None] * c
        cand = np.cos(tilt)[:, None] * d + np.sin(tilt)[:, None] * side
        fi, bi, ti = ray_hits(mesh, np.repeat(O[i:i + 1], len(cand), 0), cand)
        ok = np.flatnonzero(fi >= 0)
        if len(ok):
            f[i], b[i] = fi[ok[0]], bi[ok[0]]
    miss = np.flatnonzero(f < 0)
    if len(miss):
        fc, bc = mesh.closest_points(O[miss])
        gap = np.linalg.norm(mesh.positions(fc, bc) - O[miss], axis=1)
        if (gap > NEAR_SKIN * np.linalg.norm(np.ptp(mesh.V, axis=0))).any():
            raise ContactEditError(f"No skin around {what}: is the skin around the bones?")
        f[miss], b[miss] = fc, bc
    return f, b


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def finger_axis(mesh, finger, samples=(0.35, 0.5, 0.5)):
    """The axial curve of a finger on ``mesh``: through the palm-side skin
    points at fraction ``samples[0]`` of the first bone, ``samples[1]`` of
    each middle bone and ``samples[2]`` of the last, base to tip (an
    ``contact_edit.axis.Axis``)."""
    H, T, Z = (np.asarray(a, float).reshape(-1, 3) for a in (finger.heads, finger.tails, finger.palm))
    k = len(H)
    s = np.array([samples[0]] + [samples[1]] * max(0, k - 2) + ([samples[2]] if k > 1 else []))[:k]
    origins = H + s[:, None] * (T - H)
    f, b = _hit(mesh, origins, _unit(Z), f"the {finger.name} bones")
    pts = [(int(f[i]), b[i]) for i in range(k)]
    if k == 1:                        # one bone: its base and tip sides
        o2 = H + 0.85 * (T - H)
        f2, b2 = _hit(mesh, o2, _unit(Z), f"the {finger.name} bone")
        pts.append((int(f2[0]), b2[0]))
    return axis_through(mesh, pts)


def finger_markers(mesh, finger):
    """Virtual marker points of a finger: its tip (along the last bone past
    the tail) and the back of its base knuckle (against the palm direction);
    returns (faces (2,), bary (2,3))."""
    H, T, Z = (np.asarray(a, float).reshape(-1, 3) for a in (finger.heads, finger.tails, finger.palm))
    tip_dir = _unit(T[-1] - H[-1])
    o = np.vstack([T[-1] - 0.3 * (T[-1] - H[-1]), H[0] + 0.2 * (T[0] - H[0])])
    d = np.vstack([tip_dir, -_unit(Z[0])])
    return _hit(mesh, o, d, f"the {finger.name} tip and knuckle")


def hand_annotations(mesh, fingers, palm=None):
    """{name: Axis} per finger (+ 'palm' when ``palm`` is given) and the
    marker points (faces (m,), bary (m,3), names (m,)) of the whole hand."""
    axes, mf, mb, names = {}, [], [], []
    for fb in list(fingers) + ([palm] if palm is not None else []):
        axes[fb.name] = finger_axis(mesh, fb)
        if fb is palm:
            continue
        f, b = finger_markers(mesh, fb)
        mf.append(f)
        mb.append(b)
        names += [f"{fb.name} tip", f"{fb.name} knuckle"]
    if not mf:
        raise ContactEditError("No fingers to annotate")
    return axes, (np.concatenate(mf), np.vstack(mb), names)


# ---------------------------------------------------------------- automatic chart scales (6.2.3)
SCALE_MODES = ("auto", "explicit")
SECTION_RANGE = (0.4, 0.9)        # fractions of an axis's arc length where its girth is sampled: the free
                                  # part of a finger (nearer the base a section runs into the palm and
                                  # depends on the pose: the same hand in two poses differed by 9 % at the
                                  # thumb over 0.15-0.85, by < 0.1 % here; the tip's cap is left out)
SECTION_SAMPLES = 9               # girth samples per axis, at most


@dataclass
class ChartScales:
    """The automatic lambda_s (``radial``) and lambda_a (``axial``) of one
    chart and what they come from: the axes' geodesic lengths and the
    median girths (perimeter of the cross-section perpendicular to the axis,
    over ``SECTION_RANGE`` of its length), in mesh units (metres)."""
    radial: float
    axial: float
    source_length: float
    target_length: float
    source_girth: float
    target_girth: float

    def to_dict(self):
        return {k: float(getattr(self, k)) for k in self.__dataclass_fields__}


def section_perimeter(mesh, face, point, normal):
    """Length (mesh units) of the closed cross-section of ``mesh`` by the
    plane through ``point`` with ``normal`` that passes through ``face``:
    the connected part of the cut (faces joined across cut edges), so the
    other fingers the plane also cuts do not count.  NaN when the plane
    misses ``face``."""
    V, F = mesh.V, mesh.F
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    s = (V - np.asarray(point, float)) @ n
    pos = s[F] >= 0.0                                          # (m,3)
    cut = pos.any(axis=1) & ~pos.all(axis=1)
    if not cut[face]:
        return float("nan")
    # the two cut edges of every cut face: edge c runs F[f,c] -> F[f,c+1]
    ec = pos != np.roll(pos, -1, axis=1)                       # (m,3) edge c changes sign
    fi = np.flatnonzero(cut)
    e = ec[fi]
    a, b = F[fi[:, None], np.arange(3)], F[fi[:, None], (np.arange(3) + 1) % 3]
    t = s[a] / np.where(e, s[a] - s[b], 1.0)
    P = V[a] + t[..., None] * (V[b] - V[a])                    # (k,3,3) crossing points (valid where e)
    c0, c1 = np.argmax(e, axis=1), 2 - np.argmax(e[:, ::-1], axis=1)
    r = np.arange(len(fi))
    seg = np.linalg.norm(P[r, c0] - P[r, c1], axis=1)
    # faces joined across their cut edges: the cut's connected pieces
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    local = np.full(mesh.n_faces, -1, np.int64)
    local[fi] = r
    opp = mesh.opp.reshape(-1, 3)[fi]
    nb = np.where(e & (opp >= 0), local[np.maximum(opp, 0) // 3], -1)
    i, j = np.nonzero(nb >= 0)
    g = coo_matrix((np.ones(len(i)), (i, nb[i, j])), shape=(len(fi), len(fi)))
    lab = connected_components(g, directed=False)[1]
    return float(seg[lab == lab[local[face]]].sum())


def axis_girth(axis):
    """Median cross-section perimeter (mesh units) along the middle of
    ``axis`` (``SECTION_RANGE`` of its arc length), the plane perpendicular
    to the axis direction at its walked points."""
    st = axis.walk()
    arc = np.concatenate([[0.0], np.cumsum(axis.lengths)])
    frac = arc / max(arc[-1], 1e-300)
    idx = np.flatnonzero((frac >= SECTION_RANGE[0]) & (frac <= SECTION_RANGE[1]))
    if len(idx) < 3:                        # a coarse axis: sample its own inner points anyway
        idx = np.arange(1, max(st.count - 1, 2)) if st.count > 2 else np.arange(st.count)
    idx = idx[np.unique(np.linspace(0, len(idx) - 1, min(SECTION_SAMPLES, len(idx))).round().astype(int))]
    P = axis.mesh.positions(st.faces[idx], st.bary[idx])
    g = np.array([section_perimeter(axis.mesh, int(f), p, d) for f, p, d in zip(st.faces[idx], P, st.dirs[idx])])
    g = g[np.isfinite(g) & (g > 0)]
    if not len(g):
        raise ContactEditError("Cannot measure the girth around an axis: is it drawn on the skin's surface?")
    return float(np.median(g))


def auto_scales(source_axis, target_axis):
    """The automatic lambda_s, lambda_a of a chart (one rule for every hand
    pair, no tuning): the transfer is isometric - a contact keeps its
    geodesic distance from the axis base (lambda_a) and from the axis
    (lambda_s), as it must to lie on the same object - except where the
    target is smaller, where it is shrunk with the target:

        lambda_a = min(1, L_source / L_target)   (the atlas walks the target
                   axis at the source's arc-length *fractions*: this ratio
                   turns them back into the source's arc lengths)
        lambda_s = min(1, G_target / G_source)

    with L the axes' geodesic lengths and G the median girths around them
    (:func:`axis_girth`).  Returns a :class:`ChartScales`."""
    Ls, Lt = float(np.sum(source_axis.lengths)), float(np.sum(target_axis.lengths))
    if not (Ls > 0 and Lt > 0):
        raise ContactEditError("An axis of zero length cannot be scaled: redraw it")
    Gs, Gt = axis_girth(source_axis), axis_girth(target_axis)
    return ChartScales(min(1.0, Gt / Gs), min(1.0, Ls / Lt), Ls, Lt, Gs, Gt)
