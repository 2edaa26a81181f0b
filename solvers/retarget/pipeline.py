# SPDX-License-Identifier: GPL-3.0-or-later
"""The retargeting pipeline (thesis 6.2), step by step, on plain arrays.

1. :func:`contacts.extract_contacts` — per-frame source contacts;
2. :func:`transfer_contacts` — through the :class:`atlas.Atlas` (built once
   on a reference frame of the source), every frame at once;
3. :func:`build_problem` — Eq. 6.3 per frame: markers, transferred contacts,
   table, prior (``problem.RetargetProblem``);
4. ``passes.pass1_root`` then ``passes.pass2`` (Eq. 6.8);
5. ``refine.refine`` (finite acceleration);
6. ``spline.fit`` (the bounded cubic B-spline per DOF), then
   ``refine.correct`` (its control points solved for Eq. 6.3 over all
   frames: the fitted curve brought back onto the contacts).

:func:`run` chains them into a :class:`RetargetResult`, which saves to and
loads from one ``.npz`` file (schema below) for ContactMPC and the CLI.
World space, metres; theta in the target rig's units; frames are indices
0..F-1 of the source sequence.
"""
import json
import time
from dataclasses import dataclass, field

import numpy as np

from ...contact_edit import args
from ...contact_edit.errors import ContactEditError
from .. import jsonable
from .problem import CONTACT_LOSSES
from .refine import CORRECT_ITER

SCHEMA = 1


@dataclass
class Markers:
    """Virtual markers (6.2.3): ``source_faces``/``source_bary`` (m,) on the
    source topology, ``target_faces``/``target_bary`` (m,) on the target's
    rest skin, ``weights`` (m,).  One-to-one, many-to-one (several target
    points on one source point, each weighted 1/n) and area-to-area (a
    transferred patch: equal counts) are all rows of these arrays."""
    source_faces: np.ndarray
    source_bary: np.ndarray
    target_faces: np.ndarray
    target_bary: np.ndarray
    weights: np.ndarray = None
    names: list = None

    def __post_init__(self):
        self.source_faces = np.asarray(self.source_faces, np.int64).reshape(-1)
        self.target_faces = np.asarray(self.target_faces, np.int64).reshape(-1)
        self.source_bary = np.asarray(self.source_bary, float).reshape(-1, 3)
        self.target_bary = np.asarray(self.target_bary, float).reshape(-1, 3)
        m = len(self.source_faces)
        if not (len(self.target_faces) == len(self.source_bary) == len(self.target_bary) == m):
            raise ContactEditError(f"Markers do not match: {m} source points, {len(self.target_faces)} target points")
        if m == 0:
            raise ContactEditError("No virtual markers: pair at least a few marker points on the two hands")
        self.weights = np.ones(m) if self.weights is None else np.broadcast_to(
            np.asarray(self.weights, float), (m,)).copy()

    @classmethod
    def joined(cls, parts):
        """One marker set from several (each a Markers)."""
        parts = list(parts)
        if not parts:
            raise ContactEditError("No virtual markers: pair at least a few marker points on the two hands")
        return cls(*(np.concatenate([getattr(p, a) for p in parts]) for a in
                     ("source_faces", "source_bary", "target_faces", "target_bary", "weights")),
                   names=sum([list(p.names or []) for p in parts], []))

    @classmethod
    def many_to_one(cls, source_face, source_bary, target_faces, target_bary, name=""):
        """Every target point on one source point, weights 1/n (the source
        marker weighs 1 in total)."""
        n = len(target_faces)
        return cls(np.full(n, source_face), np.repeat(np.asarray(source_bary, float).reshape(1, 3), n, 0),
                   target_faces, target_bary, np.full(n, 1.0 / max(n, 1)), [name] * n)

    def source_world(self, seq):
        """(F, m, 3) world positions of the source markers over the motion."""
        V, T = seq.hand_vertices, seq.hand_faces
        tri = V[:, T[self.source_faces]]                       # (F, m, 3, 3)
        return np.einsum("mi,fmij->fmj", self.source_bary, tri)


@dataclass
class TransferredContacts:
    """Per frame: target rest-skin points and their object points (object
    frame) for the contacts the atlas kept; ``counts`` per drop reason."""
    hand_faces: list
    hand_bary: list
    object_local: list
    object_normals_local: list
    counts: dict = field(default_factory=dict)
    time: float = 0.0
    charts: list = None               # per frame (c,) the chart of each contact (None: unknown)

    @property
    def per_frame(self):
        return np.array([len(f) for f in self.hand_faces])


def transfer_contacts(atlas, source_contacts):
    """All frames' source contacts through ``atlas`` in one call (the atlas
    deduplicates repeated points); the drop counts per reason."""
    t0 = time.perf_counter()
    faces, bary, frame = source_contacts.stacked()
    F = len(source_contacts.hand_faces)
    if len(faces) == 0:
        empty = [np.zeros(0, np.int64)] * F
        e3 = [np.zeros((0, 3))] * F
        return TransferredContacts(list(empty), list(e3), list(e3), list(e3), {"source": 0, "kept": 0})
    tr = atlas.transfer(faces, bary)
    kept = np.asarray(tr.kept, bool)
    ol = np.concatenate(source_contacts.object_local)
    on = np.concatenate(source_contacts.object_normals_local)
    out = TransferredContacts([], [], [], [], charts=[])
    chart = np.asarray(tr.assignment.chart, np.int64)
    for f in range(F):
        sel = np.flatnonzero((frame == f) & kept)
        out.charts.append(chart[sel])
        out.hand_faces.append(np.asarray(tr.faces, np.int64)[sel])
        out.hand_bary.append(np.asarray(tr.bary, float)[sel])
        out.object_local.append(ol[sel])
        out.object_normals_local.append(on[sel])
    out.counts = {"source": int(len(faces)), "kept": int(kept.sum()),
                  **{str(k): (int(v) if isinstance(v, (int, np.integer)) else v) for k, v in dict(tr.counts).items()}}
    out.time = time.perf_counter() - t0
    return out


def build_problem(seq, rig, transferred, markers, weights=None, table_vertices=None, length_unit=0.01,
                  contact_loss="l1"):
    """The Eq. 6.3 problem of every frame (``problem.RetargetProblem``),
    with the source's object as the solid of the penetration term;
    ``contact_loss`` 'l1' or 'l2' (``problem`` module docstring)."""
    from .problem import FrameContacts, RetargetProblem, ObjectMotion
    contacts = []
    for f in range(seq.n_frames):
        M = seq.object_matrices[f]
        R, t = M[:3, :3], M[:3, 3]
        n = transferred.object_normals_local[f] @ R.T
        groups = transferred.charts[f] if transferred.charts is not None else None
        contacts.append(FrameContacts(transferred.hand_faces[f], transferred.hand_bary[f],
                                      transferred.object_local[f] @ R.T + t,
                                      n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12),
                                      groups=groups))
    table = seq.table
    return RetargetProblem(rig=rig, fps=seq.fps, marker_faces=markers.target_faces,
                           marker_bary=markers.target_bary, marker_xyz=markers.source_world(seq),
                           marker_weights=markers.weights, contacts=contacts, table=table,
                           table_vertices=table_vertices, weights=weights, length_unit=length_unit,
                           contact_loss=contact_loss,
                           solid=ObjectMotion(seq.object_vertices, seq.object_faces, seq.object_matrices))


@dataclass
class RetargetOptions:
    """The pipeline's settings (defaults: the thesis and the authors' code,
    DESIGN.md section 8)."""
    contact_mode: str = "given"          # 'given' | 'distance'
    contact_threshold: float = 0.004     # metres ('distance' mode)
    pair_cutoff: float = 0.015           # metres (ray pairing)
    max_pairs: int = 300                 # contact pairs kept per frame (0 = all)
    workers: int = 1                     # pass-2 processes
    acc_threshold: float = 500.0         # deg/s or cm/s (fps x second difference)
    rounds: int = 20
    n_control: int = 80
    weights: dict = None
    length_unit: float = 0.01
    contact_loss: str = "l1"             # 'l1' | 'l2' (problem module docstring)
    correct: int = CORRECT_ITER          # LM iterations of refine.correct on the fitted curve (0: off)

    def check(self):
        args.choice("contact_mode", self.contact_mode, ("given", "distance"))
        args.positive("contact_threshold", self.contact_threshold)
        args.positive("pair_cutoff", self.pair_cutoff)
        args.number("max_pairs", self.max_pairs, lo=0, hi=10 ** 7, integer=True)
        args.number("workers", self.workers, lo=1, hi=64, integer=True)
        args.positive("acc_threshold", self.acc_threshold)
        args.number("rounds", self.rounds, lo=0, hi=1000, integer=True)
        args.number("n_control", self.n_control, lo=4, hi=100000, integer=True)
        args.choice("contact_loss", self.contact_loss, CONTACT_LOSSES)
        args.number("correct", self.correct, lo=0, hi=1000, integer=True)
        return self


@dataclass
class RetargetResult:
    """What a run produced.  ``theta_root`` (F,D) pass 1, ``theta_pass2``
    (F,D), ``theta`` (F,D) refined, ``invalid`` (F,D) samples left out of
    the fit, ``spline`` (``spline.CubicSpline``), ``contacts`` the
    transferred per-frame contacts, ``stats`` and ``timings`` dicts."""
    dof_names: list
    kinds: list
    frames: np.ndarray
    fps: float
    theta_root: np.ndarray = None
    theta_pass2: np.ndarray = None
    theta: np.ndarray = None
    invalid: np.ndarray = None
    spline: object = None
    contacts: TransferredContacts = None
    stats: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)

    def save(self, path):
        """One ``.npz`` (schema ``SCHEMA``): ``meta`` (JSON: schema, dof
        names and kinds, fps, stats, timings, the spline as
        ``spline.CubicSpline.to_dict``), the
        arrays ``frames``, ``theta_root``, ``theta_pass2``, ``theta``,
        ``invalid`` and the per-frame
        contacts stacked: ``contact_frame`` (c,), ``contact_hand_faces``
        (c,), ``contact_hand_bary`` (c,3), ``contact_object_local`` (c,3),
        ``contact_object_normals`` (c,3) (object frame; the object's matrix
        per frame is the scene's)."""
        meta = {"schema": SCHEMA, "dof_names": list(self.dof_names), "kinds": list(self.kinds),
                "fps": float(self.fps), "stats": self.stats, "timings": self.timings}
        arrays = {"frames": np.asarray(self.frames)}
        for k in ("theta_root", "theta_pass2", "theta", "invalid"):
            if getattr(self, k) is not None:
                arrays[k] = np.asarray(getattr(self, k))
        if self.spline is not None:
            meta["spline"] = self.spline.to_dict()
        if self.contacts is not None:
            c = self.contacts
            n = c.per_frame
            arrays["contact_frame"] = np.repeat(np.arange(len(n)), n)
            for key, lst, w in (("contact_hand_faces", c.hand_faces, None), ("contact_hand_bary", c.hand_bary, 3),
                                ("contact_object_local", c.object_local, 3),
                                ("contact_object_normals", c.object_normals_local, 3)):
                arrays[key] = np.concatenate(lst) if n.sum() else np.zeros((0,) if w is None else (0, w))
        arrays["meta"] = np.array(json.dumps(meta, default=jsonable.default))
        try:
            np.savez_compressed(path, **arrays)
        except OSError as e:
            raise ContactEditError(f"Cannot write the retargeting result to {path}: {e.strerror or e}") from None

    @classmethod
    def load(cls, path):
        from .spline import CubicSpline
        try:
            z = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as e:
            raise ContactEditError(f"Cannot read a retargeting result from {path}: {e}") from None
        meta = json.loads(str(z["meta"]))
        if meta.get("schema") != SCHEMA:
            raise ContactEditError(f"{path} has retargeting schema {meta.get('schema')}, this version reads {SCHEMA}")
        r = cls(meta["dof_names"], meta["kinds"], z["frames"], meta["fps"], stats=meta.get("stats", {}),
                timings=meta.get("timings", {}))
        for k in ("theta_root", "theta_pass2", "theta", "invalid"):
            if k in z:
                setattr(r, k, z[k])
        if meta.get("spline") is not None:
            r.spline = CubicSpline.from_dict(meta["spline"])
        if "contact_frame" in z:
            fr = z["contact_frame"]
            F = len(r.frames)
            split = lambda a: [a[fr == f] for f in range(F)]  # noqa: E731
            r.contacts = TransferredContacts(split(z["contact_hand_faces"]), split(z["contact_hand_bary"]),
                                             split(z["contact_object_local"]), split(z["contact_object_normals"]))
        return r


def fit_bounds(rig, root_dofs=None):
    """(lower, upper) for the spline fit: the rig's bounds, except those the
    per-frame solve slides with the motion (``pose.root_window``), left
    unbounded: rotation DOFs with a full-circle range (a free root,
    unwrapped past +-pi) and the location DOFs of the root (``root_dofs``,
    default ``problem.default_root_dofs``)."""
    from .problem import default_root_dofs
    lo, hi = np.array(rig.lower, float), np.array(rig.upper, float)
    kind = np.array([d.kind for d in rig.dofs])
    full = (kind == "rot") & (hi - lo >= 2 * np.pi - 1e-6)
    root = default_root_dofs(rig) if root_dofs is None else np.asarray(root_dofs, np.int64)
    full[root[kind[root] == "loc"]] = True
    lo[full], hi[full] = -np.inf, np.inf
    return lo, hi


def run(seq, rig, atlas, markers, options=None, progress=None, stop=None, source_contacts=None):
    """The whole pipeline: a :class:`RetargetResult`.  ``progress(stage,
    done, total)``; ``stop.is_set()`` cancels between frames/chunks."""
    from . import passes, refine as refine_mod, spline as spline_mod
    from .contacts import extract_contacts
    opt = (options or RetargetOptions()).check()
    T = {}
    t0 = time.perf_counter()
    cb = (lambda stage: (lambda d, n: progress(stage, d, n))) if progress else (lambda stage: None)
    if source_contacts is None:
        source_contacts = extract_contacts(seq, opt.contact_mode, opt.contact_threshold, opt.pair_cutoff,
                                           max_pairs=opt.max_pairs, progress=cb("contacts"), stop=stop)
    T["contacts_s"] = time.perf_counter() - t0
    tr = transfer_contacts(atlas, source_contacts)
    T["transfer_s"] = tr.time
    prob = build_problem(seq, rig, tr, markers, opt.weights, length_unit=opt.length_unit,
                         contact_loss=opt.contact_loss)
    kinds = [d.kind for d in rig.dofs]
    res = RetargetResult([d.name for d in rig.dofs], kinds, seq.frames, seq.fps, contacts=tr)
    t = time.perf_counter()
    res.theta_root = passes.pass1_root(prob, progress=cb("pass 1"), stop=stop)
    T["pass1_s"] = time.perf_counter() - t
    t = time.perf_counter()
    res.theta_pass2 = passes.pass2(prob, res.theta_root, workers=opt.workers, progress=cb("pass 2"), stop=stop)
    T["pass2_s"] = time.perf_counter() - t
    t = time.perf_counter()
    ref = refine_mod.refine(res.theta_pass2, seq.fps, kinds,
                            lambda fr, seeds: passes.resolve(prob, fr, seeds, workers=opt.workers, stop=stop),
                            threshold=opt.acc_threshold, rounds=opt.rounds)
    res.theta, res.invalid = ref.thetas, ref.invalid
    T["refine_s"] = time.perf_counter() - t
    t = time.perf_counter()
    n_control = min(opt.n_control, max(4, seq.n_frames))
    bounds = fit_bounds(rig, prob.root_dofs)
    res.spline = spline_mod.fit(res.theta, n_control, *bounds, mask=~res.invalid, dof_names=res.dof_names)
    T["fit_s"] = time.perf_counter() - t
    if opt.correct:
        t = time.perf_counter()
        res.spline = refine_mod.correct(prob, res.spline, *bounds, threshold=opt.acc_threshold,
                                        iterations=opt.correct)
        T["correct_s"] = time.perf_counter() - t
    T["total_s"] = time.perf_counter() - t0
    res.timings = T
    res.stats = {"source_contacts": source_contacts.stats, "transfer": tr.counts,
                 "refine": {k: v for k, v in ref.report().items() if k != "details"},
                 "n_control": int(n_control), "frames": int(seq.n_frames)}
    return res
