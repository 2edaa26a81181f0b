# SPDX-License-Identifier: GPL-3.0-or-later
"""Repair Mesh: a repaired copy of a mesh object the core can use
(``SurfaceMesh.repaired``), with the object's stored patches mapped onto it
by closest points.  The user's object and mesh are left untouched."""
import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..reporting import reports_errors
from ..store import patches
from .common import get_object


def _copy_weights(src_me, src_obj, dst_obj, vertex_source):
    """Vertex groups of ``src_obj`` onto ``dst_obj``: output vertex i gets
    the weights of input vertex ``vertex_source[i]``."""
    if not len(src_obj.vertex_groups):
        return
    by_input = {}
    for v in src_me.vertices:
        if len(v.groups):
            by_input[v.index] = [(g.group, g.weight) for g in v.groups]
    groups = [dst_obj.vertex_groups.new(name=g.name) for g in src_obj.vertex_groups]
    for out, inp in enumerate(vertex_source.tolist()):
        for gi, w in by_input.get(inp, ()):
            groups[gi].add([out], w, "REPLACE")


def _stage_patches(obj, mesh):
    """(item, AEPatch on the repaired mesh, max offset) per stored patch:
    the stored rest positions mapped by closest points, re-packed."""
    import numpy as np
    from ...contact_edit.ae import AEPatch
    staged = []
    for item in obj.contact_edit.patches:
        P = patches.positions(item)
        if not len(P):
            continue
        f, b = mesh.closest_points(P)
        p = AEPatch.from_points(mesh, f, b, name=item.name)
        off = float(np.linalg.norm(mesh.positions(f, b) - P, axis=1).max())
        staged.append((item, p, off))
    return staged


class CONTACTEDIT_OT_repair_mesh(bpy.types.Operator):
    """Make a repaired copy of the mesh ("<name>.repaired"): weld duplicates, drop degenerate and duplicate faces, split non-manifold parts, fix orientation, keep the largest part; patches are mapped onto the copy"""
    bl_idname = "contact_edit.repair_mesh"
    bl_label = "Repair Mesh"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Object", description="Mesh object (empty: the active object)")
    weld_tolerance: FloatProperty(
        name="Weld Distance", default=0.0, min=0.0, soft_max=0.01, precision=6,
        description="Weld vertices closer than this (object units); 0: automatic, 1e-6 of the "
                    "mesh's bounding-box diagonal")
    keep_largest: BoolProperty(name="Keep Largest Part", default=True,
                               description="Keep only the largest connected part (the tools work "
                                           "on one part at a time)")
    report_path: StringProperty(name="Report", subtype="FILE_PATH",
                                description="Write the list of changes as JSON here ('' = nowhere)")

    @reports_errors
    def execute(self, context):
        from ...contact_edit.mesh import SurfaceMesh
        from ...contact_edit.repair import summary
        from ..bridge.mesh import mesh_arrays, mesh_from_arrays
        from ..grasp.solve import write_report
        obj = get_object(context, self.object)
        V, F = mesh_arrays(obj.data)
        tol = self.weld_tolerance if self.weld_tolerance > 0 else None
        try:
            mesh = SurfaceMesh.repaired(V, F, tol=tol, keep="largest" if self.keep_largest else "all")
        except ContactEditError as e:
            raise ContactEditError(f"{obj.name}: {e}") from None
        if not mesh.repair_report:
            self.report({"INFO"}, f"{obj.name} needs no repair")
            write_report(self.report_path, {"object": obj.name, "copy": None, "changes": []})
            return {"FINISHED"}
        staged = _stage_patches(obj, mesh)               # everything that can fail, first
        rep = {"object": obj.name, "copy": f"{obj.name}.repaired",
               "vertices": [len(V), mesh.n_vertices], "faces": [len(F), mesh.n_faces],
               "changes": mesh.repair_report,
               "patches": [{"name": it.name, "points": p.count, "max_offset": off,
                            "was_paired": it.paired_object is not None} for it, p, off in staged]}
        write_report(self.report_path, rep)

        me = mesh_from_arrays(bpy, f"{obj.data.name}.repaired", mesh.V, mesh.F)
        for mat in obj.data.materials:
            me.materials.append(mat)
        new = bpy.data.objects.new(f"{obj.name}.repaired", me)
        rep["copy"] = new.name
        for col in obj.users_collection:
            col.objects.link(new)
        new.parent = obj.parent
        new.matrix_parent_inverse = obj.matrix_parent_inverse.copy()
        new.matrix_world = obj.matrix_world.copy()
        _copy_weights(obj.data, obj, new, mesh.vertex_source)
        for m in obj.modifiers:
            if m.type == "ARMATURE":
                a = new.modifiers.new(m.name, "ARMATURE")
                a.object, a.use_vertex_groups = m.object, m.use_vertex_groups
        uid_of = {}
        for item, p, _off in staged:
            uid_of[item.uid] = patches.add_patch(new, p, item.name, color=tuple(item.color)).uid
        for g in obj.contact_edit.groups:
            ids = [uid_of[u] for u in patches.group_members(g) if u in uid_of]
            if len(ids) > 1:
                patches.add_group(new, ids, g.name)
        write_report(self.report_path, rep)            # again, with the copy's actual name
        text = summary(mesh.repair_report)
        if staged:
            text += f"; {len(staged)} patch(es) mapped onto {new.name}"
        self.report({"INFO"}, f"{new.name}: {text}")
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_repair_mesh,)
register, unregister = bpy.utils.register_classes_factory(_classes)
