# SPDX-License-Identifier: GPL-3.0-or-later
"""The annotation operators of the Retarget panel: draw charts and markers
from an armature's bones and pair them by finger, save and apply them as a
preset per hand pair (``presets``)."""
import bpy
from bpy.props import BoolProperty, EnumProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..reporting import reports_errors
from .settings import settings


def _obj(name, fallback, what):
    ob = bpy.data.objects.get(name) if name else fallback
    if name and ob is None:
        raise ContactEditError(f"No object named {name!r} ({what})")
    if ob is None:
        raise ContactEditError(f"Choose the {what} in the Retarget panel")
    return ob


class CONTACTEDIT_OT_retarget_annotate(bpy.types.Operator):
    """Draw a first set of charts (one axis per finger) and markers (tip and knuckle) from the armature's
    finger chains, on the target (and the source when it has an armature), and pair them by finger"""
    bl_idname = "contact_edit.retarget_annotate"
    bl_label = "Annotate from Bones"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {
        "armature": StringProperty(name="Armature", description="Bones to annotate from ('' = the target rig)"),
        "skin": StringProperty(name="Skin", description="Mesh to draw on ('' = the target skin)"),
        "role": EnumProperty(name="Role", items=[("TARGET", "Target", ""), ("SOURCE", "Source", "")],
                             default="TARGET"),
        "palm_axis": EnumProperty(name="Palm Side", items=[(k, k, f"The bones' local {k} points to the palm")
                                                            for k in ("Z", "-Z", "X", "-X")], default="Z"),
        "pair": BoolProperty(name="Pair by Name", default=True,
                             description="Pair the charts and markers of fingers with the same name"),
    }

    @reports_errors
    def execute(self, context):
        from .annotations import annotate_from_bones
        s = settings(context)
        tgt = self.role == "TARGET"
        arm = _obj(self.armature, s.target_rig if tgt else None, "armature")
        skin = _obj(self.skin, s.target_hand if tgt else s.source, "skin")
        if arm.type != "ARMATURE" or skin.type != "MESH":
            raise ContactEditError("Annotate needs an armature and a mesh")
        names = annotate_from_bones(skin, arm, palm_axis=self.palm_axis)
        if self.pair:
            pair_by_name(s)
        self.report({"INFO"}, f"{len(names)} fingers annotated on {skin.name}")
        return {"FINISHED"}


def pair_by_name(s):
    """Charts '<finger> axis' for every finger of the source (a finger the
    target lacks gets an empty target: its contacts are dropped) and markers
    'tip <finger>' / 'knuckle <finger>' (patches or vertex groups) present
    on both hands."""
    if s.source is None or s.target_hand is None:
        return
    src = [it.name for it in s.source.contact_edit.patches]
    tgt = {it.name for it in s.target_hand.contact_edit.patches}
    s.charts.clear()
    s.markers.clear()
    for n in src:
        if n.endswith(" axis"):
            c = s.charts.add()
            c.source_patch, c.target_patch = n, (n if n in tgt else "")
    names = set(src) | {g.name for g in s.source.vertex_groups}
    have = tgt | {g.name for g in s.target_hand.vertex_groups}
    for n in sorted(names & have):
        if n.startswith(("tip ", "knuckle ")):
            m = s.markers.add()
            m.source_patch, m.target_patch, m.mode = n, n, "AREA"


class CONTACTEDIT_OT_retarget_preset_save(bpy.types.Operator):
    """Save the charts and markers of this hand pair (with their patches and vertex groups) as a preset"""
    bl_idname = "contact_edit.retarget_preset_save"
    bl_label = "Save Annotations"
    bl_options = {"REGISTER"}
    __annotations__ = {"name": StringProperty(name="Name", default="hand pair")}

    @reports_errors
    def execute(self, context):
        from . import presets
        path = presets.save(settings(context), self.name)
        self.report({"INFO"}, f"Saved the annotations to {path}")
        return {"FINISHED"}


class CONTACTEDIT_OT_retarget_preset_apply(bpy.types.Operator):
    """Apply saved charts and markers to the same hand pair (same meshes)"""
    bl_idname = "contact_edit.retarget_preset_apply"
    bl_label = "Apply Annotations"
    bl_options = {"REGISTER", "UNDO"}
    __annotations__ = {"name": StringProperty(name="Name", default="hand pair")}

    @reports_errors
    def execute(self, context):
        from . import presets
        n = presets.apply(settings(context), self.name)
        self.report({"INFO"}, f"Applied {n} annotation patches")
        return {"FINISHED"}


classes = (CONTACTEDIT_OT_retarget_annotate, CONTACTEDIT_OT_retarget_preset_save,
           CONTACTEDIT_OT_retarget_preset_apply)


register, unregister = bpy.utils.register_classes_factory(classes)
