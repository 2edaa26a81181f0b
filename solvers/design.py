# SPDX-License-Identifier: GPL-3.0-or-later
"""Hand-design prototyping (thesis 8.1, Fig. 8.1-8.2): a design study.

A *task* is an object with an object-side contact map: paired patches
whose hand side lives on a *reference* hand (the default hand).  A
*candidate* is any skinned hand rig.  For each candidate x task the study

1. **transfers** the reference hand's contact points onto the candidate
   through the atlas of axial curves (``solvers/retarget/atlas.py``): one
   chart per finger matched by name (plus the palm), each axis drawn along
   the palm side of the finger's bones (``retarget/annotate.finger_axis``);
   a finger the candidate lacks is an empty chart, so its contacts are
   dropped (they still count against the candidate, below);
2. **solves** Eq. 5.1 for the transferred pairs (NLopt SLSQP from the rest
   pose: the root bone first with the fingers locked, then every DOF — the
   main job's staged solve);
3. **scores** the grasp: the mean / max distance of the solved pairs; the
   *coverage* of the object's contact map — the distance from each of its
   points (all of them, dropped or not) to the posed skin, and the fraction
   within :data:`COVER_M`; penetration (``quality.penetration``);
   Ferrari-Canny (L1, ``quality.grasp_quality``) on the object points the
   posed skin actually covers (so a missing finger lowers it); and the
   MuJoCo hold test (``solvers/sim/hold.py``: close, settle, lift, six
   disturbances).

No bpy: world space, metres, radians; the operator
(``operators/design``) reads Blender data into :class:`Task` and
:class:`Candidate`.
"""
import time
from dataclasses import dataclass, field

import numpy as np

from ..contact_edit.errors import ContactEditError
from . import grasp, quality

COVER_M = 0.005           # an object contact point is covered when the posed skin is within 5 mm
SCHEMA_VERSION = 1


@dataclass
class Task:
    """One task: ``name``, the object's ``mesh`` (SurfaceMesh, world), its
    contact map as pairs — ``hand_faces`` (k,) / ``hand_bary`` (k,3) on the
    reference hand's rest skin, ``xyz`` / ``normals`` (k,3) the paired
    object points (world, outward unit normals), ``weights`` (k,) — and
    ``patch`` (k,) the patch name of each point."""
    name: str
    mesh: object
    hand_faces: np.ndarray
    hand_bary: np.ndarray
    xyz: np.ndarray
    normals: np.ndarray
    weights: np.ndarray
    patch: np.ndarray

    def __post_init__(self):
        k = len(self.hand_faces)
        if k == 0:
            raise ContactEditError(f"The task {self.name} has no contact pairs: transfer patches of the reference "
                                   "hand onto it first")
        for nm in ("hand_bary", "xyz", "normals", "weights", "patch"):
            if len(getattr(self, nm)) != k:
                raise ContactEditError(f"The task {self.name}: {nm} has {len(getattr(self, nm))} rows, not {k}")


@dataclass
class Candidate:
    """One hand design: ``name``, its ``rig`` (``solvers.rig.Rig``), the
    rest skin ``mesh`` (SurfaceMesh) and its ``fingers`` —
    ``retarget.annotate.FingerBones`` per finger chain (name -> value) in
    that mesh's frame, plus 'palm' for the root bone; ``root`` the root
    bone's name (its DOFs are solved first)."""
    name: str
    rig: object
    mesh: object
    fingers: dict
    root: str


@dataclass
class CellResult:
    """One candidate x task: points transferred / dropped (by reason), the
    solve (status, evaluations, seconds), ``pair_mean_m`` / ``pair_max_m``
    (solved pairs), ``coverage_mean_m`` (object contact points to the posed
    skin), ``coverage`` (fraction within COVER_M), penetration
    (``inside``, ``depth_m``, ``volume_m3``), ``ferrari_canny``, the hold
    test (``held``, ``phases_held`` of ``phases``, ``hold_verdicts``),
    ``theta`` the solved pose and ``seconds`` per stage."""
    candidate: str
    task: str
    points: int
    kept: int
    dropped: dict
    status: str
    evaluations: int
    pair_mean_m: float
    pair_max_m: float
    coverage_mean_m: float
    coverage: float
    inside: int
    depth_m: float
    volume_m3: float
    ferrari_canny: float
    held: bool = None
    phases_held: int = 0
    phases: int = 0
    hold_verdicts: list = field(default_factory=list)
    theta: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)

    def to_dict(self):
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


@dataclass
class StudySettings:
    """``method`` / ``max_iter`` of the grasp solve, ``hold`` (run the MuJoCo
    hold test), ``radius`` (m) the atlas' cutoff, ``cover_m`` (m)."""
    method: str = "LD_SLSQP"
    max_iter: int = 500
    hold: bool = True
    radius: float = 0.03
    cover_m: float = COVER_M


@dataclass
class DesignStudy:
    """The result table: ``candidates`` x ``tasks`` names and one
    :class:`CellResult` per pair (row-major: candidate, then task)."""
    candidates: list
    tasks: list
    cells: list
    seconds: float = 0.0
    settings: dict = field(default_factory=dict)

    def cell(self, candidate, task):
        for c in self.cells:
            if c.candidate == candidate and c.task == task:
                return c
        raise ContactEditError(f"The study has no result for {candidate} x {task}")

    def matrix(self, key):
        """(candidates, tasks) array of one CellResult field."""
        return np.array([[getattr(self.cell(c, t), key) for t in self.tasks] for c in self.candidates], float)

    def to_dict(self):
        return {"schema": SCHEMA_VERSION, "kind": "design_study", "candidates": list(self.candidates),
                "tasks": list(self.tasks), "seconds": self.seconds, "settings": dict(self.settings),
                "cells": [c.to_dict() for c in self.cells]}

    def markdown(self):
        """The table as GitHub markdown: one row per candidate x task."""
        head = ("| candidate | task | pairs kept | pair dist. mean / max (mm) | coverage (≤ {:.0f} mm) | "
                "coverage dist. (mm) | inside / depth (mm) | Ferrari-Canny | hold |").format(
                    1000 * self.settings.get("cover_m", COVER_M))
        rows = [head, "|---|---|---|---|---|---|---|---|---|"]
        for c in self.cells:
            hold = "—" if c.held is None else f"{'held' if c.held else 'failed'} ({c.phases_held}/{c.phases})"
            rows.append(f"| {c.candidate} | {c.task} | {c.kept}/{c.points} | {1000 * c.pair_mean_m:.2f} / "
                        f"{1000 * c.pair_max_m:.1f} | {100 * c.coverage:.0f} % | {1000 * c.coverage_mean_m:.2f} | "
                        f"{c.inside} / {1000 * c.depth_m:.1f} | {c.ferrari_canny:.3f} | {hold} |")
        return "\n".join(rows)


# ------------------------------------------------------------------ transfer
@dataclass
class Moved:
    """A task's hand points on a candidate: ``faces`` (k,) / ``bary`` (k,3)
    on its rest skin (-1 / NaN where dropped), ``kept`` (k,) bool,
    ``reason`` (k,) '' or why the point was dropped (the atlas' REASONS)."""
    faces: np.ndarray
    bary: np.ndarray
    kept: np.ndarray
    reason: np.ndarray


def atlas_for(reference, candidate, radius):
    """The atlas reference hand -> candidate: a chart per reference finger,
    the candidate's finger of the same name as target (None: dropped)."""
    from .retarget.annotate import finger_axis
    from .retarget.atlas import Atlas, Chart
    charts = []
    for name, fb in reference.fingers.items():
        try:
            src = finger_axis(reference.mesh, fb)
        except ContactEditError:
            if name != "palm":
                raise
            continue                           # no skin on the palm side of the reference's root bone
        tgt = candidate.fingers.get(name)
        if tgt is not None:
            try:
                tgt = finger_axis(candidate.mesh, tgt)
            except ContactEditError:
                if name != "palm":
                    raise
                tgt = None
        charts.append(Chart(src, tgt, name=name))
    if all(c.target_axis is None for c in charts):
        raise ContactEditError(f"{candidate.name} has no finger named like the reference hand's "
                               f"({', '.join(reference.fingers)}): name its bone chains thumb, index, ...")
    return Atlas(reference.mesh, candidate.mesh, charts, radius=radius)


def transfer_tasks(reference, candidate, tasks, radius):
    """Every task's hand points carried to ``candidate``: {task name:
    :class:`Moved`} (the reference itself keeps its points unchanged)."""
    if candidate is reference:
        out = {}
        for t in tasks:
            k = len(t.hand_faces)
            out[t.name] = Moved(t.hand_faces, t.hand_bary, np.ones(k, bool), np.full(k, "", object))
        return out
    atlas = atlas_for(reference, candidate, radius)
    F = np.concatenate([t.hand_faces for t in tasks])
    B = np.vstack([t.hand_bary for t in tasks])
    tr = atlas.transfer(F, B)
    out, i = {}, 0
    for t in tasks:
        k = len(t.hand_faces)
        out[t.name] = Moved(tr.faces[i:i + k], tr.bary[i:i + k], tr.kept[i:i + k], tr.reason[i:i + k])
        i += k
    return out


# ------------------------------------------------------------------ solve + score
def solve_cell(candidate, task, moved, settings):
    """Staged solve of the transferred pairs: (GraspResult, kept indices)."""
    keep = np.flatnonzero(moved.kept)
    if len(keep) < 3:
        raise ContactEditError(f"{candidate.name}: fewer than 3 of {task.name}'s contact points reach the hand")
    rig = candidate.rig
    hf, hb = moved.faces[keep], moved.bary[keep]
    q, m, w = task.xyz[keep], task.normals[keep], task.weights[keep]
    root = rig.dof_index([candidate.root])
    rest = np.setdiff1d(np.arange(rig.n_dofs), root)
    common = dict(weights={"distance": w, "prior": grasp.default_prior_weights(rig)}, method=settings.method,
                  max_iter=settings.max_iter)
    s1 = grasp.solve(rig, hf, hb, q, m, theta0=rig.rest_theta.copy(), locked=rest, **common)
    s2 = grasp.solve(rig, hf, hb, q, m, theta0=s1.theta, **common)
    s2.evaluations += s1.evaluations
    return s2, keep


def coverage(posed_V, faces, task, cover_m):
    """(distance (k,) m of each task object point to the posed skin, covered (k,) bool)."""
    import igl
    d2, _, _ = igl.point_mesh_squared_distance(np.ascontiguousarray(task.xyz, float),
                                               np.ascontiguousarray(posed_V, float),
                                               np.ascontiguousarray(faces, np.int64))
    d = np.sqrt(d2)
    return d, d <= cover_m


def hold(candidate, task, theta, stop=None):
    """The MuJoCo hold test of the solved grasp: a HoldResult."""
    from .sim import SimObject, build_scene
    from .sim.hold import HoldSettings, hold_test
    scene = build_scene(candidate.rig, theta, [SimObject(task.name, task.mesh.V, task.mesh.F)])
    return hold_test(scene, theta, task.name, HoldSettings(record_fps=None), stop=stop, record=False)


def run_cell(reference, candidate, task, moved, settings, stop=None):
    """Solve and score one candidate x task: a :class:`CellResult`."""
    t0 = time.perf_counter()
    res, keep = solve_cell(candidate, task, moved, settings)
    t1 = time.perf_counter()
    V, _ = candidate.rig.pose(res.theta)
    d, covered = coverage(V, candidate.rig.faces, task, settings.cover_m)
    pen = quality.penetration(V, candidate.rig.faces, task.mesh)
    fc = quality.grasp_quality(task.xyz[covered], task.normals[covered]) if covered.sum() >= 3 else 0.0
    t2 = time.perf_counter()
    reasons, counts = np.unique(moved.reason[~moved.kept].astype(str), return_counts=True)
    cell = CellResult(candidate.name, task.name, len(task.xyz), len(keep),
                      {str(r): int(n) for r, n in zip(reasons, counts)}, res.status, int(res.evaluations),
                      float(res.contact_distance["mean"]), float(res.contact_distance["max"]), float(d.mean()),
                      float(covered.mean()), int(pen["vertices_inside"]), float(pen["max_depth"]),
                      float(pen["volume"]), float(fc), theta=[float(x) for x in res.theta],
                      seconds={"solve": t1 - t0, "score": t2 - t1})
    if settings.hold:
        h = hold(candidate, task, res.theta, stop=stop)
        cell.held = bool(h.held)
        cell.phases = len(h.phases)
        cell.phases_held = sum(p.verdict == "held" for p in h.phases)
        cell.hold_verdicts = [p.verdict for p in h.phases]
        cell.seconds["hold"] = time.perf_counter() - t2
    return cell


def iter_study(reference, candidates, tasks, settings=None, stop=None):
    """Run the study step by step: yields ``(label, done, total)`` before
    each transfer and each cell (``label`` names the step about to run,
    ``done`` the steps finished); returns the :class:`DesignStudy`.
    ``stop()`` returning True ends it (ContactEditError 'cancelled')."""
    settings = settings or StudySettings()
    if not candidates:
        raise ContactEditError("The design study needs at least one hand candidate")
    if not tasks:
        raise ContactEditError("The design study needs at least one task object with a contact map")
    names = [c.name for c in candidates]
    if len(set(names)) != len(names):
        raise ContactEditError("Hand candidates need distinct names")
    if len({t.name for t in tasks}) != len(tasks):
        raise ContactEditError("Task objects need distinct names")
    t0 = time.perf_counter()
    total = len(candidates) * (len(tasks) + 1)
    done, cells = 0, []
    for cand in candidates:
        yield f"{cand.name}: transfer", done, total
        t = time.perf_counter()
        moved = transfer_tasks(reference, cand, tasks, settings.radius)
        dt = time.perf_counter() - t
        done += 1
        for task in tasks:
            if stop is not None and stop():
                raise ContactEditError("Design study cancelled")
            yield f"{cand.name} x {task.name}", done, total
            cell = run_cell(reference, cand, task, moved[task.name], settings, stop=stop)
            cell.seconds["transfer"] = dt / len(tasks)
            cells.append(cell)
            done += 1
    return DesignStudy(names, [t.name for t in tasks], cells, time.perf_counter() - t0,
                       {"method": settings.method, "max_iter": settings.max_iter, "hold": settings.hold,
                        "radius_m": settings.radius, "cover_m": settings.cover_m})


def run_study(reference, candidates, tasks, settings=None, stop=None):
    """:func:`iter_study` run to the end: the :class:`DesignStudy`."""
    gen = iter_study(reference, candidates, tasks, settings, stop)
    while True:
        try:
            next(gen)
        except StopIteration as e:
            return e.value
