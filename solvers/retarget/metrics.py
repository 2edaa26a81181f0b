# SPDX-License-Identifier: GPL-3.0-or-later
"""Retargeting metrics (thesis 6.3, Fig. 6.11): intersection volumes of the
posed target hand with the objects, itself and the table, contact and marker
errors, per frame and summed over a sequence.

Intersection volume (§6.3): the penetrating hand vertices are clustered on
the hand mesh (connected components of its edges between penetrating
vertices, scipy.sparse.csgraph), each cluster's convex hull volume (scipy
ConvexHull; fewer than 4 points or a flat cluster: 0) is summed and given as
a percentage of the hand's volume (divergence theorem on the hand mesh).
Where the thesis casts rays, penetration is decided here by the generalized
winding number (libigl ``fast_winding_number`` > 1/2: the exact inside test
of a closed mesh, robust to small holes and exactly the parity of a ray
count where the mesh is closed):

* hand-object: hand vertices inside an object mesh;
* self: hand vertices inside *other* parts of the hand - each vertex is
  moved ``SELF_OFFSET`` h outward along its normal (off its own surface)
  and tested against the whole hand; a non-penetrating hand gives 0;
* table: hand vertices where the table box's SDF is negative.

For one part pushed into another (a sphere into a box, two spheres) the
hull of the penetrating cap is the exact intersection volume in the limit
of fine meshes; it is an overestimate for non-convex overlaps (the thesis
says so too).  :func:`frame_metrics` measures one frame, :func:`sequence_metrics`
a sequence given as arrays, :func:`retarget_metrics` a retargeted motion (the
target rig posed frame by frame, the problem's contacts and markers, the
source sequence's object and table).  Cost: the self test dominates, ~0.12 s
CPU per frame on the 24k-face default hand (the object and table tests ~0.01
s): measure every k-th frame (``every``) of long sequences.  Units:
positions in metres (scene units), volumes in m^3, percentages in %,
distances in metres; bpy-free.
"""
from dataclasses import asdict, dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError

SELF_OFFSET = 0.05       # h: how far a vertex is moved off its own surface for the self test


@dataclass
class Intersection:
    """One kind of intersection in one frame: ``volume`` (m^3, summed hull
    volumes), ``percent`` of the hand's volume, penetrating ``vertices`` and
    their ``clusters``."""
    volume: float = 0.0
    percent: float = 0.0
    vertices: int = 0
    clusters: int = 0


@dataclass
class FrameMetrics:
    """The metrics of one frame.  Contact and marker values are NaN when the
    frame has none (``contacts`` / ``markers`` = 0)."""
    object: Intersection
    self: Intersection
    table: Intersection
    contacts: int = 0
    contact_mean: float = float("nan")     # m, mean |p_hand - p_object|
    contact_max: float = float("nan")      # m
    normal_alignment: float = float("nan")  # mean of -n_hand . n_object (1 = opposed, as in a grasp)
    markers: int = 0
    marker_mean: float = float("nan")      # m, mean |marker - its target|
    marker_max: float = float("nan")       # m

    def to_dict(self):
        return _clean(asdict(self))


def _clean(x):
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def _vertices(name, V):
    return args.array(name, V, (None, 3))


def _faces(name, F, n):
    F = args.indices(name, F, n, "vertices")
    if F.ndim != 2 or F.shape[1] != 3:
        raise ContactEditError(f"{name} must be triangles of shape (m, 3), got {F.shape}")
    return F


def mesh_volume(V, F):
    """Enclosed volume (m^3) of a closed triangle mesh (divergence theorem;
    the absolute value, so either orientation works)."""
    V = np.asarray(V, float)
    return abs(float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum()) / 6.0)


def vertex_normals(V, F):
    """Area-weighted unit vertex normals of a posed mesh."""
    N = np.zeros_like(V)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    for c in range(3):
        np.add.at(N, F[:, c], n)
    return N / np.maximum(np.linalg.norm(N, axis=1, keepdims=True), 1e-300)


def inside_mesh(V, F, points):
    """(k,) bool: points inside the closed mesh (V, F) (generalized winding
    number > 1/2, libigl's fast winding number).  Points outside the mesh's
    bounding box are not evaluated."""
    import igl
    P = np.asarray(points, float)
    out = np.zeros(len(P), bool)
    if not len(P) or not len(F):
        return out
    lo, hi = V.min(axis=0), V.max(axis=0)
    cand = np.flatnonzero(((P >= lo) & (P <= hi)).all(axis=1))
    if len(cand):
        w = igl.fast_winding_number(np.ascontiguousarray(V, float), np.ascontiguousarray(F, np.int64),
                                    np.ascontiguousarray(P[cand]))
        out[cand] = w > 0.5
    return out


def clusters(F, mask):
    """Cluster labels (n,) of the masked vertices (-1 elsewhere): connected
    components of the mesh edges whose both ends are masked."""
    n = len(mask)
    lab = np.full(n, -1, np.int64)
    idx = np.flatnonzero(mask)
    if not len(idx):
        return lab
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    e = e[mask[e[:, 0]] & mask[e[:, 1]]]
    pos = np.full(n, -1, np.int64)
    pos[idx] = np.arange(len(idx))
    g = coo_matrix((np.ones(len(e)), (pos[e[:, 0]], pos[e[:, 1]])), shape=(len(idx), len(idx)))
    _, lab[idx] = connected_components(g, directed=False)
    return lab


def hull_volume(points):
    """Convex hull volume (m^3) of a point set; 0 for fewer than 4 points or
    a flat / degenerate set."""
    from scipy.spatial import ConvexHull, QhullError
    P = np.asarray(points, float)
    if len(P) < 4:
        return 0.0
    try:
        return float(ConvexHull(P).volume)
    except (QhullError, ValueError):
        return 0.0


def intersection(V, F, mask, hand_volume):
    """:class:`Intersection` of the masked (penetrating) hand vertices."""
    lab = clusters(F, mask)
    k = int(lab.max()) + 1
    if k == 0:
        return Intersection()
    order = np.argsort(lab, kind="stable")
    order = order[lab[order] >= 0]
    cuts = np.flatnonzero(np.diff(lab[order])) + 1
    vol = sum(hull_volume(V[g]) for g in np.split(order, cuts))
    return Intersection(vol, 100.0 * vol / hand_volume if hand_volume > 0 else float("nan"), int(mask.sum()), k)


def self_penetrating(V, F, offset=None):
    """(n,) bool: hand vertices inside other parts of the hand: each vertex
    moved ``offset`` (m; default SELF_OFFSET mean edge lengths) outward along
    its normal is tested against the whole hand."""
    if offset is None:
        offset = SELF_OFFSET * float(np.linalg.norm(V[F[:, [1, 2, 0]]] - V[F], axis=2).mean())
    return inside_mesh(V, F, V + offset * vertex_normals(V, F))


def _pairs(a, b, what):
    a = args.array(f"{what} hand points", a, (None, 3))
    b = args.array(f"{what} target points", b, (len(a), 3))
    return np.linalg.norm(a - b, axis=1)


def frame_metrics(hand_vertices, hand_faces, objects=(), table=None, *, hand_points=None, object_points=None,
                  hand_normals=None, object_normals=None, marker_points=None, marker_targets=None,
                  hand_volume=None, self_intersection=True):
    """The metrics of one frame.

    ``hand_vertices`` (V,3) posed target hand (world, m), ``hand_faces``
    (T,3); ``objects`` a list of (vertices (n,3) world, faces); ``table`` an
    object with ``sdf(xyz) -> (n,)`` (negative inside; the retargeting Box)
    or None.  Contacts: ``hand_points``/``object_points`` (c,3) paired
    points, optional unit ``hand_normals``/``object_normals`` (c,3);
    markers: ``marker_points`` (m,3) on the hand and their
    ``marker_targets`` (m,3).  ``hand_volume`` (m^3; default: the mesh's)."""
    V = _vertices("hand vertices", hand_vertices)
    F = _faces("hand faces", hand_faces, len(V))
    vol = mesh_volume(V, F) if hand_volume is None else args.positive("hand_volume", hand_volume)
    inside = np.zeros(len(V), bool)
    for i, ob in enumerate(objects):
        if not (isinstance(ob, (tuple, list)) and len(ob) == 2):
            raise ContactEditError(f"object {i} must be a pair (vertices, faces)")
        OV = _vertices(f"object {i} vertices", ob[0])
        inside |= inside_mesh(OV, _faces(f"object {i} faces", ob[1], len(OV)), V)
    obj = intersection(V, F, inside, vol)
    slf = intersection(V, F, self_penetrating(V, F), vol) if self_intersection else Intersection()
    if table is None:
        tab = Intersection()
    else:
        if not callable(getattr(table, "sdf", None)):
            raise ContactEditError(f"table must be a box with an sdf(xyz) method, got {type(table).__name__}")
        tab = intersection(V, F, np.asarray(table.sdf(V), float) < 0.0, vol)
    out = FrameMetrics(obj, slf, tab)
    if hand_points is not None and len(hand_points):
        d = _pairs(hand_points, object_points, "contact")
        out.contacts, out.contact_mean, out.contact_max = len(d), float(d.mean()), float(d.max())
        if hand_normals is not None and object_normals is not None:
            nh = args.array("hand normals", hand_normals, (len(d), 3))
            no = args.array("object normals", object_normals, (len(d), 3))
            out.normal_alignment = float(-np.einsum("ij,ij->i", nh, no).mean())
    if marker_points is not None and len(marker_points):
        d = _pairs(marker_points, marker_targets, "marker")
        out.markers, out.marker_mean, out.marker_max = len(d), float(d.mean()), float(d.max())
    return out


@dataclass
class SequenceMetrics:
    """``per_frame``: name -> (F,) array (NaN where not measured);
    ``summary``: JSON-friendly means, maxima and sums."""
    per_frame: dict
    summary: dict

    def to_dict(self):
        return {"per_frame": {k: _clean(list(v)) for k, v in self.per_frame.items()},
                "summary": _clean(self.summary)}


def sequence_metrics(hand_vertices, hand_faces, objects=(), table=None, *, contacts=None, markers=None,
                     violations=None, solve_times=None, every=1, self_intersection=True):
    """Metrics of a whole sequence.

    ``hand_vertices`` (F,V,3); ``objects`` a list of (vertices (F,n,3) per
    frame or (n,3) static, faces); ``table`` a box (static), a list of F
    boxes, or None; the hand volume is frame 0's; ``contacts`` a list of F
    dicts with ``hand_points``, ``object_points`` and optionally
    ``hand_normals``, ``object_normals`` (or None / empty for a frame
    without contact); ``markers`` a pair (points (F,m,3), targets (F,m,3));
    ``violations`` (F,) acceleration violations per frame and
    ``solve_times`` (F,) seconds, passed through.  Intersections are
    measured on every ``every``-th frame (NaN on the others)."""
    HV = args.array("hand vertices", hand_vertices, (None, None, 3))
    nF = len(HV)
    F = _faces("hand faces", hand_faces, HV.shape[1])
    for i, ob in enumerate(objects):
        if not (isinstance(ob, (tuple, list)) and len(ob) == 2):
            raise ContactEditError(f"object {i} must be a pair (vertices, faces)")
        if np.ndim(ob[0]) == 3 and len(ob[0]) != nF:
            raise ContactEditError(f"object {i} must have vertices for each of the {nF} frames, got {len(ob[0])}")
    if contacts is not None and len(contacts) != nF:
        raise ContactEditError(f"contacts must have one entry per frame ({nF}), got {len(contacts)}")

    def frame(f):
        c = (contacts[f] or {}) if contacts is not None else {}
        m = {} if markers is None else {"marker_points": markers[0][f], "marker_targets": markers[1][f]}
        obs = [(ob[0] if np.ndim(ob[0]) == 2 else ob[0][f], ob[1]) for ob in objects]
        return HV[f], obs, table[f] if isinstance(table, (list, tuple)) else table, {**c, **m}
    return _sequence(nF, F, frame, violations, solve_times, every, self_intersection)


def retarget_metrics(rig, thetas, problem, seq, *, violations=None, solve_times=None, every=1,
                     self_intersection=True):
    """:func:`sequence_metrics` of a retargeted motion, frame by frame (no
    (F,V,3) stack): the target ``rig`` posed at ``thetas`` (F,D) (its skin
    and ``rig.faces``: the mesh, or a rigid hand's wrapper); the source
    sequence's object (``seq.object_vertices`` / ``object_faces`` in the
    object frame, ``seq.object_matrices`` (F,4,4) world <- object) and table
    (``seq.table``, else ``problem.table``); ``problem.contacts`` (F
    FrameContacts on the target rest skin, object points and normals world)
    and its markers (``marker_faces``/``marker_bary`` on the target,
    ``marker_xyz`` (F,m,3) the source markers' world positions)."""
    T = args.array("thetas", thetas, (None, None))
    nF = len(T)
    if getattr(rig, "faces", None) is None:
        raise ContactEditError("The target rig has no faces to measure intersections on")
    F = np.asarray(rig.faces, np.int64)
    if len(problem.contacts) != nF or len(seq.object_matrices) != nF:
        raise ContactEditError(f"thetas have {nF} frames but the problem has {len(problem.contacts)} "
                               f"and the sequence {len(seq.object_matrices)}")
    OV = np.asarray(seq.object_vertices, float)
    Mo = np.asarray(seq.object_matrices, float)
    table = getattr(seq, "table", None) or getattr(problem, "table", None)
    mf, mb = np.asarray(problem.marker_faces, np.int64), np.asarray(problem.marker_bary, float)

    def at(P, faces, bary):
        return np.einsum("ci,cij->cj", np.asarray(bary, float), P[F[np.asarray(faces, np.int64)]])

    def frame(f):
        P, N = rig.skin(T[f])
        kw = {"marker_points": at(P, mf, mb), "marker_targets": problem.marker_xyz[f]} if len(mf) else {}
        fc = problem.contacts[f]
        if fc is not None and len(fc.hand_faces):
            n = at(N, fc.hand_faces, fc.hand_bary)
            kw.update(hand_points=at(P, fc.hand_faces, fc.hand_bary), object_points=fc.object_xyz,
                      hand_normals=n / np.linalg.norm(n, axis=1, keepdims=True), object_normals=fc.object_normals)
        return P, [(OV @ Mo[f, :3, :3].T + Mo[f, :3, 3], seq.object_faces)], table, kw
    return _sequence(nF, F, frame, violations, solve_times, every, self_intersection)


def _sequence(nF, F, frame, violations, solve_times, every, self_intersection):
    """The per-frame loop shared by the two sequence entries: ``frame(f)``
    -> (hand vertices, objects, table, contact/marker keyword arrays)."""
    every = args.number("every", every, lo=1, integer=True)
    names = ["object_percent", "self_percent", "table_percent", "object_volume", "self_volume", "table_volume",
             "contacts", "contact_mean", "contact_max", "normal_alignment", "markers", "marker_mean", "marker_max"]
    per = {k: np.full(nF, np.nan) for k in names}
    vol = 0.0
    for f in range(nF):
        V, obs, tab, kw = frame(f)
        if f == 0:
            vol = mesh_volume(np.asarray(V, float), F)
        measure = f % every == 0
        fm = frame_metrics(V, F, obs if measure else (), tab if measure else None, hand_volume=vol,
                           self_intersection=self_intersection and measure, **kw)
        for kind in ("object", "self", "table"):
            it = getattr(fm, kind)
            per[f"{kind}_percent"][f] = it.percent if measure else np.nan
            per[f"{kind}_volume"][f] = it.volume if measure else np.nan
        for k in names[6:]:
            per[k][f] = getattr(fm, k)
    if violations is not None:
        per["violations"] = args.array("violations", violations, (nF,))
    if solve_times is not None:
        per["solve_time"] = args.array("solve_times", solve_times, (nF,))
    return SequenceMetrics(per, _summary(per, vol, nF, every))


def _summary(per, vol, nF, every):
    def stat(fn, x):
        x = x[np.isfinite(x)]
        return float(fn(x)) if len(x) else None
    s = {"frames": nF, "measured_every": every, "hand_volume": vol,
         "contact_frames": int((per["contacts"] > 0).sum())}
    for kind in ("object", "self", "table"):
        p = per[f"{kind}_percent"]
        s[kind] = {"mean_percent": stat(np.mean, p), "max_percent": stat(np.max, p),
                   "sum_percent": stat(np.sum, p), "frames_with": int((p > 0).sum())}
    with_c = per["contacts"] > 0
    s["contact"] = {"mean": stat(np.mean, per["contact_mean"][with_c]),
                    "max": stat(np.max, per["contact_max"][with_c]),
                    "normal_alignment": stat(np.mean, per["normal_alignment"][with_c]),
                    "pairs": int(np.nansum(per["contacts"]))}
    s["marker"] = {"mean": stat(np.mean, per["marker_mean"]), "max": stat(np.max, per["marker_max"])}
    if "violations" in per:
        s["violations"] = {"sum": stat(np.sum, per["violations"]), "frames_with": int((per["violations"] > 0).sum())}
    if "solve_time" in per:
        s["solve_time"] = {"mean": stat(np.mean, per["solve_time"]), "max": stat(np.max, per["solve_time"]),
                           "sum": stat(np.sum, per["solve_time"])}
    return s
