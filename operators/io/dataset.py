# SPDX-License-Identifier: GPL-3.0-or-later
"""Export Dataset / Import Dataset: every stored patch, group, pair set,
hand pose and metric of some objects as a ``contact_edit.dataset`` file
(JSON and/or .npz; the format is docs/format.md, the code
``contact_edit/dataset.py``), and back onto objects of the same names.

Export reads the stored data as it is (the stored float32 values as
float64, the axis JSON as stored), so an export of an import of an export
holds the same patch parameters.  Import checks every object's mesh
against the export (vertex and triangle counts, then the topology
fingerprint) and builds every patch before it writes anything; patches are
written by ``operators/store/patches.py`` (their rest positions recomputed
from face + barycentric there), pairs and groups re-linked by the exported
ids.  A failure leaves the scene as it was."""
import json

import bpy
import numpy as np
from bpy.props import BoolProperty, EnumProperty, StringProperty

from ...contact_edit import dataset as dsm
from ...contact_edit.errors import ContactEditError
from ..grasp.solve import write_report
from ..reporting import reports_errors
from ..store import patches
from ..store.reading import _get

FORMATS = [("JSON", "JSON", "Human-readable .json"), ("NPZ", "NPZ", "numpy .npz arrays"),
           ("BOTH", "Both", ".json and .npz")]
REPORT_PATH = StringProperty(name="Report Path", subtype="FILE_PATH", default="",
                             description="Write the JSON report here ('//' = next to the .blend file)")


def _names(spec):
    return [s.strip() for s in spec.split(",") if s.strip()]


def export_objects(spec):
    """The mesh objects named in ``spec`` (comma-separated), or every mesh
    object with stored patches."""
    if not spec.strip():
        obs = [o for o in bpy.data.objects if o.type == "MESH" and len(o.contact_edit.patches)]
        if not obs:
            raise ContactEditError("No object has contact patches to export")
        return obs
    out = []
    for n in _names(spec):
        ob = bpy.data.objects.get(n)
        if ob is None or ob.type != "MESH":
            raise ContactEditError(f"No mesh object named {n!r}")
        out.append(ob)
    return out


def _record(obj, item, mesh):
    patches.check_current(obj, item, mesh)
    try:
        axis = json.loads(item.axis_json)
    except ValueError:
        raise patches._damaged(obj, item, "the axis is not valid JSON") from None
    params = {"schema": 1, "model": "AE", "name": item.name, "mesh": item.fingerprint, "axis": axis,
              "points": {"axis_index": _get(item, "axis_index", np.int32).astype(np.int64),
                         "r": _get(item, "r", np.float32).astype(np.float64),
                         "theta": _get(item, "theta", np.float32).astype(np.float64),
                         "pack_error": _get(item, "pack_error", np.float32).astype(np.float64),
                         "missed": _get(item, "missed", bool).astype(np.bool_)}}
    other = item.paired_object                  # the stored face + barycentric, as stored (float32)
    return dsm.PatchRecord(obj.name, int(item.uid), item.name, item.model or "AE", params,
                           _get(item, "face", np.int32).astype(np.int64),
                           _get(item, "bary", np.float32, 3).astype(np.float64),
                           patches.positions(item), patches.pair_indices(item),
                           [float(c) for c in item.color], bool(item.visible),
                           other.name if other is not None else "", int(item.paired_uid))


def _is_hand(obj):
    return any(m.type == "ARMATURE" and m.object is not None for m in obj.modifiers)


def _pair_sets(objs):
    """One PairSet per (hand, object) of the exported objects' pairs, with
    the world distance between paired points on the posed surfaces."""
    from ..bridge.surfaces import PosedSurface
    names = {o.name for o in objs}
    sets = {}
    for ob in objs:
        for it in ob.contact_edit.patches:
            other = it.paired_object
            if other is None or other.name not in names:
                continue
            _, oit = patches.find(other, it.paired_uid)
            if oit is None:
                continue
            hand_first = _is_hand(ob) if _is_hand(ob) != _is_hand(other) else ob.name < other.name
            if not hand_first:
                continue
            sets.setdefault((ob.name, other.name), []).append((it, oit))
    out, posed = [], {}
    for (h, o), items in sets.items():
        hob, oob = bpy.data.objects[h], bpy.data.objects[o]
        for n, ob in ((h, hob), (o, oob)):
            posed.setdefault(n, PosedSurface(ob))
        rows, dist = [], []
        for it, oit in items:
            pi = patches.pair_indices(it)
            ok = np.flatnonzero(pi >= 0)
            rows.append([int(it.uid), int(oit.uid), int(len(ok))])
            if len(ok):
                hf, hb = patches.surface_points(hob, it)
                of, ob_ = patches.surface_points(oob, oit)
                P = posed[h].world(hf[ok], hb[ok])
                Q = posed[o].world(of[pi[ok]], ob_[pi[ok]])
                dist.append(np.linalg.norm(P - Q, axis=1))
        d = np.concatenate(dist) if dist else np.zeros(0)
        out.append(dsm.PairSet(h, o, rows, {"n_pairs": int(len(d)),
                                            "distance_mean": float(d.mean()) if len(d) else 0.0,
                                            "distance_max": float(d.max()) if len(d) else 0.0}))
    return out


def _poses(objs, frame, warnings):
    from ..bridge.rig import get_pose, rig_from_blender
    out = []
    for ob in objs:
        for m in ob.modifiers:
            if m.type != "ARMATURE" or m.object is None:
                continue
            try:
                rig = rig_from_blender(m.object, ob)
            except ContactEditError as e:
                warnings.append(f"pose of {m.object.name} not exported: {e}")
                continue
            out.append(dsm.PoseRecord(m.object.name, ob.name, [d.name for d in rig.dofs],
                                      np.asarray(get_pose(m.object, rig), np.float64),
                                      np.array(m.object.matrix_world, np.float64), int(frame)))
    return out


def _solves(poses, warnings):
    """The last Solve Grasp report stored on each exported armature
    (``contact_edit_report``, JSON), by armature name."""
    out = {}
    for p in poses:
        text = bpy.data.objects[p.armature].get("contact_edit_report")
        if not isinstance(text, str):
            continue
        try:
            rep = json.loads(text)
            json.dumps(rep, allow_nan=False)
        except ValueError:
            warnings.append(f"the solve report of {p.armature} holds non-finite numbers: not exported")
            continue
        out[p.armature] = rep
    return out


def collect(context, spec, poses=True):
    """The :class:`Dataset` of the objects of ``spec`` (see :func:`export_objects`)."""
    objs = export_objects(spec)
    ds = dsm.Dataset(source={"file": bpy.data.filepath or "", "blender": bpy.app.version_string,
                             "frame": int(context.scene.frame_current)})
    warnings = []
    for ob in objs:
        mesh = patches.surface(ob)
        ds.meshes.append(dsm.MeshRecord(ob.name, mesh.n_vertices, mesh.n_faces, mesh.fingerprint,
                                        np.array(ob.matrix_world, np.float64)))
        ds.patches += [_record(ob, it, mesh) for it in ob.contact_edit.patches]
        ds.groups += [dsm.GroupRecord(ob.name, g.name, patches.group_members(g)) for g in ob.contact_edit.groups]
    ds.pair_sets = _pair_sets(objs)
    if poses:
        ds.poses = _poses(objs, context.scene.frame_current, warnings)
    ds.metrics = dict(dsm.summary(ds), patch_missed={f"{p.object}/{p.name}": int(p.params["points"]["missed"].sum())
                                                     for p in ds.patches}, solves=_solves(ds.poses, warnings))
    ds.source["warnings"] = warnings
    return ds


class CONTACTEDIT_OT_export_dataset(bpy.types.Operator):
    """Export every patch, pair set, pose and metric of the objects as a dataset file (JSON and/or .npz)"""
    bl_idname = "contact_edit.export_dataset"
    bl_label = "Export Dataset"
    bl_options = {"REGISTER"}

    objects: StringProperty(name="Objects", description="Comma-separated mesh objects (empty: every object "
                                                        "with patches)")
    filepath: StringProperty(name="File", subtype="FILE_PATH", description="Dataset file (.json / .npz added)")
    format: EnumProperty(name="Format", items=FORMATS, default="BOTH")
    poses: BoolProperty(name="Poses", default=True, description="Export the poses of the hands' armatures")
    report_path: REPORT_PATH

    @reports_errors
    def execute(self, context):
        if not self.filepath.strip():
            raise ContactEditError("filepath: where should the dataset be written?")
        ds = collect(context, self.objects, self.poses)
        written = dsm.write(ds, bpy.path.abspath(self.filepath), self.format)
        write_report(self.report_path, {"written": written, "schema": dsm.SCHEMA_VERSION,
                                        "objects": [m.object for m in ds.meshes], "metrics": ds.metrics,
                                        "pair_sets": [{"hand": s.hand, "object": s.object, **s.metrics}
                                                      for s in ds.pair_sets],
                                        "warnings": ds.source["warnings"]})
        self.report({"INFO"}, f"{len(ds.patches)} patches of {len(ds.meshes)} objects -> {', '.join(written)}")
        return {"FINISHED"}


# ---------------------------------------------------------------- import
def _check_mesh(rec, ob):
    if ob is None or ob.type != "MESH":
        raise ContactEditError(f"The dataset holds patches of {rec.object!r}, but there is no mesh object of "
                               f"that name here")
    mesh = patches.surface(ob)
    if (mesh.n_vertices, mesh.n_faces) != (rec.n_vertices, rec.n_faces):
        raise ContactEditError(f"{ob.name} has {mesh.n_vertices} vertices and {mesh.n_faces} triangles, but the "
                               f"dataset was made on a mesh with {rec.n_vertices} and {rec.n_faces}: it is not "
                               f"the same mesh")
    if mesh.fingerprint != rec.fingerprint:
        raise ContactEditError(f"{ob.name} has the dataset's vertex and triangle counts but other triangles "
                               f"(topology {mesh.fingerprint}, the dataset's {rec.fingerprint}): it is not the "
                               f"same mesh")
    return mesh


def import_dataset(ds, spec="", replace=True, apply_poses=False):
    """Re-create the patches, pairs and groups of ``ds`` (a Dataset) on the
    objects of the same names (``spec``: only these); returns the report."""
    want = set(_names(spec)) or {m.object for m in ds.meshes}
    meshes = {}
    for rec in ds.meshes:
        if rec.object in want:
            meshes[rec.object] = (bpy.data.objects.get(rec.object), _check_mesh(rec, bpy.data.objects.get(rec.object)))
    missing = want - set(meshes)
    if missing:
        raise ContactEditError(f"The dataset has no object {sorted(missing)[0]!r}")
    staged = []                                           # every core patch first: nothing written yet
    for rec in ds.patches:
        if rec.object not in meshes:
            continue
        mesh = meshes[rec.object][1]
        core = dsm.core_patch(rec, mesh)
        if rec.model != "AE":
            raise ContactEditError(f"Patch {rec.name!r} on {rec.object} is a {rec.model} patch: objects store "
                                   f"AE patches")
        if core.count != rec.count or len(rec.pairs) != rec.count:
            raise ContactEditError(f"Patch {rec.name!r} on {rec.object}: {core.count} parameters for "
                                   f"{rec.count} points")
        mesh.check_points(rec.faces, rec.bary)            # valid; stored as exported (not renormalised)
        staged.append((rec, core, (np.asarray(rec.faces, np.int64), np.asarray(rec.bary, np.float64))))
    poses = []
    if apply_poses:
        from ..bridge.rig import rig_from_blender
        for p in ds.poses:
            arm, skin = bpy.data.objects.get(p.armature), bpy.data.objects.get(p.skin)
            if arm is None or skin is None or p.skin not in meshes:
                continue
            rig = rig_from_blender(arm, skin)
            if [d.name for d in rig.dofs] != list(p.dofs):
                raise ContactEditError(f"{p.armature}'s degrees of freedom differ from the dataset's pose")
            poses.append((arm, rig, p.theta))
    if replace:
        for name in meshes:
            ob = meshes[name][0]
            for i in reversed(range(len(ob.contact_edit.patches))):
                patches.remove(ob, i)
    new = {}
    for rec, core, pts in staged:
        ob = meshes[rec.object][0]
        item = patches.add_patch(ob, core, rec.name, color=rec.color, points=pts, positions=rec.positions)
        item.visible = rec.visible
        new[(rec.object, rec.uid)] = (ob, item.uid, rec)
    new = {k: (ob, patches.find(ob, u)[1], rec) for k, (ob, u, rec) in new.items()}   # adding moved earlier items
    linked = 0
    for (oname, uid), (ob, item, rec) in new.items():
        partner = new.get((rec.paired_object, rec.paired_uid))
        if partner is None or (oname, uid) > (rec.paired_object, rec.paired_uid):
            continue
        pob, pitem, prec = partner
        patches._link(ob, item, rec.pairs, pob, pitem, prec.pairs)
        item.color = rec.color
        linked += 1
    for g in ds.groups:
        if g.object in meshes:
            uids = [new[(g.object, u)][1].uid for u in g.members if (g.object, u) in new]
            if len(uids) >= 2:
                patches.add_group(meshes[g.object][0], uids, g.name)
    from ..bridge.rig import set_pose
    for arm, rig, theta in poses:
        set_pose(arm, rig, theta)
    return {"objects": sorted(meshes), "patches": len(new), "pairs": linked,
            "groups": sum(1 for g in ds.groups if g.object in meshes), "poses": len(poses),
            "schema": ds.schema}


class CONTACTEDIT_OT_import_dataset(bpy.types.Operator):
    """Re-create the patches, pairs and groups of a dataset export on objects of the same names"""
    bl_idname = "contact_edit.import_dataset"
    bl_label = "Import Dataset"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="File", subtype="FILE_PATH", description="A .json or .npz dataset export")
    objects: StringProperty(name="Objects", description="Comma-separated objects (empty: all in the file)")
    replace: BoolProperty(name="Replace", default=True,
                          description="Remove the objects' own patches first (else the imported ones are added)")
    apply_poses: BoolProperty(name="Poses", default=False, description="Also pose the hands as exported")
    report_path: REPORT_PATH

    @reports_errors
    def execute(self, context):
        if not self.filepath.strip():
            raise ContactEditError("filepath: which dataset file should be imported?")
        path = bpy.path.abspath(self.filepath)
        rep = dict(import_dataset(dsm.read(path), self.objects, self.replace, self.apply_poses), file=path)
        write_report(self.report_path, rep)
        self.report({"INFO"}, f"{rep['patches']} patches, {rep['pairs']} pairs on {', '.join(rep['objects'])}")
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_export_dataset, CONTACTEDIT_OT_import_dataset)
register, unregister = bpy.utils.register_classes_factory(_classes)
