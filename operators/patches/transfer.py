# SPDX-License-Identifier: GPL-3.0-or-later
"""Transfer (thesis 5.3.3): patches onto another object with two clicks,
paired point for point; presets placed the same way."""
import bpy
from bpy.props import BoolProperty, FloatProperty, FloatVectorProperty, StringProperty

from ...contact_edit.errors import ContactEditError
from ..modal import ClickTool
from ..reporting import reports_errors
from ..store import patches, presets
from .common import OnePatch, edit_object, get_object, surface_point, world_point, world_ratio


class CONTACTEDIT_OT_transfer(ClickTool, bpy.types.Operator):
    """Transfer patches onto another object with two clicks (start point, direction): paired, mirrored"""
    bl_idname = "contact_edit.transfer"
    bl_label = "Transfer Patches"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Source", description="Object with the patches (empty: active)")
    patches: StringProperty(name="Patches", default="",
                             description="'' = the active patch (its group), 'all', or indices '0,2'")
    target: StringProperty(name="Target", description="Object to transfer onto")
    start: FloatVectorProperty(name="Start", size=3, description="World-space first click on the target")
    toward: FloatVectorProperty(name="Toward", size=3, description="World-space second click (direction)")
    mirror: BoolProperty(name="Mirror", default=True, description="Hand <-> object transfers mirror the patch")
    radial_scale: FloatProperty(name="Radial Scale", default=1.0, min=0.05, max=20.0, soft_min=0.5, soft_max=2.0)
    axis_scale: FloatProperty(name="Axis Scale", default=1.0, min=0.05, max=20.0, soft_min=0.5, soft_max=2.0)
    click_fields = ("start", "toward")
    click_hint = "Transfer: click the start point on the target, then the direction"
    click_other = True

    @reports_errors
    def execute(self, context):
        from ...contact_edit.group import transfer_all
        src = edit_object(self, context, self.object)
        tgt = get_object(context, self.target, "target")
        if tgt == src:
            raise ContactEditError("Choose another object as the transfer target")
        start, toward = world_point("start", self.start), world_point("toward", self.toward)
        items = []
        for i in patches.indices(src, self.patches):
            for it in patches.group_of(src, src.contact_edit.patches[i]):
                if it not in items:
                    items.append(it)
        mesh, tmesh = patches.surface(src), patches.surface(tgt)
        core = [patches.read(src, it, mesh) for it in items]
        k = world_ratio(src, tgt)                 # the same size in the world on a scaled object
        moved = transfer_all(core, tmesh, surface_point(tgt, start), surface_point(tgt, toward),
                             mirror=self.mirror, radial_scale=self.radial_scale * k,
                             axis_scale=self.axis_scale * k)
        patches.store_transfer(src, items, tgt, moved)
        lost = sum(int(m.hit_boundary.sum()) for m in moved)
        self.report({"INFO"} if not lost else {"WARNING"},
                    f"{len(items)} patch(es) transferred onto {tgt.name}"
                    + (f"; {lost} points fell off the target's boundary" if lost else ""))
        return {"FINISHED"}


class CONTACTEDIT_OT_break_pairing(OnePatch, bpy.types.Operator):
    """Remove the pairing between the patch and its partner"""
    bl_idname = "contact_edit.break_pairing"
    bl_label = "Break Pairing"
    bl_options = {"REGISTER", "UNDO"}

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)
        item = patches.item_at(obj, self.index)
        if item.paired_object is None:
            raise ContactEditError(f"{item.name} is not paired")
        patches.unpair(obj, item)
        return {"FINISHED"}


class CONTACTEDIT_OT_save_preset(bpy.types.Operator):
    """Save patches as a named preset in the library"""
    bl_idname = "contact_edit.save_preset"
    bl_label = "Save Preset"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Object")
    patches: StringProperty(name="Patches", default="all")
    name: StringProperty(name="Name", default="Preset")

    @reports_errors
    def execute(self, context):
        obj = edit_object(self, context, self.object)
        items = [obj.contact_edit.patches[i] for i in patches.indices(obj, self.patches)]
        presets.save(obj, items, self.name)
        self.report({"INFO"}, f"Saved {len(items)} patch(es) as '{self.name}'")
        return {"FINISHED"}


class CONTACTEDIT_OT_apply_preset(ClickTool, bpy.types.Operator):
    """Add a preset's patches to a mesh: as saved on the same mesh, or transferred with two clicks"""
    bl_idname = "contact_edit.apply_preset"
    bl_label = "Apply Preset"
    bl_options = {"REGISTER", "UNDO"}
    object: StringProperty(name="Object", description="Mesh to receive the patches (empty: active)")
    name: StringProperty(name="Preset")
    use_clicks: BoolProperty(name="Transfer", default=False,
                             description="Place on another mesh with start/toward (else: same mesh)")
    start: FloatVectorProperty(name="Start", size=3)
    toward: FloatVectorProperty(name="Toward", size=3)
    mirror: BoolProperty(name="Mirror", default=False, description="Hand -> hand presets are not mirrored")
    click_fields = ("start", "toward")
    click_hint = "Apply preset: click where it starts, then its direction"

    def invoke(self, context, event):
        if not self.use_clicks:
            return self.execute(context)
        return ClickTool.invoke(self, context, event)

    @reports_errors
    def execute(self, context):
        obj = get_object(context, self.object)
        data = presets.load(self.name)
        mesh = patches.surface(obj)
        if not self.use_clicks:
            core = presets.build(data, mesh)
        else:
            src_obj = bpy.data.objects.get(data.get("object", ""))
            if src_obj is None:
                raise ContactEditError(f"The preset's source mesh {data.get('object')!r} is not in this file")
            core = presets.build(data, mesh, patches.surface(src_obj),
                                 surface_point(obj, world_point("start", self.start)),
                                 surface_point(obj, world_point("toward", self.toward)), mirror=self.mirror,
                                 scale=world_ratio(src_obj, obj))
        presets.apply(obj, data, core)
        self.report({"INFO"}, f"Applied {len(core)} patch(es) from '{self.name}'")
        return {"FINISHED"}


_classes = (CONTACTEDIT_OT_transfer, CONTACTEDIT_OT_break_pairing, CONTACTEDIT_OT_save_preset,
            CONTACTEDIT_OT_apply_preset)
register, unregister = bpy.utils.register_classes_factory(_classes)
