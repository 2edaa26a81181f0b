# SPDX-License-Identifier: GPL-3.0-or-later
"""``report``: what a .blend holds, as JSON (read-only; nothing is saved).

- ``objects``: per mesh with stored patches, every patch: name, model,
  points, area (the surface area of the rest-mesh faces holding the patch's
  points, object units²), paired object and paired points, group;
- ``pair_sets``: per hand (a skin with an armature) and object it is paired
  with: the patches and the pair count (pairs between two unrigged objects
  too, without an armature);
- ``metrics``: per rigged pair set, the solve metrics of the *current* pose,
  with the Grasp panel's weights: the same report a solve writes
  (``operators.grasp.solve.report``: objective per term, contact distance
  mean/max in scene units, normal alignment, penetration of the posed skin
  into the object, Ferrari-Canny quality) with ``status`` "current pose" and
  no iterations.  A rig that cannot be read gives ``{"error": ...}``.
"""
import numpy as np

from ...contact_edit.errors import ContactEditError
from .app import command


def _args(p):
    p.add_argument("--no-metrics", dest="metrics", action="store_false",
                   help="skip the solve metrics of the current pose (faster: no rig is read)")


def _armature_of(ob):
    arm = ob.find_armature() if ob.type == "MESH" else None
    if arm is None and ob.parent is not None and ob.parent.type == "ARMATURE":
        arm = ob.parent
    return arm


def patch_rows(obj):
    """One dict per stored patch of ``obj`` (areas on its rest mesh)."""
    from ...contact_edit.regions import region_area
    from ..store import patches
    mesh = patches.surface(obj)
    group = {}
    for gi, g in enumerate(obj.contact_edit.groups):
        for uid in patches.group_members(g):
            group[uid] = gi
    rows = []
    for it in obj.contact_edit.patches:
        faces = patches.surface_points(obj, it).faces
        mask = np.zeros(mesh.n_faces, bool)
        mask[faces] = True
        rows.append({"name": it.name, "uid": int(it.uid), "model": it.model, "points": len(it.points),
                     "area": region_area(mesh, mask),
                     "paired_with": it.paired_object.name if it.paired_object else None,
                     "paired_points": int((patches.pair_indices(it) >= 0).sum()) if it.paired_object else 0,
                     "group": group.get(int(it.uid))})
    return rows


def pair_sets(objects):
    """(hand, armature, object) sets from the patch rows of every object."""
    import bpy
    sets = {}
    for name, rows in objects.items():
        ob = bpy.data.objects[name]
        arm = _armature_of(ob)
        for r in rows:
            other = r["paired_with"]
            if other is None:
                continue
            other_arm = _armature_of(bpy.data.objects[other]) if other in bpy.data.objects else None
            if arm is None and (other_arm is not None or other < name):
                continue                      # listed from the hand's side (or once, for two objects)
            key = (name, other)
            s = sets.setdefault(key, {"hand": name, "armature": arm.name if arm else None, "object": other,
                                      "patches": 0, "pairs": 0})
            s["patches"] += 1
            s["pairs"] += r["paired_points"]
    return list(sets.values())


class _Probe:
    """What ``grasp.solve.prepare`` reads from an operator: the pair set's
    names and the Grasp panel's settings; its warnings are collected."""

    def __init__(self, armature, hand):
        self.armature, self.hand = armature, hand
        self.root = self.locked_bones = self.only_bones = self.control_bones = ""
        self.use_panel_settings = True
        self.warnings = []

    def report(self, kind, message):
        self.warnings.append(str(message))


def current_metrics(armature, hand):
    """The solve report of the current pose of ``armature``/``hand``
    (operators.grasp.solve.report on a zero-iteration result)."""
    import bpy
    from ...solvers.grasp import GraspResult
    from ..grasp import solve as gs
    probe = _Probe(armature, hand)
    prep = gs.prepare(bpy.context, probe)
    with gs.measuring(prep.rig):
        objective = prep.request.objective()
        theta = prep.original
        P, U = prep.rig.skin(theta, objective.bind)
        d = np.linalg.norm(P - objective.q, axis=1)
        result = GraspResult(theta=theta, objective=objective.terms(theta, (P, U)), iterations=0, evaluations=0,
                             time=0.0, status="current pose", method=prep.options["method"],
                             contact_distance={"mean": float(d.mean()), "max": float(d.max())},
                             normal_alignment=float(-(U * objective.m).sum(axis=1).mean()))
        rep = gs.report(prep, result)
    rep.pop("time_s", None)
    rep["hand"] = hand
    if probe.warnings:
        rep["warnings"] = probe.warnings
    return rep


@command("report", "every patch, pair set and the current pose's solve metrics as JSON", arguments=_args,
         description=__doc__)
def report(args):
    import bpy
    objects = {ob.name: patch_rows(ob) for ob in bpy.data.objects
               if ob.type == "MESH" and len(ob.contact_edit.patches)}
    sets = pair_sets(objects)
    metrics = []
    if args.metrics:
        for s in sets:
            if s["armature"] is None:
                continue
            try:
                m = current_metrics(s["armature"], s["hand"])
            except ContactEditError as e:
                m = {"armature": s["armature"], "hand": s["hand"], "object": s["object"],
                     "error": " ".join(str(e).split())}
            metrics.append(m)
    return {"objects": objects, "pair_sets": sets, "metrics": metrics,
            "scene": {"name": bpy.context.scene.name, "frame": int(bpy.context.scene.frame_current)}}
