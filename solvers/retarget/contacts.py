# SPDX-License-Identifier: GPL-3.0-or-later
"""Per-frame hand-object contacts of a source motion (thesis 6.2.1-6.2.2).

A :class:`SourceSequence` is the source motion as plain arrays: the source
hand's world vertices per frame on one topology, the object's local mesh and
its world matrix per frame, the table box, and optionally the given contacts
(object vertex indices per frame, as in GRAB).  :func:`extract_contacts`
turns it into :class:`SourceContacts`: per frame, paired points on the
source hand (faces, barycentric: topology, so pose independent) and on the
object (object-local positions and outward normals).

* ``mode='given'``: each given object vertex casts a ray along its normal to
  the source hand posed at that frame (flipped when it is inside the hand:
  penetration), pairs farther than ``cutoff`` dropped (the thesis' dense
  pairing, ``contact_edit.pairing.pair_by_rays``, here :func:`pair_near`:
  per frame only the hand faces near the contacts get a tree, and inside
  is read off the rays themselves instead of a winding number over the
  whole hand; on the generated test motion the kept pairs are the same);
* ``mode='distance'``: hand vertices within ``threshold`` of the object
  surface (or inside it) pair with their closest object point (6.2.1 item 2);
  the object is rigid, so its tree is built once in its own frame and only
  the hand vertices within its bounding box (+ ``threshold``) are queried.

World space and object space in metres (scene units); frames are indices
0..F-1 into the sequence (``frames`` holds the scene frame numbers).
"""
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from ...contact_edit.pairing import ray_hits


@dataclass
class SourceSequence:
    """The source motion.  ``hand_vertices`` (F,V,3) world; ``hand_faces``
    (T,3); ``object_vertices`` (Vo,3) and ``object_faces`` (To,3) in the
    object's own frame; ``object_matrices`` (F,4,4) world <- object (rigid);
    ``table`` a ``problem.Box`` or None; ``given_contacts`` None or F arrays
    of object vertex indices; ``frames`` (F,) scene frame numbers."""
    hand_vertices: np.ndarray
    hand_faces: np.ndarray
    object_vertices: np.ndarray
    object_faces: np.ndarray
    object_matrices: np.ndarray
    fps: float
    frames: np.ndarray = None
    table: object = None
    given_contacts: list = None
    object_name: str = "object"

    def __post_init__(self):
        self.hand_vertices = args.array("hand_vertices", self.hand_vertices, (None, None, 3))
        F, V = self.hand_vertices.shape[:2]
        if F < 1:
            raise ContactEditError("The source motion has no frames")
        self.hand_faces = args.indices("hand_faces", self.hand_faces, V, "hand vertices").reshape(-1, 3)
        self.object_vertices = args.array("object_vertices", self.object_vertices, (None, 3))
        self.object_faces = args.indices("object_faces", self.object_faces, len(self.object_vertices),
                                         "object vertices").reshape(-1, 3)
        self.object_matrices = args.array("object_matrices", self.object_matrices, (F, 4, 4))
        self.fps = args.positive("fps", self.fps)
        self.frames = np.arange(F) if self.frames is None else np.asarray(self.frames, np.int64)
        if self.frames.shape != (F,):
            raise ContactEditError(f"frames must hold one scene frame per source frame ({F})")
        if self.given_contacts is not None:
            if len(self.given_contacts) != F:
                raise ContactEditError(f"The given contacts cover {len(self.given_contacts)} frames, the motion {F}")
            self.given_contacts = [args.indices(f"given contacts of frame {f}", np.asarray(c).reshape(-1),
                                                len(self.object_vertices), "object vertices").reshape(-1)
                                   for f, c in enumerate(self.given_contacts)]

    @property
    def n_frames(self):
        return len(self.hand_vertices)

    def object_world(self, f, local):
        """World positions of object-local points at frame index f."""
        M = self.object_matrices[f]
        return local @ M[:3, :3].T + M[:3, 3]

    def hand_points(self, f, faces, bary):
        """World positions of source-hand surface points at frame index f."""
        V = self.hand_vertices[f]
        return np.einsum("ki,kij->kj", bary, V[self.hand_faces[faces]])


@dataclass
class SourceContacts:
    """Per frame (lists of F arrays): source-hand points ``hand_faces`` (c,),
    ``hand_bary`` (c,3); object points ``object_local`` (c,3) and outward
    normals ``object_normals_local`` (c,3) in the object's frame;
    ``distance`` (c,) the pair's gap at that frame (metres)."""
    hand_faces: list
    hand_bary: list
    object_local: list
    object_normals_local: list
    distance: list
    mode: str = "given"
    stats: dict = field(default_factory=dict)

    @property
    def counts(self):
        return np.array([len(f) for f in self.hand_faces])

    def stacked(self):
        """All frames' hand points stacked: (faces, bary, frame of each row)."""
        counts = self.counts
        if counts.sum() == 0:
            return np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, np.int64)
        return (np.concatenate(self.hand_faces), np.concatenate(self.hand_bary),
                np.repeat(np.arange(len(counts)), counts))


class _Posed:
    """The source hand at one frame, as much of a SurfaceMesh as the ray
    pairing needs (V, F, aabb, barycentric) without the per-frame
    validation cost; ``faces`` restricts it to those faces (indices into
    ``F``; ``F`` then holds only them, ``index`` maps back)."""

    def __init__(self, V, F, faces=None):
        import igl
        self.V = np.ascontiguousarray(V, float)
        self.index = np.arange(len(F)) if faces is None else np.asarray(faces, np.int64)
        self.F = np.ascontiguousarray(np.asarray(F, np.int64)[self.index])
        self.aabb = igl.AABB()
        self.aabb.init(self.V, self.F)

    def barycentric(self, faces, xyz):
        a, b, c = (self.V[self.F[faces, i]] for i in range(3))
        v0, v1, v2 = b - a, c - a, np.asarray(xyz, float) - a
        d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
        d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
        den = d00 * d11 - d01 * d01
        v = (d11 * d20 - d01 * d21) / den
        w = (d00 * d21 - d01 * d20) / den
        return np.column_stack([1.0 - v - w, v, w])


def _faces_near(V, F, xyz, reach, edge):
    """Indices of the faces of (V, F) that may meet a segment of length
    ``reach`` from one of the points ``xyz`` (k,3): those with a vertex in
    the points' bounding box grown by ``reach`` + ``edge`` (m, at least the
    longest edge)."""
    lo, hi = xyz.min(axis=0) - reach - edge, xyz.max(axis=0) + reach + edge
    inside = ((V >= lo) & (V <= hi)).all(axis=1)
    return np.flatnonzero(inside[F].any(axis=1))


def pair_near(xyz, normals, V, F, cutoff, mean_edge, max_edge):
    """The ray pairing of ``contact_edit.pairing.pair_by_rays`` (each point
    looks along its unit normal for the hand, flipped when it is inside the
    hand, pairs beyond ``cutoff`` dropped) on the posed hand (V, F) cut to
    the faces within ``cutoff`` of the points, which every kept ray meets.
    Inside is decided by the same rays instead of a winding number over the
    whole hand: the first hit within the cutoff along +n (else along -n)
    seen from behind its face (the hand closed and oriented outward); with
    no hit in either direction the point pairs with nothing either way.
    Returns (kept point indices, hand faces, bary, distance)."""
    near = _faces_near(V, F, xyz, cutoff, max_edge)
    if not len(near):
        return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0)
    hand = _Posed(V, F, near)
    eps = 1e-6 * mean_edge
    fn = np.cross(V[hand.F[:, 1]] - V[hand.F[:, 0]], V[hand.F[:, 2]] - V[hand.F[:, 0]])
    hits = []
    for sgn in (1.0, -1.0):
        d = sgn * normals
        faces, bary, t = ray_hits(hand, xyz - eps * d, d)
        ok = (faces >= 0) & (t - eps <= cutoff)
        back = ok & ((fn[np.maximum(faces, 0)] * d).sum(axis=1) > 0)
        hits.append((faces, bary, t, ok, back))
    (f_out, b_out, t_out, ok_out, back_out), (f_in, b_in, t_in, ok_in, back_in) = hits
    inside = np.where(ok_out, back_out, back_in)
    keep = np.where(inside, ok_in, ok_out)
    idx = np.flatnonzero(keep)
    ins = inside[idx]
    faces = np.where(ins, f_in[idx], f_out[idx])
    bary = np.where(ins[:, None], b_in[idx], b_out[idx])
    t = np.where(ins, t_in[idx], t_out[idx])
    return idx, hand.index[faces], bary.reshape(-1, 3), np.maximum(t - eps, 0.0)


def vertex_normals(V, F, incidence=None):
    """Area-weighted unit vertex normals (V,3) of a triangle mesh
    (``incidence``: :func:`_incidence` of F, reused across frames)."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = (incidence if incidence is not None else _incidence(F, len(V))) @ n
    ln = np.linalg.norm(N, axis=1, keepdims=True)
    return N / np.where(ln > 0, ln, 1.0)


def _incidence(F, n_vertices):
    """(V, T) sparse vertex-face incidence: row v sums the faces holding v."""
    from scipy.sparse import csr_matrix
    F = np.asarray(F, np.int64)
    return csr_matrix((np.ones(F.size), (F.reshape(-1), np.repeat(np.arange(len(F)), 3))),
                      shape=(n_vertices, len(F)))


def vertex_points(F, n_vertices, vertices):
    """(faces, bary) placing each vertex exactly: one face holding it and a
    one-hot barycentric coordinate."""
    vertices = np.asarray(vertices, np.int64)
    owner = np.full(n_vertices, -1, np.int64)
    for i in range(3):
        owner[F[:, i]] = np.arange(len(F))
    corner = np.argmax(F[np.maximum(owner, 0)] == np.arange(n_vertices)[:, None], axis=1)
    if (owner[vertices] < 0).any():
        raise ContactEditError("A contact vertex belongs to no triangle of the hand")
    bary = np.zeros((len(vertices), 3))
    bary[np.arange(len(vertices)), corner[vertices]] = 1.0
    return owner[vertices], bary


MODES = ("given", "distance")


FACING = 0.5      # a pair is kept when n_hand . n_object < -FACING (normals within 60 deg of opposed)


MAX_PAIRS = 300   # contact pairs kept per frame (spread over the hand); the pose solve uses a subset anyway


def _spread(P, k):
    """Indices of k of the points P (n,3), farthest-point sampled (the first
    one fixed: deterministic)."""
    n = len(P)
    if n <= k:
        return np.arange(n)
    chosen = np.empty(k, np.int64)
    chosen[0] = 0
    P = np.ascontiguousarray(P, float)
    diff = P - P[0]
    d = np.einsum("ij,ij->i", diff, diff)                 # squared: the same argmax, no square roots
    for i in range(1, k):
        j = int(np.argmax(d))
        chosen[i] = j
        diff = P - P[j]
        np.minimum(d, np.einsum("ij,ij->i", diff, diff), out=d)
    return np.sort(chosen)


def extract_contacts(seq, mode="given", threshold=0.004, cutoff=0.015, facing=FACING, max_pairs=MAX_PAIRS,
                     progress=None, stop=None):
    """:class:`SourceContacts` of every frame of ``seq`` (see the module doc).

    ``threshold`` (metres): the 'distance' mode's hand-object gap;
    ``cutoff`` (metres): the 'given' mode's longest ray.  ``facing``: pairs
    whose hand and object normals are not opposed (n_h . n_o >= -facing;
    e.g. an object vertex on the far side of a thin wall whose ray grazes
    the hand) are dropped and counted (``stats['dropped_not_facing']``);
    -1 keeps every pair.  ``max_pairs``: at most this many pairs per frame,
    spread over the hand by farthest-point sampling (0 = all; the thesis
    pairs densely, the pose solve uses a representative subset of these).
    ``progress(done, total)`` is called per frame;
    ``stop.is_set()`` cancels (a ContactEditError)."""
    mode = args.choice("mode", mode, MODES)
    threshold = args.positive("threshold", threshold)
    cutoff = args.positive("cutoff", cutoff)
    facing = args.number("facing", facing, lo=-1.0, hi=1.0)
    max_pairs = args.number("max_pairs", max_pairs, lo=0, integer=True)
    if mode == "given" and seq.given_contacts is None:
        raise ContactEditError("This motion has no given contacts: extract them by distance instead")
    Vo, Fo = seq.object_vertices, seq.object_faces
    No = vertex_normals(Vo, Fo)
    Fh = np.asarray(seq.hand_faces, np.int64)
    inc = _incidence(Fh, seq.hand_vertices.shape[1])        # hand vertex normals per frame: one sparse product
    e = np.linalg.norm(seq.hand_vertices[0][Fh] - seq.hand_vertices[0][Fh[:, [1, 2, 0]]], axis=2)
    edges = (float(e.mean()), 2.0 * float(e.max()))          # frame 0's mean (the rays' start offset), 2x longest
    obj = None
    if mode == "distance":
        import igl
        obj = igl.AABB()                                     # the object is rigid: its tree once, in its frame
        obj.init(np.ascontiguousarray(Vo), np.ascontiguousarray(Fo))
        fn = np.cross(Vo[Fo[:, 1]] - Vo[Fo[:, 0]], Vo[Fo[:, 2]] - Vo[Fo[:, 0]])
        fn /= np.linalg.norm(fn, axis=1, keepdims=True)
        used = np.unique(Fh)
        box_lo, box_hi = Vo.min(axis=0) - threshold, Vo.max(axis=0) + threshold
    out = SourceContacts([], [], [], [], [], mode=mode)
    F = seq.n_frames
    not_facing = paired = 0
    for f in range(F):
        if stop is not None and stop.is_set():
            raise ContactEditError("Cancelled")
        M = seq.object_matrices[f]
        R, t = M[:3, :3], M[:3, 3]
        if mode == "given":
            idx = seq.given_contacts[f]
            if len(idx) == 0:
                _append_empty(out)
            else:
                V = seq.hand_vertices[f]
                xyz, nrm = Vo[idx] @ R.T + t, No[idx] @ R.T
                nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
                keep, hf, hb, d = pair_near(xyz, nrm, V, Fh, cutoff, *edges)
                paired += len(keep)
                ok = _facing(seq, f, hf, hb, nrm[keep], inc) < -facing
                not_facing += int((~ok).sum())
                _append(out, hf[ok], hb[ok], Vo[idx[keep[ok]]], No[idx[keep[ok]]], d[ok], seq, f, max_pairs)
        else:
            import igl
            P = (seq.hand_vertices[f][used] - t) @ R          # object frame
            cand = np.flatnonzero(((P >= box_lo) & (P <= box_hi)).all(axis=1))   # farther: neither near nor in
            P = np.ascontiguousarray(P[cand])
            if len(P):
                d2, tri, C = obj.squared_distance(Vo, Fo, P)
                ins = igl.fast_winding_number(Vo, Fo, P) > 0.5
            else:
                d2, tri, C, ins = np.zeros(0), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros(0, bool)
            near = (np.sqrt(d2) <= threshold) | ins
            v = used[cand[near]]
            hf, hb = vertex_points(Fh, seq.hand_vertices.shape[1], v)
            on = fn[np.asarray(tri)[near]]
            ok = _facing(seq, f, hf, hb, on @ R.T, inc) < -facing
            not_facing += int((~ok).sum())
            _append(out, hf[ok], hb[ok], C[near][ok], on[ok], np.sqrt(d2[near])[ok], seq, f, max_pairs)
        if progress is not None:
            progress(f + 1, F)
    c = out.counts
    out.stats = {"mode": mode, "frames": int(F), "contact_frames": int((c > 0).sum()),
                 "pairs": int(c.sum()), "max_per_frame": int(c.max()) if F else 0,
                 "threshold_m": threshold, "cutoff_m": cutoff, "facing": facing,
                 "dropped_not_facing": not_facing, "max_pairs": max_pairs}
    if mode == "given":
        given = np.array([len(g) for g in seq.given_contacts])
        out.stats["given"] = int(given.sum())
        out.stats["paired"] = int(paired)
    return out


def _facing(seq, f, hf, hb, object_normals, incidence=None):
    """n_hand . n_object (k,) of pairs at frame f (hand vertex normals of the
    posed frame, blended barycentrically)."""
    if not len(hf):
        return np.zeros(0)
    V = seq.hand_vertices[f]
    N = vertex_normals(V, seq.hand_faces, incidence)
    n = np.einsum("ki,kij->kj", hb, N[seq.hand_faces[hf]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
    return (n * object_normals).sum(axis=1)


def _append(out, hf, hb, ol, on, d, seq=None, f=None, max_pairs=0):
    if max_pairs and len(hf) > max_pairs:
        keep = _spread(seq.hand_points(f, hf, hb), max_pairs)
        hf, hb, ol, on, d = hf[keep], hb[keep], ol[keep], on[keep], d[keep]
    out.hand_faces.append(np.asarray(hf, np.int64))
    out.hand_bary.append(np.asarray(hb, float).reshape(-1, 3))
    out.object_local.append(np.asarray(ol, float).reshape(-1, 3))
    out.object_normals_local.append(np.asarray(on, float).reshape(-1, 3))
    out.distance.append(np.asarray(d, float))


def _append_empty(out):
    _append(out, np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0))
